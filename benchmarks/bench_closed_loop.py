"""Closed-loop throughput: simulated seconds per wall second for a whole case (start to EI).

Run: .venv/bin/python benchmarks/bench_closed_loop.py [--case circular-15 --targets set5
         --sequence CBC --site 28.615,-120] [--fake] [--repeat 1]    (from the repo root)

Measures, for the same case,
  in-process  deorbit_guidance.closed_loop.fly (Plant + Guidance, no ROS)
  DDS         `deorbit sim` lockstep: sim node + guidance node as separate processes
              (wall time from the launcher start to the EI report, incl. process start-up
              and discovery; and the loop alone, from the sim node's log)
--fake uses the scripted guidance of tests/helpers (no solver): the plumbing cost alone.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "helpers"))

from deorbit_guidance.cases import get_case
from deorbit_guidance.closed_loop import fly
from deorbit_guidance.config import GuidanceConfig

_STAMP = re.compile(r"^\[\w+\] \[(\d+\.\d+)\] \[sim_node\]: (.*)$")


def _loop_wall(log_text):
    """Wall seconds between 'peers matched' and 'EI reached' in the sim node's log."""
    t_start = t_end = None
    for line in log_text.splitlines():
        m = _STAMP.match(line)
        if not m:
            continue
        if m.group(2).startswith("peers matched"):
            t_start = float(m.group(1))
        elif "EI reached" in m.group(2) or "stopped before EI" in m.group(2):
            t_end = float(m.group(1))
    return None if t_start is None or t_end is None else t_end - t_start


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", default="circular-15")
    ap.add_argument("--targets", default="set5")
    ap.add_argument("--sequence", default="CBC")
    ap.add_argument("--site", help="LAT,LON (default ksc)")
    ap.add_argument("--fake", action="store_true", help="scripted guidance (no solver)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--skip-dds", action="store_true")
    a = ap.parse_args()

    params = {"targets.set": a.targets, "guidance.sequence": a.sequence}
    site_args = []
    if a.site:
        lat, lon = (float(x) for x in a.site.split(","))
        params.update({"site.name": "custom", "site.lat_deg": lat, "site.lon_deg": lon})
        site_args = ["--site", a.site]
    cfg = GuidanceConfig.from_params(params)
    r, v = get_case(a.case).state(cfg.profile.mu_m3ps2)
    label = (f"{a.case} {a.targets} {a.sequence} site {a.site or 'ksc'}"
             f"{' (scripted guidance)' if a.fake else ''}")
    print(f"closed loop, {label}, lockstep 1-s steps, plant kepler")
    for k in range(a.repeat):
        g = None
        if a.fake:
            from fake_guidance import FakeGuidance
            g = FakeGuidance(cfg)
        t0 = time.perf_counter()
        rep = fly(cfg, r, v, guidance=g)
        wall = time.perf_counter() - t0
        print(f"  in-process  sim {rep['sim_time_s']:9.1f} s  wall {wall:7.2f} s  "
              f"-> {rep['sim_time_s'] / wall:8.1f} sim-s/wall-s  (EI reached {rep['reached']})")
        if a.skip_dds:
            continue
        with tempfile.TemporaryDirectory(prefix="bench-cl-") as tmp:
            env = dict(os.environ, ROS_LOG_DIR=str(Path(tmp) / "ros_log"))
            env.pop("ROS_LOCALHOST_ONLY", None)
            cmd = [sys.executable, "-m", "deorbit_guidance.cli", "sim", "--json", "--quiet",
                   "--case", a.case, "--targets", a.targets, "--sequence", a.sequence,
                   "--run-dir", str(Path(tmp) / "run"), "--domain-id",
                   str(1 + (os.getpid() + 53 + k) % 100)] + site_args
            if a.fake:
                cmd += ["--guidance-node-cmd",
                        f"{sys.executable} {ROOT / 'tests' / 'helpers' / 'fake_guidance.py'}"]
            t0 = time.perf_counter()
            res = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
            wall = time.perf_counter() - t0
            if res.returncode != 0:
                print(f"  DDS run failed (rc {res.returncode}):\n{res.stderr}")
                continue
            d = json.loads(res.stdout)
            loop = _loop_wall((Path(tmp) / "run" / "sim_node.log").read_text())
            loop_txt = (f", loop alone {loop:6.2f} s -> {d['sim_time_s'] / loop:8.1f} sim-s/wall-s"
                        if loop else "")
            print(f"  DDS         sim {d['sim_time_s']:9.1f} s  wall {wall:7.2f} s  "
                  f"-> {d['sim_time_s'] / wall:8.1f} sim-s/wall-s (whole run){loop_txt}")
            diff = max(abs(d[k] - rep[k]) / max(abs(rep[k]), 1e-12)
                       for k in ("time_s", "altitude_m", "speed_mps", "fpa_deg", "burn_time_s",
                                 "propellant_kg"))
            print(f"  DDS vs in-process: max relative difference {diff:.2e}, "
                  f"command timeouts {d['command_timeouts']}")


if __name__ == "__main__":
    main()
