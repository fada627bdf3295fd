"""One case of `deorbit compare`: the impulsive estimate, the Shuttle-style mode, the optimal
guidance and the optimal guidance from the Shuttle plan's opportunity, from the catalogue
state at t = 0 (see deorbit_guidance.cli.compare for what each part is), and its row.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
from scipy.optimize import brentq

from deorbit_guidance.baselines import impulsive as imp
from deorbit_guidance.baselines.impulsive import EIRelation
from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import PROFILES
from deorbit_guidance.errors import PlanError
from deorbit_guidance.kepler import coast_si, orbital_period_s
from deorbit_guidance.planning import Solver, plan_auto, plan_deorbit
from deorbit_guidance.sequences import is_auto
from deorbit_guidance.shuttle import ShuttleGuidance
from deorbit_guidance.targets import TargetSpec

SAME_OPP_MARGIN_S = 600.0
# optimal - shuttle propellant above this counts as "the optimal used more" (solver tolerance:
# the shooting residuals give burn times to ~1e-6 s, i.e. ~2e-5 kg; this is 0.6 ms of burn)
TIE_TOL_KG = 0.01
ROW_VERSION = 2
PARTS = ("impulsive", "shuttle", "optimal", "same_opportunity")


# --- the target line as an EI relation for the impulsive baseline --------------------------
def line_relation(targets: TargetSpec, speed_hi_mps: float = 9000.0):
    """baselines.impulsive.EIRelation for the target line: γ(V) = targets.line_fpa_deg(V) over
    the speeds where the line descends (γ < 0; from γ = -0.001° up to speed_hi_mps)."""
    g = targets.line_fpa_deg
    # γ = 0 at V0 = -c1/c2 (c1 > 0, c2 < 0); γ decreases with V above it
    v0 = -targets.line_c1_mps / targets.line_c2 if targets.line_c2 < 0 else 1000.0
    lo = brentq(lambda V: g(V) + 1e-3, v0 * (1 - 1e-9), speed_hi_mps)
    return EIRelation.fpa_of_speed(g, lo, speed_hi_mps, name="line")


def impulsive_on_line(case, config: GuidanceConfig) -> dict:
    """Least single impulse from the case's orbit onto the target line (Keplerian, planar)."""
    prof, veh, tg = config.profile, config.vehicle, config.targets
    try:
        res = imp.optimal_impulse_elliptic(case.perigee_altitude_m, case.eccentricity,
                                           relation=line_relation(tg), ei_altitude_m=tg.ei_altitude_m,
                                           mu=prof.mu_m3ps2, r_ref_m=prof.r_ref_m,
                                           start_nu_deg=case.true_anomaly_deg)
    except ValueError as exc:
        return {"valid": False, "reason": str(exc)}
    if not res.exists:
        return {"valid": False, "reason": res.reason}
    vex = veh.thrust_n / veh.mass_flow_kgps
    prop = veh.mass_kg * (1.0 - math.exp(-res.delta_v_mps / vex))
    return {"valid": True, "reason": "", "delta_v_mps": res.delta_v_mps, "propellant_kg": prop,
            "equivalent_burn_s": prop / veh.mass_flow_kgps, "burn_nu_deg": res.nu_deg,
            "burn_altitude_km": res.burn_altitude_m / 1e3,
            "ei_speed_mps": res.ei_speed_mps, "ei_fpa_deg": res.ei_fpa_deg, "time_to_ei_s": res.time_to_ei_s,
            "coast_from_start_s": res.extra.get("coast_from_start_s")}


# --- one case --------------------------------------------------------------------------------
def _line_error(config, ei):
    if not ei or ei.get("speed_mps") is None:
        return None
    return ei["fpa_deg"] - config.targets.line_fpa_deg(ei["speed_mps"])


