"""A scan over the burn start (issue 14, docs/usable_ei.md): does the outer loop find the best
opportunity in its window? BC is solved at burn starts every --step-s seconds across one orbit
from the planner's manual coast, each continued from its neighbour (Solver.march) with a cheap
cold solve where that fails; the plans that meet the crossrange tolerance and the EI
constraints are compared with the planner's own plan for the sequence asked (CBC optimises
the coast, so it can only be as good as the scan's best BC or better).

    python -m validation.burn_start_scan --case elliptic-1 --profile thesis [--sequence CBC]
        [--targets set3] [--step-s 30] [--json]

Exit 0 when the planner's plan burns no more than --tol-pct above the scan's best (the best
accepted scan point, and the crossrange-boundary estimate: linear interpolation of the burn
time to the tolerance between an accepted point and its neighbour dropped by the crossrange),
1 when it does, 2 on bad input.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import PROFILES
from deorbit_guidance.kepler import coast_si, orbital_period_s
from deorbit_guidance.planning import Solver, choose_target, plan_deorbit
from deorbit_guidance.planning.validity import acceptable, usable_for_search
from deorbit_guidance.targets import TargetSpec


def scan(config: GuidanceConfig, r, v, mass_kg, step_s=30.0, other=False):
    """[(burn start s, burn time s or nan, crossrange km, Θ_EI rad, accepted)] over one orbit
    from the manual coast of the target point (the thesis rule, or the other point)."""
    mu = config.profile.mu_m3ps2
    P = orbital_period_s(r, v, mu)
    pt = choose_target(0.0, r, v, config, other)
    c0 = max((math.floor(pt.site_time_s / P) - 1) * P, 0.0)
    solver = Solver(config, "BC", pt.unit)
    n = int(P // step_s) + 1
    rows, prev = [], None
    for i in range(n):
        c = c0 + i * step_s
        rc, vc = coast_si(r, v, c, mu)
        plan = None
        if prev is not None:
            warm = solver.march(prev, c)
            if warm is not None:
                plan = solver.solve(c, rc, vc, mass_kg, warm=warm, quick=True)
        if plan is None or not plan.converged:
            plan = solver.solve(c, rc, vc, mass_kg, cheap=True)
        if plan.converged:
            prev = plan
            ok = acceptable(plan, config.limits, config.limits.burn_time_max_s) and usable_for_search(plan, config)
            rows.append((c, plan.burn_time_s, plan.ei.crossrange_km, plan.ei.range_angle_rad, ok))
        else:
            prev = None
            rows.append((c, math.nan, math.nan, math.nan, False))
    return rows


def boundary_estimate(rows, tol_km):
    """(burn start, burn time) at the crossrange tolerance, interpolated between consecutive
    scan points of which one is accepted and the other dropped by its crossrange; the least."""
    best = None
    for a, b in zip(rows, rows[1:], strict=False):
        if not (math.isfinite(a[1]) and math.isfinite(b[1])) or a[4] == b[4]:
            continue
        good, bad = (a, b) if a[4] else (b, a)
        if not (bad[2] > tol_km >= good[2]):
            continue                      # dropped for another reason
        w = (tol_km - good[2]) / (bad[2] - good[2])
        est = (good[0] + w * (bad[0] - good[0]), good[1] + w * (bad[1] - good[1]))
        if best is None or est[1] < best[1]:
            best = est
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation.burn_start_scan", description=__doc__.split("\n")[0])
    ap.add_argument("--case", required=True)
    ap.add_argument("--profile", default="standard", choices=sorted(PROFILES))
    ap.add_argument("--targets", default="set3")
    ap.add_argument("--sequence", default="CBC")
    ap.add_argument("--step-s", type=float, default=30.0)
    ap.add_argument("--tol-pct", type=float, default=1.0,
                    help="the planner may burn this much more than the scan's best (grid and boundary estimate)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        case = get_case(args.case)
        cfg = GuidanceConfig(targets=TargetSpec(args.targets), sequence=args.sequence, profile=PROFILES[args.profile])
        if not args.step_s > 0:
            raise ValueError("--step-s must be positive")
    except (KeyError, ValueError) as exc:
        print(f"burn_start_scan: {exc}", file=sys.stderr)
        return 2
    r, v = case.state(cfg.profile.mu_m3ps2)
    m = cfg.vehicle.mass_kg
    plan = plan_deorbit(0.0, r, v, m, cfg)
    rows = scan(cfg, r, v, m, args.step_s)
    ok = [x for x in rows if x[4]]
    best = min(ok, key=lambda x: x[1]) if ok else None
    edge = boundary_estimate(rows, cfg.limits.crossrange_tol_m / 1e3)
    floor = min([x for x in (best[1] if best else None, edge[1] if edge else None) if x is not None], default=None)
    verdict = plan.converged and (floor is None or plan.burn_time_s <= floor * (1 + args.tol_pct / 100.0))
    out = {"case": args.case, "profile": args.profile, "targets": args.targets, "sequence": args.sequence,
           "planner_burn_s": plan.burn_time_s if plan.converged else None,
           "planner_burn_start_s": plan.t0_s + (plan.arcs[1].start_s if plan.arcs and plan.arcs[0].kind == "coast"
                                                else 0.0),
           "scan_best": None if best is None else {"burn_start_s": best[0], "burn_s": best[1],
                                                   "crossrange_km": best[2], "ei_range_rad": best[3]},
           "boundary_estimate": None if edge is None else {"burn_start_s": edge[0], "burn_s": edge[1]},
           "points": len(rows), "accepted": len(ok), "ok": verdict,
           "rows": [{"burn_start_s": c, "burn_s": b, "crossrange_km": cr, "ei_range_rad": th, "accepted": a}
                    for c, b, cr, th, a in rows]}
    if args.json:
        print(json.dumps(out, default=lambda x: x.item() if hasattr(x, "item") else str(x)))
    else:
        print(f"{args.case} {args.targets} {args.sequence} profile {args.profile}: planner "
              f"{out['planner_burn_s']} s; scan of {len(rows)} BC burn starts every {args.step_s:g} s: "
              f"{len(ok)} accepted, best {None if best is None else round(best[1], 1)} s at "
              f"{None if best is None else round(best[0])} s (crossrange "
              f"{None if best is None else round(best[2])} km), crossrange-boundary estimate "
              f"{None if edge is None else round(edge[1], 1)} s -> {'ok' if verdict else 'CHEAPER FOUND'}")
    return 0 if verdict else 1


if __name__ == "__main__":
    sys.exit(main())
