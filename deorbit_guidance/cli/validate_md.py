"""The result of `deorbit validate`: the summary, the JSON document and the Markdown tables
(summary, Kepler-vs-J2 misses, one table per guidance gravity), from the rows."""
from __future__ import annotations

import subprocess
import time
from pathlib import Path

from .validate_job import AUTO_TOL, FPA_TOL_DEG, SPEED_TOL_MPS, job_key


def summarize(rows, gravities) -> dict:
    out = {}
    for g in gravities:
        rs = [r for r in rows if r["guidance_gravity"] == g]
        reached = [r for r in rs if r["reached"]]

        def mx(key, reached=reached):
            vals = [abs(r[key]) for r in reached if r.get(key) is not None]
            return max(vals) if vals else None
        autos = [r for r in rs if r.get("auto_least_ok") is not None]
        out[g] = {"rows": len(rs), "reached": len(reached), "passed": sum(r["passed"] for r in rs),
                  "fpa_ok": sum(r["fpa_ok"] for r in rs), "speed_ok": sum(r["speed_ok"] for r in rs),
                  "crossrange_ok": sum(r["crossrange_ok"] for r in rs),
                  "usable": sum(bool(r.get("usable")) for r in rs),
                  "in_window": sum(bool(r.get("reached")) and not any("window" in x for x in r.get("usable_reasons") or [])
                                   for r in rs),
                  "coast_ok": sum(bool(r.get("reached")) and not any("before EI:" in x or "ends at EI" in x
                                                                         for x in r.get("usable_reasons") or [])
                                  for r in rs),
                  "min_final_coast_s": min((r["final_coast_s"] for r in reached if r.get("final_coast_s") is not None),
                                           default=None),
                  "max_abs_fpa_err_deg": mx("fpa_err_deg"), "max_abs_speed_err_mps": mx("speed_err_mps"),
                  "max_crossrange_km": mx("ei_crossrange_km"),
                  "auto_checked": len(autos), "auto_least_ok": sum(bool(r["auto_least_ok"]) for r in autos),
                  "wall_time_s": sum(r["wall_time_s"] or 0.0 for r in rs),
                  "failed_cases": [r["case"] for r in rs if not r["passed"]],
                  **_plan_vs_flown(reached), "retargets": sum(int(r.get("retargets") or 0) for r in rs),
                  "stale_cycles": sum(int(r.get("stale_cycles") or 0) for r in rs),
                  **_first_plan_times(rs)}
    return out


def flown_vs_planned_pct(row) -> float | None:
    """(flown − planned) / planned propellant of a row, %."""
    p, f = row.get("planned_propellant_kg"), row.get("propellant_kg")
    return None if not p or f is None else (f - p) / p * 100.0


def _plan_vs_flown(reached) -> dict:
    d = [x for x in (flown_vs_planned_pct(r) for r in reached) if x is not None]
    return {"flown_within_1pct": sum(abs(x) <= 1.0 for x in d), "max_abs_flown_vs_planned_pct": max(map(abs, d))
            if d else None}


