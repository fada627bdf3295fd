"""`deorbit compare`: the optimal guidance, the Shuttle-style mode and the impulsive estimate
side by side on catalogue cases, against the same EI condition (the Shuttle target line
v_r = c1 + c2·v_h at the EI radius), as Markdown and JSON.

  deorbit compare [--cases circular-1..28,elliptic-1..30|all] [--profile standard]
                  [--sequence CBC|auto] [--jobs N] [--json] [--out-md docs/compare.md]
                  [--out-json docs/compare.json] [--resume] [--case-timeout-s S]

Per case, all from the catalogue state at t = 0 (open loop, the `deorbit solve` path):

* impulsive: the least single Keplerian impulse onto the target line (Stern / Green & Stern
  optimal burn point with the EI speed and flight-path angle tied by the line, through
  baselines.impulsive.EIRelation); propellant by the rocket equation with the model's own
  exhaust speed T/ṁ (the one the finite burns deplete mass with);
* shuttle: ShuttleGuidance's first targeting (Tempelman 1973 Sections 1 and 2), i.e.
  `deorbit solve --mode shuttle`: its own opportunity, chosen with Tempelman's crossrange
  (site at the landing time vs the orbit plane, |d_CR| <= limits.crossrange_tol_m);
* optimal: plan_deorbit (or plan_auto) with target set `line` and the requested sequence,
  i.e. `deorbit solve --targets line`: its own target point and window, chosen with the
  crossrange at EI (site at the EI time vs the orbit plane, <= 1000 km);
* same opportunity: the optimal guidance solved from the Shuttle plan's opportunity:
  CBC from the state `SAME_OPP_MARGIN_S` before the Shuttle ignition (the leading coast
  optimised locally, Solver.solve: the same burn-start neighbourhood), BC from the state at
  the Shuttle ignition itself (same ignition time and state, optimal steering and burn
  length), and CBC from half an orbit before the Shuttle ignition (same revolution: the
  leading coast may reach the cheapest burn point of that revolution; the crossrange then
  differs from the Shuttle plan's and is reported, not enforced).

Runs one worker process per case (--jobs at a time), each killed after --case-timeout-s
(what it had finished is kept), writes one JSON line per case to <out-json>.partial.jsonl as
soon as it is done (--resume reuses the finished rows made with the same settings), and
renders the Markdown and JSON from those rows.
"""
from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .cases import get_case
from .cases import UnknownCaseError, parse_case_list
from .config import SEQUENCE_CHOICES, GuidanceConfig
from .constants import PROFILES
from .targets import TargetSpec

DEFAULT_CASES = "circular-1..28,elliptic-1..30"
KINDS = {"circular": 28, "elliptic": 30}
DEFAULT_TIMEOUT_S = 900.0
SAME_OPP_MARGIN_S = 600.0
# optimal - shuttle propellant above this counts as "the optimal used more" (solver tolerance:
# the shooting residuals give burn times to ~1e-6 s, i.e. ~2e-5 kg; this is 0.6 ms of burn)
TIE_TOL_KG = 0.01
ROW_VERSION = 2


# --- case lists -----------------------------------------------------------------------------
def parse_cases(text, usage_error=None):
    """Case names from a --cases list (cases.parse_case_list); bad input -> usage_error."""
    if usage_error is None:
        from .cli import UsageError as usage_error
    try:
        return parse_case_list(text)
    except UnknownCaseError as exc:
        raise usage_error(f"case {exc.name!r} out of range: circular-1..28, elliptic-1..30") from None
    except ValueError as exc:
        raise usage_error(str(exc)) from None


# --- the target line as an EI relation for the impulsive baseline --------------------------
def line_relation(targets: TargetSpec, speed_hi_mps: float = 9000.0):
    """baselines.impulsive.EIRelation for the target line: γ(V) = targets.line_fpa_deg(V) over
    the speeds where the line descends (γ < 0; from γ = -0.001° up to speed_hi_mps)."""
    from scipy.optimize import brentq
    from .baselines.impulsive import EIRelation
    g = targets.line_fpa_deg
    # γ = 0 at V0 = -c1/c2 (c1 > 0, c2 < 0); γ decreases with V above it
    v0 = -targets.line_c1_mps / targets.line_c2 if targets.line_c2 < 0 else 1000.0
    lo = brentq(lambda V: g(V) + 1e-3, v0 * (1 - 1e-9), speed_hi_mps)
    return EIRelation.fpa_of_speed(g, lo, speed_hi_mps, name="line")


