"""How far BCBC's final coast can be held (docs/usable_ei.md, "Where the held coast does not
reach 600 s"): from the BCBC search's plan (its zero-coast bound BCB where BCBC degenerates),
Solver.hold_final_coast in steps of --step-s up to the minimum final coast + 1 s; prints the
last coast reached, its burns and its propellant (standard profile, Keplerian guidance model).

    python -m validation.held_coast_reach --rows circular-2:set3,circular-1:set5 [--step-s 50]

Exit 0, or 2 on bad input (one line).
"""
from __future__ import annotations

import argparse
import sys

from deorbit_guidance.cases import CASES
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.planning import Solver, plan_deorbit
from deorbit_guidance.targets import TargetSpec


def reach(case: str, targets: str, step_s: float) -> str:
    """One row: the held coast's reach from the BCBC search's plan."""
    cfg = GuidanceConfig(targets=TargetSpec(targets), sequence="BCBC")
    r, v = CASES[case].state(cfg.profile.mu_m3ps2)
    p = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    if not p.converged:
        return f"{case} {targets}: no BCBC plan ({p.reason})"
    solver = Solver(cfg, "BCBC", p.target_unit)
    goal = cfg.ei_constraints.min_final_coast_s + 1.0
    held, at = p, None
    c = step_s
    while True:
        c = min(c, goal)
        q = solver.hold_final_coast(held, c, max_steps=200)
        if not q.converged:
            break
        held, at = q, c
        if c >= goal:
            break
        c += step_s
    arcs = ", ".join(f"{a.kind[0]} {a.duration_s:.0f} s" for a in held.arcs)
    return (f"{case} {targets}: search plan {p.sequence} {p.propellant_kg:.0f} kg; held to "
            f"{'nothing' if at is None else f'{at:.0f} s'}: {held.propellant_kg:.0f} kg [{arcs}]")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation.held_coast_reach", description=__doc__.split("\n")[0])
    ap.add_argument("--rows", required=True, help="comma list of case:targets")
    ap.add_argument("--step-s", type=float, default=50.0)
    args = ap.parse_args(argv)
    try:
        rows = [tuple(x.split(":")) for x in args.rows.split(",") if x.strip()]
        for row in rows:
            if len(row) != 2 or row[0] not in CASES:
                raise ValueError(f"bad row {':'.join(row)!r} (case:targets, a catalogue case)")
            TargetSpec(row[1])
        if not args.step_s > 0:
            raise ValueError(f"--step-s must be positive, got {args.step_s}")
    except (KeyError, ValueError) as exc:
        print(f"held_coast_reach: {exc}", file=sys.stderr)
        return 2
    for case, targets in rows:
        print(reach(case, targets, args.step_s), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