def _first_plan_times(rs) -> dict:
    t = sorted(r["first_solve_ms"] / 1e3 for r in rs if r.get("first_solve_ms") is not None)
    if not t:
        return {"first_plan_median_s": None, "first_plan_p90_s": None, "first_plan_max_s": None}
    return {"first_plan_median_s": t[len(t) // 2] if len(t) % 2 else 0.5 * (t[len(t) // 2 - 1] + t[len(t) // 2]),
            "first_plan_p90_s": t[min(len(t) - 1, int(0.9 * len(t)))], "first_plan_max_s": t[-1]}


def fmt(x, spec, dash="—"):
    """format(x, spec), or dash for None."""
    return dash if x is None else format(x, spec)


def _cands(row):
    if not row["candidates"]:
        return "—"
    return " / ".join((f"{c['sequence']} {c['propellant_kg']:.1f}" + ("" if c.get("usable", True) else " (u)"))
                      if c["converged"] else f"{c['sequence']} ✗" for c in row["candidates"])


def _opp(row):
    o = row.get("opportunity")
    return "—" if not o else f"#{o['index']} ({o['ei_time_s']:.0f})" + (f", {row['retargets']} re-target(s)"
                                                                         if row.get("retargets") else "")


def _auto(row):
    if row.get("auto_least_ok") is None:
        return "—"
    return "yes" if row["auto_least_ok"] else f"**no** (+{row['auto_excess_pct']:.2f} %)"


def _pass(row):
    if row["status"] != "reached":
        return f"**{row['status']}**"
    if row["passed"]:
        return "pass"
    bad = [n for n, k in (("γ", "fpa_ok"), ("V", "speed_ok"), ("CR", "crossrange_ok")) if not row[k]]
    if not row.get("usable", False):
        bad.append("unusable")
    return "**FAIL** " + ",".join(bad)


def _usable(row):
    """The achieved EI against the operational constraints: yes, or the reasons."""
    if row["status"] != "reached":
        return "—"
    if row.get("usable"):
        return "yes"
    return "**no**: " + "; ".join(row.get("usable_reasons") or ["no verdict"]).replace("|", "/")


def _window(row):
    th, lo, hi = row.get("ei_range_angle_rad"), row.get("ei_range_min_rad"), row.get("ei_range_max_rad")
    if th is None or lo is None or hi is None:
        return "—"
    if lo <= 0 and hi >= 3.14159:
        return "off"
    return f"{lo:g}-{hi:g}"


def _miss(row):
    if row is None or row["status"] != "reached" or row.get("fpa_err_deg") is None:
        return "—" if row is None else row["status"]
    return f"{row['fpa_err_deg']:+.4f}° / {row['speed_err_mps']:+.2f}"


TABLE_COLUMNS = ("case", "sequence", "candidates: propellant kg (planned)", "auto least",
                 "burn s", "propellant kg", "flown − planned %", "opportunity (EI s)", "EI alt km", "V m/s", "γ °", "Θ rad", "window rad", "γ*(Θ) °",
                 "V*(Θ) m/s", "Δγ °", "ΔV m/s", "crossrange km", "final coast s", "min alt before EI km",
                 "usable", "result", "wall s", "other guidance Δγ / ΔV", "note")


def _row_commits(rows) -> str:
    """Which commits the rows were run at, when a resumed sweep mixes them."""
    count = {}
    for r in rows:
        count[r.get("commit", "unrecorded")] = count.get(r.get("commit", "unrecorded"), 0) + 1
    if len(count) < 2:
        return ""
    return " Rows by the commit they ran at: " + ", ".join(f"{c} ({n})" for c, n in count.items()) + "."


def render_md(result) -> str:
    s, rows, gravities = result["settings"], result["rows"], result["guidance_gravities"]
    summ = result["summary"]
    by = {job_key(r["case"], r["guidance_gravity"]): r for r in rows}
    tol_km = next((r["crossrange_tol_km"] for r in rows if r.get("crossrange_tol_km")), None)
    L = ["# Closed-loop validation sweep", "",
         f"Generated by `{result['command']}` ({result['generated']}"
         + (f", commit {result['commit']}" if result.get("commit") else "")
         + (f" with uncommitted changes to {', '.join(result['modified_files'])}"
            if result.get("modified_files") else "") + ")." + _row_commits(rows), "",
         f"Every case is flown closed loop in-process (`deorbit_guidance.closed_loop.fly`: the same "
         f"Plant, Guidance and 1-s lockstep as `deorbit sim`) in the `{s['plant_gravity']}` plant, "
         f"targets `{s['targets']}`, sequence `{s['sequence']}`, profile `{s['profile']}`, vehicle "
         f"`{s['vehicle']}`, site `{s['site']}`. Θ is the achieved range angle at EI to the targeted "
         f"point; Δγ = γ_EI − γ*(Θ), ΔV = V_EI − V*(Θ) against the targeting functions. A row passes "
         f"with EI reached, |Δγ| ≤ {FPA_TOL_DEG}°, |ΔV| ≤ {SPEED_TOL_MPS:g} m/s and crossrange ≤ "
         f"{fmt(tol_km, 'g')} km, and with an EI that is usable: Θ inside the EI range window (1 mrad "
         f"tolerance), the engine off at least the minimum final coast before EI (from the plant's last "
         f"cutoff), no pass below the floor before EI (`ei_constraints`, docs/usable_ei.md). \"auto "
         f"least\": the chosen plan's propellant is within {AUTO_TOL * 100:g} % of the least usable "
         f"candidate (✗ = candidate invalid, (u) = converged but not usable: see the reasons in the JSON). "
         f"Burn time and propellant are as flown (plant); candidate propellant is as planned.", ""]
    if not result["complete"]:
        have = {job_key(r["case"], r["guidance_gravity"]) for r in rows}
        missing = [f"{c} {g}" for c in result["cases"] for g in gravities if job_key(c, g) not in have]
        L += [f"**Incomplete: {len(rows)} of {result['jobs_total']} jobs recorded** (not yet run: "
              f"{', '.join(missing)}).", ""]
    L += ["## Summary", "",
          f"| guidance gravity | rows | reached | pass | \\|Δγ\\| ≤ {FPA_TOL_DEG}° | \\|ΔV\\| ≤ "
          f"{SPEED_TOL_MPS:g} m/s | crossrange ok | max \\|Δγ\\| ° | max \\|ΔV\\| m/s "
          "| max crossrange km | Θ in window | final coast ok | usable | min final coast s | auto least "
          "| wall s (sum) |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for g in gravities:
        m = summ[g]
        L.append(f"| {g} | {m['rows']} | {m['reached']} | {m['passed']} | {m['fpa_ok']} | "
                 f"{m['speed_ok']} | {m['crossrange_ok']} | {fmt(m['max_abs_fpa_err_deg'], '.4f')} | "
                 f"{fmt(m['max_abs_speed_err_mps'], '.2f')} | {fmt(m['max_crossrange_km'], '.0f')} | "
                 f"{m['in_window']} | {m['coast_ok']} | {m['usable']} | {fmt(m['min_final_coast_s'], '.0f')} | "
                 f"{m['auto_least_ok']}/{m['auto_checked']} | {m['wall_time_s']:.0f} |")
    L.append("")
    L += ["| guidance gravity | flown propellant within 1 % of the first plan's | max \\|flown − planned\\| % "
          "| re-targets | cycles on a stale plan | first plan median / p90 / max s |", "|---|---|---|---|---|---|"]
    for g in gravities:
        m = summ[g]
        L.append(f"| {g} | {m['flown_within_1pct']}/{m['reached']} | {fmt(m['max_abs_flown_vs_planned_pct'], '.2f')} "
                 f"| {m['retargets']} | {m['stale_cycles']} | {fmt(m['first_plan_median_s'], '.1f')} / "
                 f"{fmt(m['first_plan_p90_s'], '.1f')} / {fmt(m['first_plan_max_s'], '.1f')} |")
    L.append("")
    for g in gravities:
        if summ[g]["failed_cases"]:
            L.append(f"- {g} guidance, not passing: {', '.join(summ[g]['failed_cases'])}")
    if any(summ[g]["failed_cases"] for g in gravities):
        L.append("")
    if len(gravities) > 1:
        a, b = gravities[0], gravities[1]
        L += [f"## {a.capitalize()} vs {b.upper() if b == 'j2' else b} guidance: EI misses", "",
              f"| case | seq {a} | seq {b} | Δγ {a} ° | Δγ {b} ° | ΔV {a} m/s | ΔV {b} m/s "
              f"| result {a} | result {b} |", "|---|---|---|---|---|---|---|---|---|"]
        for case in result["cases"]:
            ra, rb = by.get(job_key(case, a)), by.get(job_key(case, b))
            if ra is None and rb is None:
                continue
            cell = lambda r, k, spec: "—" if r is None else fmt(r.get(k), spec)
            L.append(f"| {case} | {cell(ra, 'sequence', 's')} | {cell(rb, 'sequence', 's')} | "
                     f"{cell(ra, 'fpa_err_deg', '+.4f')} | {cell(rb, 'fpa_err_deg', '+.4f')} | "
                     f"{cell(ra, 'speed_err_mps', '+.2f')} | {cell(rb, 'speed_err_mps', '+.2f')} | "
                     f"{'—' if ra is None else _pass(ra)} | {'—' if rb is None else _pass(rb)} |")
        L.append("")
    for g in gravities:
        others = [o for o in gravities if o != g]
        L += [f"## Guidance gravity `{g}`", "", "| " + " | ".join(TABLE_COLUMNS) + " |",
              "|" + "---|" * len(TABLE_COLUMNS)]
        for case in result["cases"]:
            r = by.get(job_key(case, g))
            if r is None:
                continue
            other = by.get(job_key(case, others[0])) if others else None
            alt = None if r["ei_altitude_m"] is None else r["ei_altitude_m"] / 1e3
            cr = ("—" if r["ei_crossrange_km"] is None else
                  f"{r['ei_crossrange_km']:.0f}{'' if r['crossrange_ok'] else ' (> tol)'}")
            note = r["reason"].replace("|", "/") if r["status"] != "reached" else ""
            L.append("| " + " | ".join([
                case, r["sequence"] or "—", _cands(r), _auto(r), fmt(r["burn_time_s"], ".1f"),
                fmt(r["propellant_kg"], ".1f"), fmt(flown_vs_planned_pct(r), "+.2f"), _opp(r), fmt(alt, ".3f"), fmt(r["ei_speed_mps"], ".2f"),
                fmt(r["ei_fpa_deg"], ".4f"), fmt(r["ei_range_angle_rad"], ".4f"), _window(r),
                fmt(r["ideal_fpa_deg"], ".4f"), fmt(r["ideal_speed_mps"], ".2f"),
                fmt(r["fpa_err_deg"], "+.4f"), fmt(r["speed_err_mps"], "+.2f"), cr,
                fmt(r.get("final_coast_s"), ".0f"),
                fmt(None if r.get("min_altitude_before_ei_m") is None else r["min_altitude_before_ei_m"] / 1e3, ".1f"),
                _usable(r), _pass(r),
                fmt(r["wall_time_s"], ".1f"), _miss(other) if others else "—", note]) + " |")
        L.append("")
    return "\n".join(L)


REPO = Path(__file__).resolve().parents[2]      # <repo>/deorbit_guidance/cli/this file


def git_commit():
    """Short commit of the source tree (None outside git)."""
    try:
        root = REPO
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def git_dirty():
    """Tracked files of the package that differ from the commit (the code actually run)."""
    try:
        root = REPO
        out = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no",
                              "--", "deorbit_guidance", "sim_node"],
                             capture_output=True, text=True, timeout=5)
        return sorted(line[3:] for line in out.stdout.splitlines() if line.strip())
    except (OSError, subprocess.SubprocessError):
        return []


def build_result(cases, gravities, settings, done, command, elapsed_s, code=None) -> dict:
    """The result JSON; `code` = (commit, modified files) of the code run (default: now)."""
    commit, modified = code if code is not None else (git_commit(), git_dirty())
    order = [job_key(c, g) for c in cases for g in gravities]
    rows = [done[k] for k in order if k in done]
    return {"command": command, "generated": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "commit": commit, "modified_files": modified, "settings": settings, "cases": cases,
            "guidance_gravities": gravities,
            "limits": {"fpa_tol_deg": FPA_TOL_DEG, "speed_tol_mps": SPEED_TOL_MPS,
                       "auto_tol_fraction": AUTO_TOL},
            "jobs_total": len(order), "complete": len(rows) == len(order),
            "elapsed_s": elapsed_s, "summary": summarize(rows, gravities), "rows": rows}