def impulsive_on_line(case, config: GuidanceConfig) -> dict:
    """Least single impulse from the case's orbit onto the target line (Keplerian, planar)."""
    from .baselines import impulsive as imp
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
    from .shuttle import ShuttleGuidance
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
    from .planning import PlanError, plan_auto, plan_deorbit
    t = time.perf_counter()
    try:
        plan = (plan_auto if config.sequence == "auto" else plan_deorbit)(0.0, r, v, m, config)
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
    from .kepler import coast_si as _coast_si
    from .planning import Solver, shifted as _shifted
    mu = config.profile.mu_m3ps2
    out, cbc_plan = {}, None
    from .planning import orbital_period_s
    half = 0.5 * orbital_period_s(r, v, mu)
    for key, seq, t_from in (("cbc", "CBC", max(tgt.t_ig_s - SAME_OPP_MARGIN_S, 0.0)), ("bc", "BC", tgt.t_ig_s),
                             ("rev", "CBC", max(tgt.t_ig_s - half, 0.0))):
        t = time.perf_counter()
        rc, vc = _coast_si(r, v, t_from, mu)
        solver = Solver(config, seq, tgt.site_unit)
        tried = []
        try:
            tried.append(("cold", solver.solve(t_from, rc, vc, m)))
            if key == "bc" and cbc_plan is not None and cbc_plan.converged:
                # also from the CBC solution continued along the orbit to the Shuttle ignition
                # (a cold BC solve may land on a worse local solution of the line set)
                t_w = t_from - 1e-3         # just before: the warm start is then inside the burn
                if hasattr(solver, "march"):
                    warm = solver.march(cbc_plan, t_w)
                else:                       # rotated along the orbit (exact on a circle)
                    warm = _shifted(cbc_plan, t_w - cbc_plan._inner.t0_s)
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
    except Exception as exc:          # noqa: BLE001 - reported in the row, never hidden
        sh, tgt = {"valid": False, "reason": f"shuttle targeting raised {type(exc).__name__}: {exc}"}, None
    put("shuttle", sh)
    put("optimal", _optimal(r, v, m, cfg))
    if tgt is not None:
        put("same_opportunity", _same_opportunity(r, v, m, cfg, tgt))
    else:
        put("same_opportunity", None)
    return row


# --- worker pool with per-case timeouts -----------------------------------------------------
PARTS = ("impulsive", "shuttle", "optimal", "same_opportunity")


def _worker(name, profile, sequence, conn):
    import signal
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # the parent handles ^C and ends the workers
    try:
        np.seterr(all="ignore")
        run_case(name, profile, sequence, send=lambda part, data: conn.send(("part", part, _clean(data))))
        conn.send(("done", None, None))
    except BaseException as exc:       # noqa: BLE001 - the parent records it
        try:
            conn.send(("error", None, f"{type(exc).__name__}: {exc}"))
        except Exception:               # noqa: BLE001
            pass
    finally:
        conn.close()


def run_pool(names, settings, jobs, timeout_s, on_row, progress=None):
    """Run the cases, at most `jobs` worker processes at a time; on_row(row) for each."""
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    pending = list(names)
    running = {}
    total, k = len(names), 0
    try:
        while pending or running:
            while pending and len(running) < jobs:
                nm = pending.pop(0)
                parent, child = ctx.Pipe(duplex=False)
                p = ctx.Process(target=_worker, args=(nm, settings["profile"], settings["sequence"], child),
                                daemon=True)
                p.start()
                child.close()
                running[nm] = {"proc": p, "conn": parent, "t0": time.monotonic(), "parts": {}}
            time.sleep(0.05)
            for nm in list(running):
                job = running[nm]
                status = None
                try:
                    while job["conn"].poll():
                        kind, part, data = job["conn"].recv()
                        if kind == "part":
                            job["parts"][part] = data
                        elif kind == "done":
                            status = ("done", "")
                        else:
                            status = ("error", data)
                except (EOFError, OSError):
                    if status is None:
                        status = ("error", f"worker exited (code {job['proc'].exitcode})")
                wall = time.monotonic() - job["t0"]
                if status is None and wall > timeout_s:
                    status = ("timeout", f"case timeout after {timeout_s:g} s")
                    job["proc"].terminate()
                if status is None and not job["proc"].is_alive() and not job["conn"].poll():
                    status = ("error", f"worker exited (code {job['proc'].exitcode})")
                if status is None:
                    continue
                job["proc"].join(5)
                if job["proc"].is_alive():
                    job["proc"].kill()
                    job["proc"].join()
                job["conn"].close()
                del running[nm]
                row = make_row(nm, settings, job["parts"], status[0], status[1], wall)
                k += 1
                on_row(row)
                if progress:
                    progress(k, total, row)
    finally:
        for job in running.values():
            job["proc"].terminate()
            job["proc"].join(5)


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


