"""The result of `deorbit compare`: the summary, per orbit type, the Markdown page and the JSON
document, from the case rows."""
from __future__ import annotations

import math
import platform

from deorbit_guidance.sequences import is_auto

from .compare_case import SAME_OPP_MARGIN_S, TIE_TOL_KG, case_config, clean

KINDS = {"circular": 28, "elliptic": 30}


def fmt(x, spec=".1f"):
    """format(x, spec), or "-" for None / non-finite."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


SAME = (("cbc", "same neighbourhood CBC"), ("bc", "same ignition BC"), ("rev", "same revolution CBC"))


def summary(rows, names) -> dict:
    got = [rows[n] for n in names if n in rows]
    both = [r for r in got if r["both_valid"]]
    savings = [r["saving_pct"] for r in both]
    so_valid = lambda r, k: bool(isinstance(r.get("same_opportunity"), dict)
                                 and (r["same_opportunity"].get(k) or {}).get("valid"))
    out = {
        "cases": len(names), "finished": sum(1 for r in got if r["status"] == "done"),
        "incomplete": [n for n in names if n not in rows or rows[n]["status"] != "done"],
        "valid": {"impulsive": sum(1 for r in got if r["impulsive"].get("valid")),
                  "shuttle": sum(1 for r in got if r["shuttle"].get("valid")),
                  "optimal": sum(1 for r in got if r["optimal"].get("valid")),
                  "both": len(both),
                  **{f"same_{k}": sum(1 for r in got if so_valid(r, k)) for k, _ in SAME}},
        "usable": {k: sum(1 for r in got if isinstance(r.get(k), dict) and r[k].get("usable"))
                   for k in ("shuttle", "optimal")},
        "saving_pct_max": max(savings) if savings else None,
        "saving_pct_min": min(savings) if savings else None,
        "saving_pct_max_case": max(both, key=lambda r: r["saving_pct"])["case"] if both else None,
        "saving_pct_min_case": min(both, key=lambda r: r["saving_pct"])["case"] if both else None,
        "tie_tolerance_kg": TIE_TOL_KG,
        "optimal_never_more": not any(r["violation"] for r in both),
        "violations": [r["case"] for r in both if r["violation"]],
        "ties": [r["case"] for r in both if abs(r["optimal_minus_shuttle_kg"]) <= TIE_TOL_KG],
        "impulsive_minus_optimal_kg_max": max((r["impulsive"]["propellant_kg"] - r["optimal"]["propellant_kg"]
                                               for r in got if r["impulsive"].get("valid") and r["optimal"].get("valid")),
                                              default=None),
    }
    for k, _ in SAME:
        vals = [r[f"same_{k}_saving_pct"] for r in got if r.get(f"same_{k}_saving_pct") is not None]
        out[f"same_{k}_saving_pct_max"] = max(vals, default=None)
        out[f"same_{k}_saving_pct_min"] = min(vals, default=None)
        out[f"same_{k}_violations"] = [r["case"] for r in got if r.get(f"same_{k}_violation")]
    return out


def by_kind(rows, names) -> dict:
    """Per orbit type: cases, both valid, and (min, max) of the saving and burn columns."""
    out = {}
    for kind in KINDS:
        got = [rows[n] for n in names if n in rows and n.startswith(kind + "-")]
        if not any(n.startswith(kind + "-") for n in names):
            continue
        both = [r for r in got if r["both_valid"]]

        def mm(vals):
            vals = [x for x in vals if x is not None]
            return (min(vals), max(vals)) if vals else None
        out[kind] = {
            "cases": sum(1 for n in names if n.startswith(kind + "-")), "both": len(both),
            "saving_pct": mm(r["saving_pct"] for r in both),
            **{f"same_{k}_saving_pct": mm(r.get(f"same_{k}_saving_pct") for r in got) for k, _ in SAME},
            "shuttle_burn_s": mm(r["shuttle"]["burn_time_s"] for r in got if r["shuttle"].get("valid")),
            "optimal_burn_s": mm(r["optimal"]["burn_time_s"] for r in got if r["optimal"].get("valid")),
            "optimal_vs_impulsive_pct": mm(
                100.0 * (r["optimal"]["propellant_kg"] - r["impulsive"]["propellant_kg"]) / r["impulsive"]["propellant_kg"]
                for r in got if r["optimal"].get("valid") and r["impulsive"].get("valid")),
        }
    return out


def _reasons(r):
    out = []
    for key, label in (("impulsive", "impulsive"), ("shuttle", "shuttle"), ("optimal", "optimal")):
        p = r.get(key) or {}
        if not p.get("valid") and p.get("reason"):
            out.append(f"{label}: {p['reason']}")
    so = r.get("same_opportunity")
    if isinstance(so, dict):
        for k, label in SAME:
            p = so.get(k) or {}
            if not p.get("valid") and p.get("reason"):
                out.append(f"{label}: {p['reason']}")
    if r["status"] != "done":
        out.insert(0, f"**{r['status']}**: {r['note']}")
    return "; ".join(out).replace("|", "/")


def render_md(rows, names, settings, meta) -> str:
    s = summary(rows, names)
    v = s["valid"]
    cfg = case_config(settings["profile"], settings["sequence"])
    tg = cfg.targets
    L = ["# Optimal guidance vs the Shuttle-style mode vs the impulsive estimate", "",
         f"Generated by `{meta['command']}`. Every number below is computed by it "
         f"(`deorbit_guidance/cli/compare.py`); the same rows are in `{meta['json_name']}`.", ""]
    L += ["## Summary", "",
          f"- Cases: {s['cases']} ({s['finished']} finished"
          + (f"; **incomplete: {', '.join(s['incomplete'])}** — resume with `{meta['command']} --resume`"
             if s["incomplete"] else "") + ").",
          f"- Valid: impulsive {v['impulsive']}, Shuttle-style mode {v['shuttle']}, optimal (`line` set, "
          f"{settings['sequence']}) {v['optimal']}, both Shuttle and optimal {v['both']}.",
          f"- Usable EI (`ei_constraints` of the profile: EI range window, engine off before EI, floor; "
          f"docs/usable_ei.md): Shuttle-style mode {s['usable']['shuttle']}, optimal {s['usable']['optimal']}.",
          f"- Saving (shuttle − optimal)/shuttle on the {v['both']} cases where both are valid: "
          f"max {fmt(s['saving_pct_max'], '.4f')} % ({s['saving_pct_max_case'] or '-'}), "
          f"min {fmt(s['saving_pct_min'], '.4f')} % ({s['saving_pct_min_case'] or '-'}).",
          "- Same opportunity (optimal from the Shuttle plan's opportunity), saving range: " + "; ".join(
              f"{label} {fmt(s[f'same_{k}_saving_pct_min'], '.4f')} … {fmt(s[f'same_{k}_saving_pct_max'], '.4f')} % "
              f"({v[f'same_{k}']} valid)" for k, label in SAME) + ".",
          "- **Optimal never uses more propellant than the Shuttle-style mode where both are valid: "
          + ("yes" if s["optimal_never_more"] else "NO") + f"** (tolerance {TIE_TOL_KG:g} kg"
          + (f"; equal within it on {len(s['ties'])} case(s): {', '.join(s['ties'])}" if s["ties"] else "")
          + (f"; violations: {', '.join(s['violations'])}" if s["violations"] else "") + ").",
          "- Same-opportunity cases where the optimal uses more than the Shuttle plan: " + "; ".join(
              f"{label} {', '.join(s[f'same_{k}_violations']) or 'none'}" for k, label in SAME) + ".",
          f"- Impulsive estimate minus optimal finite-burn propellant: at most {fmt(s['impulsive_minus_optimal_kg_max'], '+.2f')} kg "
          "(the best single impulse, not a strict bound on a finite burn: see By orbit type).", ""]
    L += ["## By orbit type", "",
          "| orbits | both valid | saving % | same-ign BC saving % | same-nbhd CBC saving % | same-rev CBC saving % "
          "| Shuttle burn s | optimal burn s | (optimal − impulsive)/impulsive % |", "|---|---|---|---|---|---|---|---|---|"]
    for kind, k in by_kind(rows, names).items():
        def rng(key, spec="+.4f", k=k):
            return f"{fmt(k[key][0], spec)} … {fmt(k[key][1], spec)}" if k[key] else "-"
        L.append(f"| {kind} | {k['both']}/{k['cases']} | {rng('saving_pct')} | {rng('same_bc_saving_pct')} | "
                 f"{rng('same_cbc_saving_pct')} | {rng('same_rev_saving_pct')} | {rng('shuttle_burn_s', '.1f')} | "
                 f"{rng('optimal_burn_s', '.1f')} | {rng('optimal_vs_impulsive_pct')} |")
    L += ["", "Reading the numbers (what the table shows, by construction of the methods):", "",
          "- On a circular orbit with the line as EI condition (range angle free) the least propellant does not "
          "depend on where the burn starts, so the two methods' different opportunities do not matter; what is left "
          "is the steering: the Shuttle's constant-turning-rate burn with ω_F from eqs. (4.1)-(4.5) against the "
          "optimal (primer-vector) steering, and the difference grows with the burn length (altitude).",
          "- On an elliptic orbit the Shuttle-style mode ignites where α_MID = 0 puts the burn for its EI target "
          "(θ_E up-track of the site at the landing time of the first acceptable opportunity), wherever that is on "
          "the orbit; the optimal outer loop searches the burn start over its crossrange window and ends near the "
          "apoapsis, within a fraction of a per cent of the impulsive estimate there. The same-ignition BC column "
          "(optimal from the Shuttle's own ignition state) shows how little of the saving is steering: the saving "
          "is the burn location. The same-revolution CBC column shows what the optimal saves on the Shuttle's "
          "revolution; its crossrange at EI is reported, not enforced.",
          "- The impulsive estimate is the best *single* impulse; a finite burn is a continuum of impulses, so near "
          "the apoapsis of an elliptic orbit the optimal finite burn can come out marginally below it (negative "
          "values in the last column), on circular orbits it is above it by the gravity loss.", ""]
    if meta.get("notes"):
        L += ["## Findings", ""] + meta["notes"] + [""]
    L += ["## Set-up", "",
          f"EI condition for all three: the target line v_r = c1 + c2·v_h at the EI radius "
          f"({tg.ei_altitude_m / 1e3:g} km) with c1 = {tg.line_c1_mps:.2f} m/s, c2 = {tg.line_c2:g} "
          f"(γ_line(V) is the root of V sin γ = c1 + c2 V cos γ; range angle and EI speed free). "
          f"Profile `{settings['profile']}`, vehicle {cfg.vehicle.name} "
          f"(T = {cfg.vehicle.thrust_n:g} N, ṁ = {cfg.vehicle.mass_flow_kgps:g} kg/s, m0 = {cfg.vehicle.mass_kg:g} kg), "
          f"site {cfg.site.name.upper()}, Keplerian guidance model, open loop from the catalogue state at t = 0.", "",
          "- **Impulsive**: one Keplerian impulse at the best burn point onto the line "
          "(`baselines.impulsive.optimal_impulse_elliptic` with the line as `EIRelation`, speed free along it); "
          "propellant m0(1 − exp(−ΔV/(T/ṁ))) with the model's exhaust speed T/ṁ = "
          f"{cfg.vehicle.thrust_n / cfg.vehicle.mass_flow_kgps:.1f} m/s, the one the finite burns deplete mass with. "
          "No timing or crossrange: the best single impulse, not a plan.",
          "- **Shuttle**: `ShuttleGuidance` first targeting (`deorbit solve --mode shuttle`): Tempelman Section 1 "
          "opportunity and Section 2 α_MID iteration, one burn with constant-turning-rate steering (PEG-4 predictor). "
          "Its opportunity is accepted by **Tempelman's crossrange: the site at the landing time "
          f"(EI + 1,900 s) against the orbit plane, |d_CR| ≤ {cfg.limits.crossrange_tol_m / 1e3:g} km** "
          "(column CR land); CR EI is the project's EI report of the same plan (site at the EI time vs the orbit plane).",
          f"- **Optimal**: `plan_{'auto' if is_auto(settings['sequence']) else 'deorbit'}` with target set `line` "
          f"(`deorbit solve --targets line --sequence {settings['sequence']}`): its own target point and burn-start "
          "window, accepted by **the crossrange at EI: site at the EI time vs the orbit plane ≤ "
          f"{cfg.limits.crossrange_tol_m / 1e3:g} km** (column CR EI). The two methods may so pick different "
          "revolutions; the propellant of a circular orbit does not depend on where the burn starts, that of an "
          "elliptic orbit does.",
          f"- **Same opportunity**: the optimal guidance from the Shuttle plan's opportunity, `Solver(...).solve` "
          f"with target set `line`: CBC from the state {SAME_OPP_MARGIN_S:g} s before the Shuttle ignition (the "
          "leading coast optimised locally, never earlier than that; Δt_ig = its ignition minus the Shuttle's: the "
          "same burn-start neighbourhood), BC from the state at the Shuttle ignition (same ignition state: only the "
          "steering, the burn length and the EI point on the line differ) and CBC from half an orbit before the "
          "Shuttle ignition (same revolution: the leading coast can reach the cheapest burn point of that "
          "revolution; its crossrange at EI is reported, not enforced).",
          "- Saving % = (shuttle − optimal)/shuttle propellant. Burn s and kg are the plans' burns "
          f"(ṁ = {cfg.vehicle.mass_flow_kgps:g} kg/s); line err = γ_EI − γ_line(V_EI).", ""]
    L += ["## Table", "",
          "| case | imp ΔV m/s | imp kg | sh ok | sh burn s | sh kg | sh V_EI m/s | sh γ_EI ° | sh line err ° "
          "| sh CR land km | sh CR EI km | opt ok | opt seq | opt burn s | opt kg | opt V_EI m/s | opt γ_EI ° "
          "| opt CR EI km | saving % | same-nbhd CBC kg | saving % | Δt_ig s | same-ign BC kg | saving % "
          "| same-rev CBC kg | saving % | Δt_ig s | CR EI km | notes |",
          "|" + "---|" * 29]
    for n in names:
        r = rows.get(n)
        if r is None:
            L.append(f"| {n} |" + " |" * 27 + " **not run** |")
            continue
        im, sh, op = r["impulsive"], r["shuttle"], r["optimal"]
        so = r.get("same_opportunity") if isinstance(r.get("same_opportunity"), dict) else {}
        cb, bc, rv = so.get("cbc") or {}, so.get("bc") or {}, so.get("rev") or {}
        she, ope = sh.get("ei") or {}, op.get("ei") or {}
        ok = lambda p: "-" if p.get("missing") else ("yes" if p.get("valid") else "no")
        val = lambda p, k, spec=".1f": fmt(p.get(k), spec) if p.get("valid") else "-"
        flag = " ⚠" if r["violation"] else ""
        L.append("| " + " | ".join([
            n, val(im, "delta_v_mps", ".2f"), val(im, "propellant_kg"),
            ok(sh), val(sh, "burn_time_s", ".2f"), val(sh, "propellant_kg"),
            fmt(she.get("speed_mps"), ".2f") if sh.get("valid") else "-",
            fmt(she.get("fpa_deg"), ".4f") if sh.get("valid") else "-",
            val(sh, "line_error_deg", ".1e"), val(sh, "crossrange_landing_km", ".0f"),
            val(sh, "crossrange_ei_km", ".0f"),
            ok(op), op.get("sequence", "-") if op.get("valid") else "-", val(op, "burn_time_s", ".2f"),
            val(op, "propellant_kg"), fmt(ope.get("speed_mps"), ".2f") if op.get("valid") else "-",
            fmt(ope.get("fpa_deg"), ".4f") if op.get("valid") else "-", val(op, "crossrange_ei_km", ".0f"),
            fmt(r["saving_pct"], "+.4f") + flag,
            val(cb, "propellant_kg"), fmt(r.get("same_cbc_saving_pct"), "+.4f") + (" ⚠" if r.get("same_cbc_violation") else ""),
            val(cb, "ignition_shift_s", "+.0f"),
            val(bc, "propellant_kg"), fmt(r.get("same_bc_saving_pct"), "+.4f") + (" ⚠" if r.get("same_bc_violation") else ""),
            val(rv, "propellant_kg"), fmt(r.get("same_rev_saving_pct"), "+.4f") + (" ⚠" if r.get("same_rev_violation") else ""),
            val(rv, "ignition_shift_s", "+.0f"), val(rv, "crossrange_ei_km", ".0f"),
            _reasons(r)]) + " |")
    L += ["", f"⚠ = the optimal plan uses more than {TIE_TOL_KG:g} kg more propellant than the Shuttle plan.", "",
          f"Wall time {meta['wall_s']:.0f} s for the cases run now with {meta['jobs']} worker(s) "
          f"on {platform.machine()} / Python {platform.python_version()}; per-case timeout {meta['timeout_s']:g} s.",
          ""]
    return "\n".join(L)


def render_json(rows, names, settings, meta) -> dict:
    return clean({"command": meta["command"], "settings": settings, "summary": summary(rows, names),
                  "by_orbit_type": by_kind(rows, names),
                  "tie_tolerance_kg": TIE_TOL_KG, "same_opportunity_margin_s": SAME_OPP_MARGIN_S,
                  "notes": meta.get("notes", []),
                  "rows": [rows.get(n, {"case": n, "status": "not run"}) for n in names]})