def _plan_summary(plan, config, t_offset_s=0.0) -> dict:
    """Numbers of a planning.Plan with every time from the case's t = 0."""
    d = {"valid": bool(plan.converged), "reason": plan.reason, "sequence": plan.sequence,
         "burn_time_s": plan.burn_time_s, "propellant_kg": plan.propellant_kg,
         "delta_v_isp_mps": plan.delta_v_mps, "iterations": plan.iterations,
         "solve_time_s": plan.solve_time_ms / 1e3}
    # the plan's EI against the operational constraints (ei_constraints, docs/usable_ei.md);
    # plans made outside the planner (the Shuttle-style mode) are judged here the same way
    u = plan.usability if plan.converged else None
    if u is None and plan.converged and plan.ei is not None:
        from deorbit_guidance.solution import assess_usability
        last = plan.arcs[-1] if plan.arcs else None
        coast = last.duration_s if last is not None and last.kind == "coast" else 0.0
        u = assess_usability(plan.ei, coast, float("nan"), config.ei_constraints, config.limits.crossrange_tol_m)
    d["usable"] = None if u is None else bool(u.usable)
    d["usable_reasons"] = [] if u is None else list(u.reasons)
    burns = [a for a in plan.arcs if a.kind == "burn"]
    base = t_offset_s
    d["ignition_s"] = (base + burns[0].start_s) if burns else None
    d["burns"] = [[base + a.start_s, a.duration_s] for a in burns]
    ei = dict(plan.ei) if plan.ei else None
    if ei:
        ei["time_s"] = ei["time_s"] + base
        d["ei"] = ei
        d["line_error_deg"] = _line_error(config, ei)
        d["crossrange_ei_km"] = ei["crossrange_km"]
    else:
        d["ei"] = None
    return d


def _shuttle(case_name, r, v, m, config):
    t = time.perf_counter()
    g = ShuttleGuidance(replace(config, mode="shuttle"))
    first = g.update(0.0, r, v, m)
    wall = time.perf_counter() - t
    if g.first_plan is None:
        return {"valid": False, "reason": first.reason or "no Shuttle-style targeting", "wall_s": wall}, None
    plan, tgt = g.first_plan, g.first_target
    d = _plan_summary(plan, config, plan.t0_s)       # Shuttle plan arcs start at its state time 0
    d["wall_s"] = wall
    opp = tgt.opportunity
    d.update({"t_ig_s": tgt.t_ig_s, "t_land_s": tgt.t_land_s, "alpha_mid_deg": tgt.alpha_mid_deg,
              "omega_f_degps": math.degrees(tgt.omega_f), "peg_vgo_mps": tgt.prediction.delta_v_mps,
              "crossrange_landing_km": None if opp is None else opp.crossrange_m / 1e3,
              "revolutions": None if opp is None else opp.revolutions,
              "acceptable_crossrange_km": None if opp is None else opp.d_acr_m / 1e3})
    return d, tgt


def _optimal(r, v, m, config):
    t = time.perf_counter()
    try:
        plan = (plan_auto if is_auto(config.sequence) else plan_deorbit)(0.0, r, v, m, config)
    except PlanError as exc:
        return {"valid": False, "reason": str(exc), "wall_s": time.perf_counter() - t}
    d = _plan_summary(plan, config, plan.manual_coast_s)
    d["manual_coast_s"] = plan.manual_coast_s
    d["wall_s"] = time.perf_counter() - t
    if plan.candidates:
        d["candidates"] = plan.candidates
    return d


def _same_opportunity(r, v, m, config, tgt):
    """Optimal guidance from the Shuttle plan's opportunity (see the module doc)."""
    mu = config.profile.mu_m3ps2
    out, cbc_plan = {}, None
    half = 0.5 * orbital_period_s(r, v, mu)
    for key, seq, t_from in (("cbc", "CBC", max(tgt.t_ig_s - SAME_OPP_MARGIN_S, 0.0)), ("bc", "BC", tgt.t_ig_s),
                             ("rev", "CBC", max(tgt.t_ig_s - half, 0.0))):
        t = time.perf_counter()
        rc, vc = coast_si(r, v, t_from, mu)
        solver = Solver(config, seq, tgt.site_unit)
        tried = []
        try:
            tried.append(("cold", solver.solve(t_from, rc, vc, m)))
            if key == "bc" and cbc_plan is not None and cbc_plan.converged:
                # also from the CBC solution continued along the orbit to the Shuttle ignition
                # (a cold BC solve may land on a worse local solution of the line set)
                t_w = t_from - 1e-3         # just before: the warm start is then inside the burn
                warm = solver.march(cbc_plan, t_w)
                if warm is not None:
                    tried.append(("continued from the CBC solution",
                                  solver.solve(t_from, rc, vc, m, warm=warm, quick=True)))
            ok = [p for p in tried if p[1].converged]
            how, plan = min(ok, key=lambda p: p[1].propellant_kg) if ok else tried[0]
            d = _plan_summary(plan, config, t_from)
            d["start"] = how
            d["starts"] = {h: (p.propellant_kg if p.converged else p.reason) for h, p in tried}
            if key == "cbc":
                cbc_plan = plan
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            d = {"valid": False, "reason": f"solve failed: {exc}"}
        d["from_s"] = t_from
        d["wall_s"] = time.perf_counter() - t
        if d.get("ignition_s") is not None:
            d["ignition_shift_s"] = d["ignition_s"] - tgt.t_ig_s
        out[key] = d
    return out