# --- JSONL partial results ------------------------------------------------------------------
def partial_path(out_json) -> Path:
    return Path(str(out_json) + ".partial.jsonl")


def load_partial(path: Path, settings) -> dict:
    """Rows of earlier runs with the same settings (last one per case wins)."""
    rows = {}
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue                    # a line cut by an interrupted write
        if row.get("version") == ROW_VERSION and row.get("settings") == settings and "case" in row:
            rows[row["case"]] = derive(row)
    return rows


# --- rendering -------------------------------------------------------------------------------
def _f(x, fmt=".1f"):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, fmt)


SAME = (("cbc", "same neighbourhood CBC"), ("bc", "same ignition BC"), ("rev", "same revolution CBC"))


def summary(rows, names) -> dict:
    got = [rows[n] for n in names if n in rows]
    both = [r for r in got if r["both_valid"]]
    savings = [r["saving_pct"] for r in both]
    so_valid = lambda r, k: bool(isinstance(r.get("same_opportunity"), dict)  # noqa: E731
                                 and (r["same_opportunity"].get(k) or {}).get("valid"))
    out = {
        "cases": len(names), "finished": sum(1 for r in got if r["status"] == "done"),
        "incomplete": [n for n in names if n not in rows or rows[n]["status"] != "done"],
        "valid": {"impulsive": sum(1 for r in got if r["impulsive"].get("valid")),
                  "shuttle": sum(1 for r in got if r["shuttle"].get("valid")),
                  "optimal": sum(1 for r in got if r["optimal"].get("valid")),
                  "both": len(both),
                  **{f"same_{k}": sum(1 for r in got if so_valid(r, k)) for k, _ in SAME}},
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
         f"(`deorbit_guidance/compare_cli.py`); the same rows are in `{meta['json_name']}`.", ""]
    L += ["## Summary", "",
          f"- Cases: {s['cases']} ({s['finished']} finished"
          + (f"; **incomplete: {', '.join(s['incomplete'])}** — resume with `{meta['command']} --resume`"
             if s["incomplete"] else "") + ").",
          f"- Valid: impulsive {v['impulsive']}, Shuttle-style mode {v['shuttle']}, optimal (`line` set, "
          f"{settings['sequence']}) {v['optimal']}, both Shuttle and optimal {v['both']}.",
          f"- Saving (shuttle − optimal)/shuttle on the {v['both']} cases where both are valid: "
          f"max {_f(s['saving_pct_max'], '.4f')} % ({s['saving_pct_max_case'] or '-'}), "
          f"min {_f(s['saving_pct_min'], '.4f')} % ({s['saving_pct_min_case'] or '-'}).",
          "- Same opportunity (optimal from the Shuttle plan's opportunity), saving range: " + "; ".join(
              f"{label} {_f(s[f'same_{k}_saving_pct_min'], '.4f')} … {_f(s[f'same_{k}_saving_pct_max'], '.4f')} % "
              f"({v[f'same_{k}']} valid)" for k, label in SAME) + ".",
          "- **Optimal never uses more propellant than the Shuttle-style mode where both are valid: "
          + ("yes" if s["optimal_never_more"] else "NO") + f"** (tolerance {TIE_TOL_KG:g} kg"
          + (f"; equal within it on {len(s['ties'])} case(s): {', '.join(s['ties'])}" if s["ties"] else "")
          + (f"; violations: {', '.join(s['violations'])}" if s["violations"] else "") + ").",
          "- Same-opportunity cases where the optimal uses more than the Shuttle plan: " + "; ".join(
              f"{label} {', '.join(s[f'same_{k}_violations']) or 'none'}" for k, label in SAME) + ".",
          f"- Impulsive estimate minus optimal finite-burn propellant: at most {_f(s['impulsive_minus_optimal_kg_max'], '+.2f')} kg "
          "(the best single impulse, not a strict bound on a finite burn: see By orbit type).", ""]
    L += ["## By orbit type", "",
          "| orbits | both valid | saving % | same-ign BC saving % | same-nbhd CBC saving % | same-rev CBC saving % "
          "| Shuttle burn s | optimal burn s | (optimal − impulsive)/impulsive % |", "|---|---|---|---|---|---|---|---|---|"]
    for kind, k in by_kind(rows, names).items():
        rng = lambda key, fmt="+.4f": (f"{_f(k[key][0], fmt)} … {_f(k[key][1], fmt)}"  # noqa: E731
                                       if k[key] else "-")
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
          f"- **Optimal**: `plan_{'auto' if settings['sequence'] == 'auto' else 'deorbit'}` with target set `line` "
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
        ok = lambda p: "-" if p.get("missing") else ("yes" if p.get("valid") else "no")  # noqa: E731
        val = lambda p, k, fmt=".1f": _f(p.get(k), fmt) if p.get("valid") else "-"    # noqa: E731
        flag = " ⚠" if r["violation"] else ""
        L.append("| " + " | ".join([
            n, val(im, "delta_v_mps", ".2f"), val(im, "propellant_kg"),
            ok(sh), val(sh, "burn_time_s", ".2f"), val(sh, "propellant_kg"),
            _f(she.get("speed_mps"), ".2f") if sh.get("valid") else "-",
            _f(she.get("fpa_deg"), ".4f") if sh.get("valid") else "-",
            val(sh, "line_error_deg", ".1e"), val(sh, "crossrange_landing_km", ".0f"),
            val(sh, "crossrange_ei_km", ".0f"),
            ok(op), op.get("sequence", "-") if op.get("valid") else "-", val(op, "burn_time_s", ".2f"),
            val(op, "propellant_kg"), _f(ope.get("speed_mps"), ".2f") if op.get("valid") else "-",
            _f(ope.get("fpa_deg"), ".4f") if op.get("valid") else "-", val(op, "crossrange_ei_km", ".0f"),
            _f(r["saving_pct"], "+.4f") + flag,
            val(cb, "propellant_kg"), _f(r.get("same_cbc_saving_pct"), "+.4f") + (" ⚠" if r.get("same_cbc_violation") else ""),
            val(cb, "ignition_shift_s", "+.0f"),
            val(bc, "propellant_kg"), _f(r.get("same_bc_saving_pct"), "+.4f") + (" ⚠" if r.get("same_bc_violation") else ""),
            val(rv, "propellant_kg"), _f(r.get("same_rev_saving_pct"), "+.4f") + (" ⚠" if r.get("same_rev_violation") else ""),
            val(rv, "ignition_shift_s", "+.0f"), val(rv, "crossrange_ei_km", ".0f"),
            _reasons(r)]) + " |")
    L += ["", f"⚠ = the optimal plan uses more than {TIE_TOL_KG:g} kg more propellant than the Shuttle plan.", "",
          f"Wall time {meta['wall_s']:.0f} s for the cases run now with {meta['jobs']} worker(s) "
          f"on {platform.machine()} / Python {platform.python_version()}; per-case timeout {meta['timeout_s']:g} s.",
          ""]
    return "\n".join(L)


