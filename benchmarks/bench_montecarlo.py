"""Throughput of `deorbit montecarlo`: runs per hour on this machine.

Run: .venv/bin/python benchmarks/bench_montecarlo.py [--runs 4] [--workers 2] [--case circular-15]
     [--from DIR]                (from the repo root)

Flies a fresh campaign of --runs runs (default dispersions, J2-J4 plant, J2-aware guidance: the
campaign of docs/montecarlo/) on a LocalCluster of --workers processes into a temporary
directory and prints: wall time, runs per hour (wall, with the cluster start-up), the CPU
seconds of one run (the workers' process time per run: the cost on an idle core) and the runs
per hour per idle core that gives. With --from DIR it flies nothing and reads a campaign's rows
instead (wall time per run as the workers measured it, rows.partial.jsonl modification times for
the campaign rate). The machine is shared: the wall figures depend on its load, the CPU figure
much less.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from deorbit_guidance.montecarlo.campaign import PARTIAL, read_rows, run_campaign
from deorbit_guidance.montecarlo.distributed import open_client
from deorbit_guidance.montecarlo.run import DEFAULT_SETTINGS
from sim_node.dispersions import default_spec_path, load_spec


def _cpu_s():
    return time.process_time()


def from_dir(out: Path):
    rows = read_rows(out / PARTIAL)
    lines = [json.loads(x) for x in (out / PARTIAL).read_text().splitlines() if x.strip()]
    meta = json.loads((out / "campaign.json").read_text())
    t_first = (out / "campaign.json").stat().st_mtime
    t_last = (out / PARTIAL).stat().st_mtime
    walls = sorted(r["wall_time_s"] for r in rows.values())
    n = len(lines)
    span = t_last - t_first
    print(f"campaign {out}: {n} of {meta['runs']} runs recorded over {span / 60:.1f} min "
          f"-> {n / span * 3600:.0f} runs/h (wall, this machine under its load at the time)")
    if walls:
        print(f"wall time of one run on a worker: median {walls[len(walls) // 2]:.1f} s, "
              f"min {walls[0]:.1f} s, max {walls[-1]:.1f} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--case", default=DEFAULT_SETTINGS["case"])
    ap.add_argument("--from", dest="from_dir", metavar="DIR")
    args = ap.parse_args(argv)
    if args.from_dir:
        return from_dir(Path(args.from_dir))
    settings = dict(DEFAULT_SETTINGS, case=args.case)
    spec = load_spec(default_spec_path())
    with tempfile.TemporaryDirectory(prefix="bench-mc-") as tmp:
        t0 = time.monotonic()
        with open_client(workers=args.workers) as client:
            t_up = time.monotonic() - t0
            cpu0 = sum(client.run(_cpu_s).values())
            run_campaign(tmp, settings, spec, 1, args.runs, client=client)
            cpu = sum(client.run(_cpu_s).values()) - cpu0
        wall = time.monotonic() - t0
        rows = read_rows(Path(tmp) / PARTIAL)
    ok = sum(1 for r in rows.values() if r["status"] == "reached")
    print(f"{args.runs} runs of {args.case} ({ok} reached EI) on {args.workers} worker(s): "
          f"wall {wall:.1f} s (cluster start {t_up:.1f} s) -> {args.runs / wall * 3600:.0f} runs/h")
    print(f"CPU per run (worker process time): {cpu / args.runs:.2f} s -> "
          f"{3600 / (cpu / args.runs):.0f} runs/h per idle core, "
          f"{args.workers * 3600 / (cpu / args.runs):.0f} runs/h on {args.workers} idle cores")
    print(f"load average now: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
