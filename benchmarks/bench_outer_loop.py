"""Wall time of the outer loop (planning.plan_deorbit: target point, manual coast, burn-start
search) per case and sequence, from the catalogue state.

    .venv/bin/python -m benchmarks.bench_outer_loop circular-15:CBC elliptic-10:CBC elliptic-10:BC
    .venv/bin/python -m benchmarks.bench_outer_loop --targets set3 --profile standard circular-25:BC

Prints one line per case: converged, burn time, manual coast, iterations, wall seconds.
"""
from __future__ import annotations

import argparse
import os
import time

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import PROFILES
from deorbit_guidance.planning import plan_deorbit
from deorbit_guidance.targets import TargetSpec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("specs", nargs="+", metavar="CASE:SEQUENCE")
    ap.add_argument("--targets", default="set3")
    ap.add_argument("--profile", default="standard", choices=sorted(PROFILES))
    a = ap.parse_args(argv)
    print(f"# load average at start {os.getloadavg()[0]:.2f} (2 cores); targets {a.targets}, profile {a.profile}")
    for spec in a.specs:
        case, _, seq = spec.partition(":")
        cfg = GuidanceConfig(targets=TargetSpec(a.targets), sequence=seq or "CBC", profile=PROFILES[a.profile])
        r, v = get_case(case).state(cfg.profile.mu_m3ps2)
        t = time.perf_counter()
        p = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
        print(f"{case} {cfg.sequence}: converged={p.converged} flown_as={p.sequence} burn={p.burn_time_s:.3f} s "
              f"manual_coast={p.manual_coast_s:.0f} s iterations={p.iterations} wall={time.perf_counter() - t:.1f} s"
              + (f"  ({p.reason})" if p.reason else ""), flush=True)


if __name__ == "__main__":
    main()