def render_json(rows, names, settings, meta) -> dict:
    return _clean({"command": meta["command"], "settings": settings, "summary": summary(rows, names),
                   "by_orbit_type": by_kind(rows, names),
                   "tie_tolerance_kg": TIE_TOL_KG, "same_opportunity_margin_s": SAME_OPP_MARGIN_S,
                   "notes": meta.get("notes", []),
                   "rows": [rows.get(n, {"case": n, "status": "not run"}) for n in names]})


def _clean(o):
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        f = float(o)
        return f if math.isfinite(f) else None
    return o


# --- CLI ---------------------------------------------------------------------------------------
def register(sub):
    p = sub.add_parser("compare", help="optimal vs Shuttle-style vs impulsive, side by side (Markdown + JSON)")
    p.add_argument("--cases", default=DEFAULT_CASES, help=f"case list (default {DEFAULT_CASES}; or all)")
    p.add_argument("--profile", default="standard", help="conventions: " + ", ".join(PROFILES))
    p.add_argument("--sequence", default="CBC", help="optimal burn sequence: " + ", ".join(SEQUENCE_CHOICES))
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--json", action="store_true", help="print the JSON document on stdout")
    p.add_argument("--out-md", default="docs/compare.md", help="Markdown output (default docs/compare.md)")
    p.add_argument("--out-json", default="docs/compare.json", help="JSON output (default docs/compare.json)")
    p.add_argument("--resume", action="store_true",
                   help="reuse finished rows of <out-json>.partial.jsonl made with the same settings")
    p.add_argument("--case-timeout-s", type=float, default=DEFAULT_TIMEOUT_S,
                   help=f"wall-time limit per case (default {DEFAULT_TIMEOUT_S:g} s)")
    p.add_argument("--notes", help="a text file of Markdown lines for the Findings section of --out-md")
    p.set_defaults(func=run)


