"""A scan over the burn start (issue 14, docs/usable_ei.md): does the outer loop find the best
opportunity in its window? BC is solved at burn starts every --step-s seconds across one orbit
from the planner's manual coast (and across the orbit centred on the planner's burn start), each continued from its neighbour (Solver.march) with a cheap
cold solve where that fails; the plans that meet the crossrange tolerance and the EI
constraints are compared with the planner's own plan for the sequence asked (CBC optimises
the coast, so it can only be as good as the scan's best BC or better).

    python -m validation.burn_start_scan --case elliptic-1 --profile thesis [--sequence CBC]
        [--targets set3] [--step-s 30] [--json]
    python -m validation.burn_start_scan --cases all --profile thesis --step-s 120 [--resume]
        [--out-md docs/burn_start_scan.md] [--out-json docs/burn_start_scan.json]

Exit 0 when the planner's plan burns no more than --tol-pct above the scan's best (the best
accepted scan point, and the crossrange-boundary estimate: linear interpolation of the burn
time to the tolerance between an accepted point and its neighbour dropped by the crossrange),
1 when it does (on any case), 2 on bad input. With --cases each case's row is appended to
OUT_JSON.partial.jsonl as soon as it is known (--resume runs only the missing ones) and the
table is written to OUT_MD.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from deorbit_guidance.cases import get_case, parse_case_list
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import PROFILES
from deorbit_guidance.kepler import coast_si, orbital_period_s
from deorbit_guidance.planning import Solver, choose_target, plan_deorbit
from deorbit_guidance.planning.validity import acceptable, usable_for_search
from deorbit_guidance.targets import TargetSpec

BMAX_WIDEN = 2.5      # the outer loop's widest burn-time bound (outer_loop._plan_kepler): scan points
                      # up to it count, so a planner burn above the nominal bound is compared too


def scan(config: GuidanceConfig, r, v, mass_kg, step_s=30.0, other=False, around_s=None, seed=None):
    """[(burn start s, burn time s or nan, crossrange km, Θ_EI rad, accepted)] over one orbit
    from the manual coast of the target point (the thesis rule, or the other point), and over
    the orbit centred on `around_s` (the planner's burn start: its crossrange window may lie on
    a later orbit); both on one grid of step_s. Each point is continued from its converged
    neighbour, forwards then backwards, with a cheap cold solve where that fails. `seed`: the
    planner's converged plan, whose first burn starts at `around_s`; BC re-solved there from it
    starts a continuation of its own both ways (long burns, where no cold solve converges)."""
    mu = config.profile.mu_m3ps2
    P = orbital_period_s(r, v, mu)
    pt = choose_target(0.0, r, v, config, other)
    c0 = max((math.floor(pt.site_time_s / P) - 1) * P, 0.0)
    starts = [c0 + i * step_s for i in range(int(P // step_s) + 1)]
    if around_s is not None and math.isfinite(around_s):
        k0 = math.ceil((around_s - 0.5 * P - c0) / step_s)
        k1 = math.floor((around_s + 0.5 * P - c0) / step_s)
        starts = sorted(set(starts) | {c0 + k * step_s for k in range(k0, k1 + 1) if c0 + k * step_s >= 0.0})
    solver = Solver(config, "BC", pt.unit)
    plans: list = [None] * len(starts)

    def continued(i, prev):
        """The BC plan at starts[i] marched from prev, or None."""
        if prev is None or abs(starts[i] - prev.t0_s) > 1.5 * step_s:
            return None                    # across a gap between the two spans: no neighbour
        warm = solver.march(prev, starts[i])
        if warm is None:
            return None
        plan = solver.solve(starts[i], *coast_si(r, v, starts[i], mu), mass_kg, warm=warm, quick=True)
        return plan if plan.converged else None

    def sweep(order, prev):
        for i in order:
            if plans[i] is None:
                plans[i] = continued(i, prev)
            prev = plans[i]

    prev = None
    for i, c in enumerate(starts):     # forwards, a cheap cold solve where the continuation fails
        plan = continued(i, prev)
        if plan is None:
            cold = solver.solve(c, *coast_si(r, v, c, mu), mass_kg, cheap=True)
            plan = cold if cold.converged else None
        plans[i] = prev = plan
    sweep(range(len(starts) - 1, -1, -1), None)      # backwards into what the cold solves missed
    if seed is not None and seed.converged and around_s is not None:
        at = solver.solve(around_s, *coast_si(r, v, around_s, mu), mass_kg, warm=seed, quick=True)
        if at.converged:
            k = int(np.searchsorted(starts, around_s))
            sweep(range(k, len(starts)), at)
            sweep(range(k - 1, -1, -1), at)
    bmax = config.limits.burn_time_max_s * BMAX_WIDEN
    rows = []
    for c, plan in zip(starts, plans, strict=True):
        if plan is None:
            rows.append((c, math.nan, math.nan, math.nan, False))
        else:
            ok = acceptable(plan, config.limits, bmax) and usable_for_search(plan, config)
            rows.append((c, plan.burn_time_s, plan.ei.crossrange_km, plan.ei.range_angle_rad, ok))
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


def run_case(case_name, profile, targets, sequence, step_s, tol_pct):
    """The planner's plan for one case and the scan over its burn start: one row (dict)."""
    case = get_case(case_name)
    cfg = GuidanceConfig(targets=TargetSpec(targets), sequence=sequence, profile=PROFILES[profile])
    r, v = case.state(cfg.profile.mu_m3ps2)
    m = cfg.vehicle.mass_kg
    t0 = time.process_time()
    plan = plan_deorbit(0.0, r, v, m, cfg)
    t1 = time.process_time()
    tb = None
    other = False
    if plan.converged:
        tb = plan.t0_s + (plan.arcs[1].start_s if plan.arcs and plan.arcs[0].kind == "coast" else 0.0)
        first = choose_target(0.0, r, v, cfg).unit
        other = bool(np.dot(np.asarray(plan.target_unit, float), np.asarray(first, float)) < 1.0 - 1e-9)
    rows = scan(cfg, r, v, m, step_s, other=other, around_s=tb, seed=plan if plan.converged else None)
    t2 = time.process_time()
    ok = [x for x in rows if x[4]]
    best = min(ok, key=lambda x: x[1]) if ok else None
    edge = boundary_estimate(rows, cfg.limits.crossrange_tol_m / 1e3)
    floor = min([x for x in (best[1] if best else None, edge[1] if edge else None) if x is not None], default=None)
    verdict = plan.converged and (floor is None or plan.burn_time_s <= floor * (1 + tol_pct / 100.0))
    return {"case": case_name, "profile": profile, "targets": targets, "sequence": sequence, "step_s": step_s,
            "planner_burn_s": plan.burn_time_s if plan.converged else None,
            "planner_reason": "" if plan.converged else plan.reason,
            "planner_burn_start_s": (plan.t0_s + (plan.arcs[1].start_s if plan.arcs and plan.arcs[0].kind == "coast"
                                                  else 0.0)) if plan.converged else None,
            "planner_crossrange_km": plan.ei.crossrange_km if plan.converged else None,
            "planner_other_point": other,
            "planner_ei_range_rad": plan.ei.range_angle_rad if plan.converged else None,
            "scan_from_s": rows[0][0] if rows else None, "scan_to_s": rows[-1][0] if rows else None,
            "scan_best": None if best is None else {"burn_start_s": best[0], "burn_s": best[1],
                                                    "crossrange_km": best[2], "ei_range_rad": best[3]},
            "boundary_estimate": None if edge is None else {"burn_start_s": edge[0], "burn_s": edge[1]},
            "points": len(rows), "converged": sum(1 for x in rows if math.isfinite(x[1])), "accepted": len(ok),
            "ok": bool(verdict), "planner_cpu_s": t1 - t0, "scan_cpu_s": t2 - t1,
            "rows": [{"burn_start_s": c, "burn_s": b, "crossrange_km": cr, "ei_range_rad": th, "accepted": a}
                     for c, b, cr, th, a in rows]}