def case_config(profile: str, sequence: str) -> GuidanceConfig:
    return GuidanceConfig(profile=PROFILES[profile], targets=TargetSpec("line"), sequence=sequence)


def run_case(name, profile="standard", sequence="CBC", send=None):
    """All numbers of one case. `send(part, data)` (optional) receives each part as soon as it
    is done (the worker streams them so a timeout keeps the finished parts)."""
    send = send or (lambda part, data: None)
    cfg = case_config(profile, sequence)
    case = get_case(name)
    r, v = case.state(cfg.profile.mu_m3ps2)
    m = cfg.vehicle.mass_kg
    row = {}

    def put(part, data):
        row[part] = data
        send(part, data)

    t = time.perf_counter()
    imp = impulsive_on_line(case, cfg)
    imp["wall_s"] = time.perf_counter() - t
    put("impulsive", imp)
    try:
        sh, tgt = _shuttle(name, r, v, m, cfg)
    except Exception as exc:  # reported in the row, never hidden
        sh, tgt = {"valid": False, "reason": f"shuttle targeting raised {type(exc).__name__}: {exc}"}, None
    put("shuttle", sh)
    put("optimal", _optimal(r, v, m, cfg))
    if tgt is not None:
        put("same_opportunity", _same_opportunity(r, v, m, cfg, tgt))
    else:
        put("same_opportunity", None)
    return row


def make_row(name, settings, parts, status, note, wall_s):
    row = {"version": ROW_VERSION, "case": name, "settings": dict(settings), "status": status, "note": note,
           "wall_s": wall_s}
    for p in PARTS:
        row[p] = parts.get(p, {"valid": False, "reason": f"not finished ({note})", "missing": True}
                           if p != "same_opportunity" or "shuttle" not in parts or parts["shuttle"].get("valid")
                           else None)
    derive(row)
    return row


def derive(row):
    """Saving and the comparison flags from the propellant columns."""
    sh, op, so = row.get("shuttle") or {}, row.get("optimal") or {}, row.get("same_opportunity") or {}
    both = bool(sh.get("valid") and op.get("valid"))
    row["both_valid"] = both
    row["saving_pct"] = (100.0 * (sh["propellant_kg"] - op["propellant_kg"]) / sh["propellant_kg"]) if both else None
    row["optimal_minus_shuttle_kg"] = (op["propellant_kg"] - sh["propellant_kg"]) if both else None
    row["violation"] = bool(both and op["propellant_kg"] > sh["propellant_kg"] + TIE_TOL_KG)
    for key in ("cbc", "bc", "rev"):
        s = so.get(key) if isinstance(so, dict) else None
        ok = bool(sh.get("valid") and s and s.get("valid"))
        row[f"same_{key}_saving_pct"] = (100.0 * (sh["propellant_kg"] - s["propellant_kg"]) / sh["propellant_kg"]
                                         if ok else None)
        row[f"same_{key}_violation"] = bool(ok and s["propellant_kg"] > sh["propellant_kg"] + TIE_TOL_KG)
    return row


def clean(o):
    """JSON-safe: NaN/inf -> None, numpy scalars and arrays -> Python."""
    if isinstance(o, dict):
        return {str(k): clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return clean(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        f = float(o)
        return f if math.isfinite(f) else None
    return o