def _command_line(args, names):
    parts = ["deorbit compare"]
    if args.cases != DEFAULT_CASES:
        parts.append(f"--cases {args.cases}")
    if args.profile != "standard":
        parts.append(f"--profile {args.profile}")
    if args.sequence != "CBC":
        parts.append(f"--sequence {args.sequence}")
    if args.out_md != "docs/compare.md":
        parts.append(f"--out-md {args.out_md}")
    if args.out_json != "docs/compare.json":
        parts.append(f"--out-json {args.out_json}")
    return " ".join(parts)


def run(args):
    from .cli import UsageError

    names = parse_cases(args.cases, UsageError)
    if args.profile not in PROFILES:
        raise UsageError(f"unknown profile {args.profile!r}; known: {', '.join(PROFILES)}")
    if args.sequence not in SEQUENCE_CHOICES:
        raise UsageError(f"unknown sequence {args.sequence!r}; use one of {', '.join(SEQUENCE_CHOICES)}")
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {jobs}")
    if not (math.isfinite(args.case_timeout_s) and args.case_timeout_s > 0):
        raise UsageError(f"--case-timeout-s must be a positive number, got {args.case_timeout_s}")
    for opt, path in (("--out-md", args.out_md), ("--out-json", args.out_json)):
        if not path or Path(path).is_dir():
            raise UsageError(f"{opt} must be a file path, got {path!r}")
    notes = []
    if args.notes:
        try:
            notes = Path(args.notes).read_text().strip().splitlines()
        except OSError as exc:
            raise UsageError(f"cannot read --notes file: {exc}") from None
    settings = {"profile": args.profile, "sequence": args.sequence}
    out_md, out_json = Path(args.out_md), Path(args.out_json)
    part = partial_path(out_json)
    try:
        out_json.parent.mkdir(parents=True, exist_ok=True)
        out_md.parent.mkdir(parents=True, exist_ok=True)
        rows = load_partial(part, settings) if args.resume else {}
        if not args.resume and part.exists():
            part.unlink()
    except OSError as exc:
        raise UsageError(f"cannot write the outputs: {exc}") from None
    rows = {n: r for n, r in rows.items() if r.get("status") == "done"}
    todo = [n for n in names if n not in rows]
    if args.resume:
        print(f"compare: {len(names) - len(todo)} case(s) reused from {part}, {len(todo)} to run",
              file=sys.stderr)
    # import the solvers once, before the workers fork: every case uses the same code
    from . import planning, shuttle  # noqa: F401
    from .baselines import impulsive  # noqa: F401
    t0 = time.perf_counter()

    def on_row(row):
        rows[row["case"]] = row
        with part.open("a") as fh:
            fh.write(json.dumps(_clean(row)) + "\n")
            fh.flush()

    def progress(k, total, row):
        sh, op = row["shuttle"], row["optimal"]
        print(f"[{k}/{total}] {row['case']}: {row['status']}"
              f", shuttle {_f(sh.get('propellant_kg')) if sh.get('valid') else 'invalid'}"
              f", optimal {_f(op.get('propellant_kg')) if op.get('valid') else 'invalid'}"
              f", saving {_f(row['saving_pct'], '+.4f')} %  ({row['wall_s']:.1f} s)", file=sys.stderr, flush=True)

    import signal

    def _term(*_):
        raise KeyboardInterrupt
    old_term = signal.signal(signal.SIGTERM, _term)
    interrupted = False
    try:
        run_pool(todo, settings, jobs, args.case_timeout_s, on_row, progress)
    except KeyboardInterrupt:
        interrupted = True
        print(f"compare: interrupted; finished rows are in {part} (rerun with --resume)", file=sys.stderr)
    finally:
        signal.signal(signal.SIGTERM, old_term)
    meta = {"command": _command_line(args, names), "json_name": out_json.name, "wall_s": time.perf_counter() - t0,
            "jobs": jobs, "timeout_s": args.case_timeout_s, "notes": notes}
    doc = render_json(rows, names, settings, meta)
    out_md.write_text(render_md(rows, names, settings, meta))
    out_json.write_text(json.dumps(doc, indent=1) + "\n")
    s = doc["summary"]
    print(f"compare: {s['finished']}/{s['cases']} finished; valid shuttle {s['valid']['shuttle']}, optimal "
          f"{s['valid']['optimal']}, both {s['valid']['both']}; saving {_f(s['saving_pct_min'], '.4f')} … "
          f"{_f(s['saving_pct_max'], '.4f')} %; optimal never more: {s['optimal_never_more']}"
          f"{'' if not s['violations'] else ' (violations: ' + ', '.join(s['violations']) + ')'}; "
          f"wrote {out_md} and {out_json}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc))
    return 130 if interrupted else 0
