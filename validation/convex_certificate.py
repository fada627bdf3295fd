"""Convex certificate of the indirect plans (issue 19): over the catalogue cases and target
sets, solve each case with the indirect method (planning.plan_deorbit, the default CBC
sequence) and with the convex method (deorbit_guidance.convex) from the same state with the
same ignition time and targeted point, and compare propellant, burn structure, EI
conditions, the relaxation's slack and the primer vector recovered from the SOCP duals
against the indirect primer.

    nice -n 10 .venv/bin/python -m validation.convex_certificate [--cases all] [--sets set3,set5]
        [--budget-s 60] [--deadline-utc 22:05] [--out docs/convex.md] [--json docs/convex.json]

Rows are written as they finish (the JSON after every row), so a run stopped by
--deadline-utc still leaves a table of the cases that fit, and the doc says how many.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from deorbit_guidance.cases import get_case, parse_case_list
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.convex import solve_convex, warm_from_directions
from deorbit_guidance.convex.dynamics import coast
from deorbit_guidance.planning import plan_deorbit
from deorbit_guidance.targets import TargetSpec
from deorbit_guidance.units import Scales

PROP_TOL_PCT = 0.2


def _angle_deg(a, b):
    c = float(np.clip(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))
    return math.degrees(math.acos(c))


def _primer_angles(ind, cvx, lead):
    """Angles (deg) at the convex burn nodes between the convex dual primer / thrust direction
    and the indirect primer at the same time; and the median over the interior nodes."""
    ang_p, ang_u = [], []
    for k, tn in enumerate(cvx.times_s):
        d_ind = ind.direction_at(min(lead + float(tn), lead + ind.burn_time_s - 1e-6))
        if d_ind is None:
            continue
        ang_u.append(_angle_deg(cvx.direction_eci[k], d_ind))
        if cvx.primer_eci is not None:
            ang_p.append(_angle_deg(cvx.primer_eci[k], d_ind))
    return ang_p, ang_u, float(np.median(ang_p[1:-1])) if len(ang_p) > 2 else float("nan")


def certify(case_name: str, set_name: str, budget_s: float = 40.0, cold_budget_s: float = 20.0) -> dict:
    """One row: the indirect plan and the convex plan from its state and ignition time."""
    cfg = GuidanceConfig(targets=TargetSpec(name=set_name))
    r, v = get_case(case_name).state(cfg.profile.mu_m3ps2)
    m0 = cfg.vehicle.mass_kg
    row = {"case": case_name, "set": set_name}
    t = time.perf_counter()
    ind = plan_deorbit(0.0, r, v, m0, cfg)
    row["indirect_s"] = time.perf_counter() - t
    row["indirect_converged"] = bool(ind.converged)
    if not ind.converged:
        row["note"] = f"indirect: {ind.reason}"
        return row
    burns = [a for a in ind.arcs if a.kind == "burn"]
    row["indirect_sequence"] = ind.sequence
    row["indirect_burn_s"] = ind.burn_time_s
    row["indirect_prop_kg"] = ind.propellant_kg
    row["indirect_ei"] = {k: float(ind.ei[k]) for k in ("fpa_deg", "speed_mps", "range_angle_rad", "crossrange_km")}
    if len(burns) != 1:
        row["note"] = f"indirect plan {ind.sequence} has {len(burns)} burns; the convex method plans one"
        return row
    lead = float(burns[0].start_s)
    sc = Scales(cfg.profile.mu_m3ps2, m0, cfg.profile.r_ref_m)
    rc, vc = coast(r / sc.length_m, v / sc.velocity_mps, ind.manual_coast_s / sc.time_s, 0.0)
    rc, vc = rc * sc.length_m, vc * sc.velocity_mps
    t = time.perf_counter()
    cvx = solve_convex(ind.t0_s, rc, vc, m0, cfg, ind.target_unit, "CBC" if lead > 0 else "BC",
                       budget_s=cold_budget_s, coast_s=lead if lead > 0 else None)
    row["cold_converged"] = bool(cvx.converged)
    row["cold_s"] = time.perf_counter() - t
    row["cold_prop_diff_pct"] = (100.0 * (cvx.propellant_kg / ind.propellant_kg - 1.0) if cvx.converged
                                 else float("nan"))
    row["cold_reason"] = cvx.reason
    row["reference"] = "cold"
    row["cold_primer_angle_median_deg"] = _primer_angles(ind, cvx, lead)[2] if cvx.converged else float("nan")
    # and from the indirect burn (digest §15.5.4): the same local optimum, whose dual primer is
    # compared; the cold plan is kept when it is the better one (or the other fails)
    r_ig, v_ig = coast(rc / sc.length_m, vc / sc.velocity_mps, lead / sc.time_s, 0.0)
    warm = warm_from_directions(ind.t0_s, lead, ind.burn_time_s,
                                lambda dt: ind.direction_at(lead + min(dt, ind.burn_time_s - 1e-6)),
                                r_ig * sc.length_m, v_ig * sc.velocity_mps)
    alt = solve_convex(ind.t0_s, rc, vc, m0, cfg, ind.target_unit, "CBC" if lead > 0 else "BC",
                       budget_s=budget_s, coast_s=lead if lead > 0 else None, warm=warm)
    row["warm_converged"] = bool(alt.converged)
    if alt.converged and (not cvx.converged or alt.propellant_kg < cvx.propellant_kg * (1 + 1e-6)):
        cvx = alt
        row["reference"] = "indirect"
    row["convex_s"] = time.perf_counter() - t
    row["convex_converged"] = bool(cvx.converged)
    row["convex_reason"] = cvx.reason
    row["iterations"], row["socp_solves"] = cvx.iterations, cvx.socp_solves
    if cvx.ei is None:
        return row
    row["convex_burn_s"] = cvx.burn_time_s
    row["convex_prop_kg"] = cvx.propellant_kg
    row["prop_diff_pct"] = 100.0 * (cvx.propellant_kg / ind.propellant_kg - 1.0)
    row["convex_ei"] = {k: float(cvx.ei[k]) for k in ("fpa_deg", "speed_mps", "range_angle_rad", "crossrange_km")}
    g_ideal, v_ideal = cfg.targets.ideal(cvx.ei["range_angle_rad"])
    row["convex_fpa_err_deg"] = cvx.ei["fpa_deg"] - g_ideal
    row["convex_speed_err_mps"] = cvx.ei["speed_mps"] - v_ideal
    g_ideal, v_ideal = cfg.targets.ideal(ind.ei["range_angle_rad"])
    row["indirect_fpa_err_deg"] = ind.ei["fpa_deg"] - g_ideal
    row["indirect_speed_err_mps"] = ind.ei["speed_mps"] - v_ideal
    row["slack_max_mps2"] = cvx.slack_max_mps2
    row["slack_rel"] = cvx.slack_max_mps2 / (cfg.vehicle.thrust_n / m0)
    row["virtual_control"] = cvx.virtual_control
    row["intermediate_nodes"] = cvx.intermediate_nodes
    row["n_nodes"] = cvx.n_nodes
    ang_p, ang_u, _ = _primer_angles(ind, cvx, lead)
    inner = ang_p[1:-1]
    row["primer_angle_max_deg"] = max(ang_p) if ang_p else float("nan")
    row["primer_angle_interior_max_deg"] = max(inner) if inner else float("nan")
    row["primer_angle_median_deg"] = float(np.median(inner)) if inner else float("nan")
    row["primer_within_1deg"] = float(np.mean(np.array(inner) <= 1.0)) if inner else float("nan")
    row["thrust_angle_max_deg"] = max(ang_u) if ang_u else float("nan")
    row["dual_alignment_min"] = cvx.primer_alignment_min
    return row


def _fmt(x, f):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, f)


MARKER = "<!-- generated by validation/convex_certificate.py below this line -->"


def _stat(rows, key, fn=max, fmt=".2e"):
    vals = [abs(r[key]) for r in rows if isinstance(r.get(key), (int, float)) and math.isfinite(r[key])]
    return _fmt(fn(vals), fmt) if vals else "—"


def write_doc(rows, path: Path, meta: dict):
    """Rewrite the generated part of `path` (the text above MARKER is kept as written)."""
    head = "# Convex (SOCP) guidance method and certificate\n\n"
    if path.exists() and MARKER in path.read_text():
        head = path.read_text().split(MARKER)[0]
    ok = [r for r in rows if r.get("convex_converged") and r.get("indirect_converged")]
    big = [r for r in ok if abs(r["prop_diff_pct"]) > PROP_TOL_PCT]
    cold_ok = [r for r in rows if r.get("cold_converged")]
    cold_same = [r for r in cold_ok if abs(r.get("cold_prop_diff_pct", 1e9)) <= PROP_TOL_PCT]
    ind_ok = [r for r in rows if r.get("indirect_converged")]
    lines = [
        MARKER, "",
        "## Certificate table",
        "",
        f"Command: `nice -n 10 .venv/bin/python -m validation.convex_certificate {meta['command'].split('convex_certificate', 1)[-1].strip()}`"
        f" at commit {meta['commit']}, finished {meta['finished_utc']} UTC (one process; per-case budget "
        f"{meta.get('cold_budget_s', 0):.0f} s cold + {meta['budget_s']:.0f} s from the indirect burn).",
        "",
        f"* Rows: **{len(rows)} of {meta['requested']}** requested"
        + ("." if len(rows) == meta["requested"] else
           f" — the run stopped at its deadline ({meta['deadline']} UTC); the other rows were not run."),
        f"* Indirect converged: {len(ind_ok)}; both converged: **{len(ok)}**; propellant within {PROP_TOL_PCT} %: "
        f"**{len(ok) - len(big)} of {len(ok)}**, max |Δ| {_stat(ok, 'prop_diff_pct', fmt='.4f')} %.",
        f"* Cold start (no indirect information): converged on {len(cold_ok)} rows, "
        f"{len(cold_same)} of them within {PROP_TOL_PCT} % of the indirect plan (the others found another local "
        "optimum, then the row was re-solved from the indirect burn).",
        f"* Relaxation: max slack max(σ − ‖u‖) = {_stat(ok, 'slack_max_mps2')} m/s² over all rows "
        f"(T/m0 = {53378.6 / 95254.38:.3f} m/s²; relative {_stat(ok, 'slack_rel', fmt='.1e')}).",
        f"* EI: max |Δγ| {_stat(ok, 'convex_fpa_err_deg')} deg, max |ΔV| {_stat(ok, 'convex_speed_err_mps')} m/s "
        "(convex plan against the set's γ*, V* at its own range angle; the EI radius is met by the coast event).",
        f"* Primer from the SOCP duals against the indirect primer: median angle "
        f"{_stat(ok, 'primer_angle_median_deg', fn=lambda v: sorted(v)[len(v) // 2], fmt='.3f')} deg (median over rows "
        f"of the per-row median), max per-row median {_stat(ok, 'primer_angle_median_deg', fmt='.3f')} deg; "
        f"min thrust/dual-primer alignment cos {_fmt(min((r['dual_alignment_min'] for r in ok if math.isfinite(r.get('dual_alignment_min', float('nan')))), default=float('nan')), '.6f')}.",
        "",
        "Columns: propellant (kg) of the indirect and the convex plan and their difference; the convex burn (s, full",
        "thrust); the convex EI misses; slack (m/s²); the angle (deg) between the convex dual primer and the indirect",
        "primer at the interior burn nodes: median / max, and the share of nodes within 1°; which solve the row reports",
        "(`indirect`: started from the indirect burn, the same local optimum; `cold`: the cold start, kept when it",
        "is cheaper or the other failed) with the cold start's own propellant difference and median primer angle",
        "(a cold plan on another local optimum shows a large angle); SOCP solves of the reported solve and wall time",
        "(s) of both solves.",
        "",
        "| case | set | ind. kg | cvx kg | Δ % | burn s | Δγ deg | ΔV m/s | slack | primer ∠ med/max | ≤1° | plan (cold: Δ %; ∠ med) | SOCPs | s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if not r.get("indirect_converged") or "convex_prop_kg" not in r or not r.get("convex_converged"):
            why = r.get("note") or ("convex: " + str(r.get("convex_reason") or r.get("cold_reason") or ""))
            lines.append(f"| {r['case']} | {r['set']} | {_fmt(r.get('indirect_prop_kg'), '.3f')} | — | — | — | — | — | — "
                         f"| — | — | {why[:90]} | {r.get('socp_solves', '—')} | {_fmt(r.get('convex_s'), '.1f')} |")
            continue
        cold = _fmt(r.get("cold_prop_diff_pct"), "+.4f")
        lines.append(
            f"| {r['case']} | {r['set']} | {r['indirect_prop_kg']:.3f} | {r['convex_prop_kg']:.3f} | {r['prop_diff_pct']:+.5f} "
            f"| {r['convex_burn_s']:.3f} | {r['convex_fpa_err_deg']:+.1e} | {r['convex_speed_err_mps']:+.1e} "
            f"| {r['slack_max_mps2']:.1e} | {_fmt(r['primer_angle_median_deg'], '.3f')}/{_fmt(r['primer_angle_interior_max_deg'], '.1f')} "
            f"| {_fmt(r['primer_within_1deg'] * 100, '.0f')} % | {r['reference']} ({cold}; ∠ {_fmt(r.get('cold_primer_angle_median_deg'), '.1f')}) | {r['socp_solves']} | {r['convex_s']:.1f} |")
    lines += ["", "Rows with |Δ| > 0.2 % (explained above):", ""]
    lines += [f"* {r['case']} {r['set']}: {r['prop_diff_pct']:+.3f} % (reference {r['reference']}, cold "
              f"{_fmt(r.get('cold_prop_diff_pct'), '+.3f')} %)." for r in big] or ["* none"]
    lines.append("")
    path.write_text(head + "\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="all")
    ap.add_argument("--sets", default="set3,set5")
    ap.add_argument("--budget-s", type=float, default=40.0, help="per case, started from the indirect burn")
    ap.add_argument("--cold-budget-s", type=float, default=20.0, help="per case, cold start")
    ap.add_argument("--deadline-utc", default=None, help="HH:MM: start no new row after this time (UTC)")
    ap.add_argument("--out", default="docs/convex.md")
    ap.add_argument("--json", default="docs/convex.json")
    ap.add_argument("--render-only", action="store_true", help="rewrite --out from the rows in --json")
    a = ap.parse_args(argv)
    if a.render_only:
        data = json.loads(Path(a.json).read_text())
        write_doc(data["rows"], Path(a.out), data["meta"])
        return 0
    try:
        cases = parse_case_list(a.cases)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    sets = [s.strip() for s in a.sets.split(",") if s.strip()]
    deadline = None
    if a.deadline_utc:
        hh, mm = map(int, a.deadline_utc.split(":"))
        now = _dt.datetime.now(_dt.timezone.utc)
        deadline = now.replace(hour=hh, minute=mm, second=0, microsecond=0)
    import subprocess
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    meta = {"command": "python -m validation.convex_certificate " + " ".join(argv if argv is not None else sys.argv[1:]),
            "commit": commit, "budget_s": a.budget_s, "cold_budget_s": a.cold_budget_s, "requested": len(cases) * len(sets),
            "deadline": a.deadline_utc or "none"}
    rows = []
    for name in cases:
        for s in sets:
            if deadline is not None and _dt.datetime.now(_dt.timezone.utc) >= deadline:
                break
            row = certify(name, s, a.budget_s, a.cold_budget_s)
            rows.append(row)
            print(json.dumps({k: row.get(k) for k in ("case", "set", "prop_diff_pct", "convex_converged",
                                                         "slack_max_mps2", "primer_angle_interior_max_deg",
                                                         "convex_s", "note", "convex_reason")}), flush=True)
            meta["finished_utc"] = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
            Path(a.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=1, default=float) + "\n")
    meta["finished_utc"] = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
    Path(a.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=1, default=float) + "\n")
    write_doc(rows, Path(a.out), meta)
    return 0


if __name__ == "__main__":
    sys.exit(main())
