"""Convex method speed on this machine: compile, cold and warm solves, and optionally the
closed loop with ConvexGuidance and the plant.

    nice -n 10 .venv/bin/python benchmarks/bench_convex.py [--case circular-15] [--targets set3]
        [--repeat 5] [--warm-cycles 50] [--closed-loop] [--json out.json]

first, cold, warm: `deorbit bench`'s convex rows (cli/bench.py bench_convex): the first
         solve_convex in the process, cold solves from the indirect plan's ignition state, and
         the re-solves of the burn's first --warm-cycles guidance cycles (1 s apart)
closed loop: ConvexGuidance + sim_node.plant.Plant via closed_loop.fly; the EI miss and the
         guidance cycle times (first update = target point + ignition search)
dds:     `deorbit sim --method convex` over real DDS (sim and guidance nodes as processes, the
         recorder with --bag): the EI miss and the solve times the guidance node reported in its
         GuidanceStatus (cold: the first plan; warm: the re-solves in the burn), from the bag
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

from deorbit_guidance.cases import get_case
from deorbit_guidance.cli.bench import bench_convex
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.convex import ConvexGuidance
from deorbit_guidance.targets import TargetSpec


def stats(xs):
    xs = sorted(xs)
    return {"n": len(xs), "median_ms": statistics.median(xs), "p99_ms": xs[min(len(xs) - 1, int(0.99 * len(xs)))],
            "max_ms": xs[-1], "min_ms": xs[0]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", default="circular-15")
    ap.add_argument("--targets", default="set3")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--warm-cycles", type=int, default=50, help="warm re-solves along the burn, 1 s apart")
    ap.add_argument("--closed-loop", action="store_true")
    ap.add_argument("--dds", action="store_true", help="also `deorbit sim --method convex` over DDS")
    ap.add_argument("--domain-id", type=int, default=53, help="ROS_DOMAIN_ID of the --dds run")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    cfg = GuidanceConfig(targets=TargetSpec(name=a.targets))
    r, v = get_case(a.case).state(cfg.profile.mu_m3ps2)
    m0 = cfg.vehicle.mass_kg
    out = {"case": a.case, **bench_convex(a.case, a.targets, a.repeat, a.warm_cycles)}
    if a.closed_loop:
        from deorbit_guidance.closed_loop import fly
        g = ConvexGuidance(cfg)
        t = time.perf_counter()
        rep = fly(cfg, r, v, m0, guidance=g, case_name=a.case)
        fpa, speed = cfg.targets.ideal(rep["range_angle_rad"])
        ct = g.cycle_times_ms
        out["closed_loop"] = {"wall_s": time.perf_counter() - t, "reached": rep["reached"],
                              "fpa_miss_deg": rep["fpa_deg"] - fpa, "speed_miss_mps": rep["speed_mps"] - speed,
                              "propellant_kg": rep["propellant_kg"], "first_update_ms": ct[0],
                              "cycles_solved": len(ct) - 1, "cycle": stats(ct[1:]) if len(ct) > 1 else None}
    if a.dds:
        out["dds"] = dds_run(a.case, a.targets, a.domain_id)
    print(json.dumps(out, indent=1, default=float))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1, default=float)
    return 0


def dds_run(case, targets, domain_id, timeout_s=1500.0):
    """`deorbit sim --method convex` over DDS with a bag; the report and the solve times."""
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from deorbit_guidance.interfaces import PHASE_NAMES, STATUS_TOPIC, Phase
    from deorbit_guidance.recording.reader import read_bag
    with tempfile.TemporaryDirectory(prefix="bench_convex_dds_") as tmp:
        env = dict(os.environ, ROS_LOG_DIR=str(Path(tmp) / "ros"))
        t = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "sim", "--method", "convex", "--case", case,
                            "--targets", targets, "--domain-id", str(domain_id), "--json", "--quiet",
                            "--bag", str(Path(tmp) / "bag"), "--run-dir", str(Path(tmp) / "run"),
                            "--timeout-s", str(timeout_s)], capture_output=True, text=True, env=env,
                           timeout=timeout_s + 120)
        wall = time.perf_counter() - t
        if not p.stdout.strip().startswith("{"):
            return {"ok": False, "returncode": p.returncode, "stderr": p.stderr[-2000:]}
        rep = json.loads(p.stdout)
        solves = []                     # (phase, solve_time_ms) of the answers that solved
        for m in read_bag(Path(tmp) / "bag"):
            if m.topic.endswith(STATUS_TOPIC) and m.message.solve_time_ms > 0:
                solves.append((int(m.message.phase), float(m.message.solve_time_ms)))
    burn = [ms for ph, ms in solves[1:] if ph == int(Phase.BURN)]
    return {"ok": rep["ok"], "reached": rep["reached"], "wall_s": wall, "returncode": p.returncode,
            "fpa_err_deg": rep["verdict"]["fpa_err_deg"], "speed_err_mps": rep["verdict"]["speed_err_mps"],
            "propellant_kg": rep["propellant_kg"], "crossrange_km": rep["crossrange_km"],
            "command_timeouts": rep["command_timeouts"], "timeouts_burning": rep["timeouts_burning"],
            "cold_first_plan_ms": solves[0][1] if solves else None,
            "cold_phase": PHASE_NAMES.get(solves[0][0], "") if solves else None,
            "warm_burn": stats(burn) if burn else None,
            "solved_before_ignition": len([1 for ph, _ in solves[1:] if ph != int(Phase.BURN)]),
            "answer_latency_ms": rep.get("answer_latency_ms")}


if __name__ == "__main__":
    raise SystemExit(main())
