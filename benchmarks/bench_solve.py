"""Solver speed on this machine: cold solve, full outer loop, and warm 1 Hz re-solves.

    .venv/bin/python benchmarks/bench_solve.py [--case circular-15] [--targets set3] [--repeat 20]

cold:   Solver.solve from the state after the thesis's manual coast (whole orbits, the outer
        loop's first solve), no warm start
outer:  plan_deorbit from the catalogue state (target choice, manual coast, crossrange search)
warm:   every re-solve of a closed-loop run with the plant (1 s steps, previous plan as start)
"""
from __future__ import annotations

import argparse
import math
import statistics
import time

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.guidance import Guidance
from deorbit_guidance.interfaces import Phase
from deorbit_guidance.kepler import coast_si, orbital_period_s
from deorbit_guidance.planning import Solver, choose_target, plan_deorbit
from deorbit_guidance.targets import TargetSpec
from sim_node.plant import Plant

COLD_LIMIT_MS = 100.0            # issue 2: cold solve of circular-15
WARM_MEDIAN_LIMIT_MS = 5.0       # and the median warm re-solve


def stats(xs):
    xs = sorted(xs)
    return {"n": len(xs), "median_ms": statistics.median(xs), "p90_ms": xs[int(0.9 * (len(xs) - 1))],
            "max_ms": xs[-1]}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="circular-15")
    ap.add_argument("--targets", default="set3")
    ap.add_argument("--sequence", default="CBC")
    ap.add_argument("--repeat", type=int, default=20)
    a = ap.parse_args(argv)
    cfg = GuidanceConfig(targets=TargetSpec(a.targets), sequence=a.sequence)
    r, v = get_case(a.case).state(cfg.profile.mu_m3ps2)
    m = cfg.vehicle.mass_kg
    plan_deorbit(0.0, r, v, m, cfg)                                   # warm up imports/caches
    outer = []
    for _ in range(max(3, a.repeat // 4)):
        t = time.perf_counter()
        plan = plan_deorbit(0.0, r, v, m, cfg)
        outer.append((time.perf_counter() - t) * 1e3)
    pt = choose_target(0.0, r, v, cfg)
    period = orbital_period_s(r, v, cfg.profile.mu_m3ps2)
    c0 = max((math.floor(pt.site_time_s / period) - 1) * period, 0.0)
    rc, vc = coast_si(r, v, c0, cfg.profile.mu_m3ps2)
    solver = Solver(cfg, a.sequence, plan.target_unit)
    cold = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        p = solver.solve(c0, rc, vc, m)
        cold.append((time.perf_counter() - t) * 1e3)
        if not p.converged:
            raise SystemExit(f"cold solve failed: {p.reason}")
    g = Guidance(cfg)
    plant = Plant(r, v, mass_kg=m, mu_m3ps2=cfg.profile.mu_m3ps2)
    warm, iters = [], []
    while True:
        st = plant.state
        t = time.perf_counter()
        out = g.update(st.t_s, st.r_m, st.v_mps, st.mass_kg)
        dt = (time.perf_counter() - t) * 1e3
        if out.phase in (Phase.BURN, Phase.COAST) and g.plan_id > 1:
            warm.append(dt)
            iters.append(out.iterations)
        if plant.advance(1.0, out.engine_on, out.direction_eci, out.switch_after_s).ei_reached:
            break
    print(f"case {a.case} {a.sequence} {a.targets}: burn {plan.burn_time_s:.2f} s, manual coast {plan.manual_coast_s:.1f} s")
    out = {}
    for name, xs in (("cold solve", cold), ("outer loop", outer), ("warm re-solve", warm)):
        s = out[name] = stats(xs)
        print(f"  {name:14s} n={s['n']:4d}  median {s['median_ms']:7.2f} ms  p90 {s['p90_ms']:7.2f} ms  max {s['max_ms']:7.2f} ms")
    print(f"  warm iterations: median {statistics.median(iters):.0f}, max {max(iters)}")
    cold_ok = out["cold solve"]["median_ms"] <= COLD_LIMIT_MS
    warm_ok = out["warm re-solve"]["median_ms"] <= WARM_MEDIAN_LIMIT_MS
    print(f"  targets: cold <= {COLD_LIMIT_MS:g} ms {'met' if cold_ok else 'MISSED'} (median), "
          f"warm <= {WARM_MEDIAN_LIMIT_MS:g} ms median {'met' if warm_ok else 'MISSED'}")
    return out


if __name__ == "__main__":
    main()