def _f(x, fmt="{:.1f}"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def render(results, cases, cmd, commit, tol_pct) -> str:
    """docs/burn_start_scan.md: per case, the planner's burn against the scan's cheapest."""
    by = {r["case"]: r for r in results}
    done = [by[c] for c in cases if c in by]
    bad = [r for r in done if not r["ok"]]
    cpu = sum(r["planner_cpu_s"] + r["scan_cpu_s"] for r in done)
    out = ["# The outer loop against a scan over the burn start", "",
           f"Generated by `{cmd}` ({time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}, commit {commit}).", "",
           "Does the outer loop (`deorbit_guidance/planning/outer_loop.py`) find the best opportunity in its window? "
           "For each catalogue case the planner's plan (the sequence below, Keplerian guidance model) is compared "
           "with BC solved at burn starts every `step` seconds across one orbit from the planner's manual coast "
           "(the thesis rule's target point, or the other point when the planner's plan is there), and "
           "across the orbit centred on the planner's burn start (\"scan span\": first and last start), "
           "each continued from its neighbour with a cheap cold solve where "
           "that fails (`validation/burn_start_scan.py`). **scan best**: the least burn among the scan points "
           "that meet the crossrange tolerance, the profile's EI constraints and the outer loop's widest burn-time "
           "bound (2.5 × the nominal); **boundary**: the burn "
           "interpolated to the crossrange tolerance between an accepted point and its neighbour dropped by the "
           "crossrange (linear, an estimate). A case is **ok** when the planner burns at most "
           f"{tol_pct:g} % above the lesser of the two (CBC optimises its leading coast, so it can only be as "
           "good as the scan's BC or better; a planner burn well below the scan's is an opportunity outside the "
           "scanned orbit or on the other target point). \"no scan point accepted\": every converged scan "
           "point breaks the crossrange tolerance (or an EI constraint), or the continuation along the scanned "
           "orbit found none; the planner's plan then has nothing to be compared with.", "",
           f"**{len(done)} of {len(cases)} cases** run, **{len(done) - len(bad)} ok**"
           + (f", **not ok: {', '.join(r['case'] for r in bad)}**" if bad else "")
           + f"; CPU {cpu:.0f} s in total (planner and scan).", ""]
    commits = {}
    for r in done:
        commits[r.get("commit", "?")] = commits.get(r.get("commit", "?"), 0) + 1
    out += ["Rows by the commit they ran at: " + ", ".join(f"{c} ({n})" for c, n in commits.items()) + ".", ""]
    unmatched = [r for r in done if r["planner_burn_s"] is None or (r["scan_best"] is None
                                                                      and r["boundary_estimate"] is None)]
    if unmatched:
        out += ["Not matched (nothing to compare): " + "; ".join(
            f"{r['case']}: " + (f"the planner has no plan ({r['planner_reason']})" if r["planner_burn_s"] is None
                                else "the planner burns {:.1f} s".format(r["planner_burn_s"]))
            + f", the scan {r['converged']} of {r['points']} BC points converged, {r['accepted']} accepted"
            for r in unmatched) + ".", ""]
    if len(done) < len(cases):
        out += [f"Not run yet: {', '.join(c for c in cases if c not in by)} (rerun the command with `--resume`).", ""]
    out += ["| case | planner burn s | burn start s | crossrange km | Θ_EI rad | scan: span s | step s | points (converged, "
            "accepted) | scan best burn s | at burn start s | crossrange km | Θ_EI rad | boundary burn s | "
            "planner / scan best | result | CPU s |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in done:
        b, e = r["scan_best"] or {}, r["boundary_estimate"] or {}
        floor = min([x for x in (b.get("burn_s"), e.get("burn_s")) if x is not None], default=None)
        ratio = r["planner_burn_s"] / floor if (r["planner_burn_s"] and floor) else None
        if not r["ok"]:
            res = "**CHEAPER FOUND**" if r["planner_burn_s"] else f"**no plan**: {r['planner_reason']}"
        else:
            res = "ok" if floor is not None else "ok (no scan point accepted)"
        out.append(f"| {r['case']} | {_f(r['planner_burn_s'])} | {_f(r['planner_burn_start_s'], '{:.0f}')} | "
                   f"{_f(r['planner_crossrange_km'], '{:.0f}')} | {_f(r['planner_ei_range_rad'], '{:.3f}')} | "
                   f"{_f(r['scan_from_s'], '{:.0f}')}-{_f(r['scan_to_s'], '{:.0f}')} | {r['step_s']:g} | {r['points']} ({r['converged']}, {r['accepted']}) | {_f(b.get('burn_s'))} | "
                   f"{_f(b.get('burn_start_s'), '{:.0f}')} | {_f(b.get('crossrange_km'), '{:.0f}')} | "
                   f"{_f(b.get('ei_range_rad'), '{:.3f}')} | {_f(e.get('burn_s'))} | {_f(ratio, '{:.3f}')} | {res} | "
                   f"{r['planner_cpu_s'] + r['scan_cpu_s']:.0f} |")
    return "\n".join(out) + "\n"


def _catalogue(args, cases) -> int:
    """--cases: every case's row to the partial file, then OUT_MD and OUT_JSON."""
    partial = Path(args.out_json + ".partial.jsonl")
    keys = ("profile", "targets", "sequence", "step_s")
    results = []
    if args.resume and partial.exists():
        results = [json.loads(line) for line in partial.read_text().splitlines() if line.strip()]
        results = [x for x in results if all(x.get(k) == getattr(args, k) for k in keys)]
    elif partial.exists():
        partial.unlink()
    have = {x["case"] for x in results}
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).resolve().parent).stdout.strip() or "?"
    partial.parent.mkdir(parents=True, exist_ok=True)
    with partial.open("a") as fh:
        for c in cases:
            if c in have:
                continue
            row = run_case(c, args.profile, args.targets, args.sequence, args.step_s, args.tol_pct)
            row["commit"] = commit
            results.append(row)
            fh.write(json.dumps(row, default=_jsonable) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
            b = row["scan_best"]
            print(f"{c}: planner {_f(row['planner_burn_s'])} s, scan best {_f(b['burn_s'] if b else None)} s "
                  f"-> {_verdict(row)} ({row['planner_cpu_s'] + row['scan_cpu_s']:.0f} "
                  "CPU s)", flush=True)
    cmd = ("python -m validation.burn_start_scan --cases " + args.cases + f" --profile {args.profile} --targets "
           f"{args.targets} --sequence {args.sequence} --step-s {args.step_s:g}")
    Path(args.out_json).write_text(json.dumps({"rows": [{k: x[k] for k in x if k != "rows"} for x in results]},
                                              indent=1, default=_jsonable) + "\n")
    Path(args.out_md).write_text(render(results, cases, cmd, commit, args.tol_pct))
    print(f"wrote {args.out_md} and {args.out_json}")
    return 0 if all(x["ok"] for x in results) else 1


def _verdict(row) -> str:
    return "ok" if row["ok"] else ("CHEAPER FOUND" if row["planner_burn_s"] else "NO PLAN")


def _jsonable(x):
    if hasattr(x, "item"):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x if isinstance(x, (int, float)) else str(x)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation.burn_start_scan", description=__doc__.split("\n")[0])
    one = ap.add_mutually_exclusive_group(required=True)
    one.add_argument("--case", help="one catalogue case")
    one.add_argument("--cases", help="all, circular, elliptic or a comma list: the table (--out-md)")
    ap.add_argument("--profile", default="standard", choices=sorted(PROFILES))
    ap.add_argument("--targets", default="set3")
    ap.add_argument("--sequence", default="CBC")
    ap.add_argument("--step-s", type=float, default=30.0)
    ap.add_argument("--tol-pct", type=float, default=1.0,
                    help="the planner may burn this much more than the scan's best (grid and boundary estimate)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--out-md", default="docs/burn_start_scan.md")
    ap.add_argument("--out-json", default="docs/burn_start_scan.json")
    ap.add_argument("--resume", action="store_true", help="with --cases: reuse the rows in OUT_JSON.partial.jsonl")
    args = ap.parse_args(argv)
    try:
        cases = parse_case_list(args.cases) if args.cases else [get_case(args.case).name]
        TargetSpec(args.targets)
        if not args.step_s > 0:
            raise ValueError("--step-s must be positive")
    except (KeyError, ValueError) as exc:
        print(f"burn_start_scan: {exc}", file=sys.stderr)
        return 2
    if args.cases:
        return _catalogue(args, cases)
    out = run_case(cases[0], args.profile, args.targets, args.sequence, args.step_s, args.tol_pct)
    best, edge = out["scan_best"], out["boundary_estimate"]
    if args.json:
        print(json.dumps(out, default=_jsonable))
    else:
        print(f"{args.case} {args.targets} {args.sequence} profile {args.profile}: planner "
              f"{out['planner_burn_s']} s; scan of {out['points']} BC burn starts every {args.step_s:g} s: "
              f"{out['accepted']} accepted, best {None if best is None else round(best['burn_s'], 1)} s at "
              f"{None if best is None else round(best['burn_start_s'])} s (crossrange "
              f"{None if best is None else round(best['crossrange_km'])} km), crossrange-boundary estimate "
              f"{None if edge is None else round(edge['burn_s'], 1)} s -> {_verdict(out)}")
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
