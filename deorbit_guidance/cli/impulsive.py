"""`deorbit impulsive`: impulsive deorbit baselines (thesis Sec. 4.1, 5.2; Tables 4.2, 4.3).

  deorbit impulsive --altitude-km 250 [--ei-speed 7879.5 --ei-fpa -1]
  deorbit impulsive --case elliptic-3 [--ei-relation fixed|free|shuttle]
  deorbit impulsive --table 4.2 | 4.3
each with --json (one JSON object on stdout).
"""
from __future__ import annotations

import json
import math
import sys

from deorbit_guidance.baselines import impulsive as imp
from deorbit_guidance.baselines.thesis_tables import (
    TABLE_4_2,
    TABLE_4_2_EI,
    TABLE_4_3,
    THESIS_MODEL_EI_ALTITUDE_OFFSET_M,
)
from deorbit_guidance.cases import get_case
from deorbit_guidance.constants import (
    EI_ALTITUDE_M,
    MU_THESIS_M3PS2,
    MU_WGS84_M3PS2,
    R_REF_M,
    SHUTTLE_TARGETING,
)
from deorbit_guidance.errors import UsageError

DEFAULT_EI_SPEED_MPS = 7879.5
DEFAULT_EI_FPA_DEG = -1.0
# Sane ranges of the physical inputs (exit 2 outside them). The model's radius is the Earth's
# (R_REF_M), so mu is the Earth's to 1 % (WGS-84 and the thesis' value differ by 2e-6); an orbit
# between the EI altitude and 100,000 km; EI below 1000 km (as TargetSpec); the EI speed between
# the circular and the escape speed at the EI radius (below: no transfer orbit reaches back up
# to an orbit above EI; above: the "transfer" is not bound).
MU_RANGE_M3PS2 = (0.99 * MU_WGS84_M3PS2, 1.01 * MU_WGS84_M3PS2)
ALTITUDE_MAX_KM = 1.0e5
EI_ALTITUDE_MAX_KM = 1000.0


def register(sub):
    p = sub.add_parser("impulsive", help="impulsive deorbit baselines (Robertson / Stern; Tables 4.2, 4.3)",
                       description="Single-impulse Keplerian deorbit to the EI interface.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--altitude-km", type=float, help="circular orbit altitude (km above 6378 km)")
    src.add_argument("--case", help="catalogue case: circular-1..28 or elliptic-1..30")
    src.add_argument("--table", choices=["4.2", "4.3"], help="recompute a thesis table beside the printed values")
    p.add_argument("--ei-speed", type=float, help=f"EI speed m/s (fixed mode; default {DEFAULT_EI_SPEED_MPS})")
    p.add_argument("--ei-fpa", type=float, help=f"EI flight-path angle deg (default {DEFAULT_EI_FPA_DEG})")
    p.add_argument("--ei-altitude-km", type=float, default=EI_ALTITUDE_M / 1e3, help="EI altitude km (default 120)")
    p.add_argument("--ei-relation", choices=["fixed", "free", "shuttle"], default="fixed",
                   help="EI speed: fixed (default), free (Stern), or the Shuttle targeting line V*(gamma*)")
    p.add_argument("--mu", default="wgs84", help="gravitational parameter: wgs84 (default), thesis, or m^3/s^2")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _mu(text):
    t = str(text).strip().lower()
    if t == "wgs84":
        return MU_WGS84_M3PS2
    if t == "thesis":
        return MU_THESIS_M3PS2
    try:
        mu = float(t)
    except ValueError:
        raise UsageError(f"--mu must be wgs84, thesis or a number in m^3/s^2, got {text!r}") from None
    lo, hi = MU_RANGE_M3PS2
    if not (math.isfinite(mu) and lo <= mu <= hi):
        raise UsageError(f"--mu must be the Earth's, {lo:.4e}..{hi:.4e} m^3/s^2 (the model's radius is "
                         f"the Earth's), got {text!r}")
    return mu


def check_ranges(args, mu):
    """Physical inputs outside the sane ranges above are bad input (UsageError, exit 2)."""
    he_km = args.ei_altitude_km
    if not 0.0 < he_km < EI_ALTITUDE_MAX_KM:
        raise UsageError(f"--ei-altitude-km must be in (0, {EI_ALTITUDE_MAX_KM:g}) km, got {he_km:g}")
    if args.altitude_km is not None and not he_km < args.altitude_km <= ALTITUDE_MAX_KM:
        raise UsageError(f"--altitude-km must be above the EI altitude {he_km:g} km and at most "
                         f"{ALTITUDE_MAX_KM:g} km, got {args.altitude_km:g}")
    if args.ei_speed is not None:
        r_ei = R_REF_M + he_km * 1e3
        v_c, v_esc = math.sqrt(mu / r_ei), math.sqrt(2.0 * mu / r_ei)
        if not v_c < args.ei_speed < v_esc:
            raise UsageError(f"--ei-speed must be between the circular speed {v_c:.1f} m/s and the escape "
                             f"speed {v_esc:.1f} m/s at the EI altitude {he_km:g} km, got {args.ei_speed:g}")


def run(args):
    mu = _mu(args.mu)
    for name in ("altitude_km", "ei_speed", "ei_fpa", "ei_altitude_km"):
        val = getattr(args, name)
        if val is not None and not math.isfinite(val):
            raise UsageError(f"--{name.replace('_', '-')} must be finite, got {val}")
    if args.ei_relation != "fixed" and args.ei_speed is not None:
        raise UsageError(f"--ei-speed does not apply with --ei-relation {args.ei_relation}")
    if args.ei_relation == "shuttle" and args.ei_fpa is not None:
        raise UsageError("--ei-fpa does not apply with --ei-relation shuttle (the relation sets it)")
    check_ranges(args, mu)
    try:
        if args.table:
            if args.ei_relation != "fixed":
                raise UsageError("--table uses fixed EI conditions; drop --ei-relation")
            out = _table_4_2(args, mu) if args.table == "4.2" else _table_4_3(args, mu)
        elif args.altitude_km is not None:
            out = _single(args, mu, args.altitude_km * 1e3, 0.0, None)
        else:
            case = get_case(args.case)
            out = _single(args, mu, case.perigee_altitude_m, case.eccentricity, case)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(_clean(out)))
    else:
        _print(out)
    if out.get("exists") is False:      # a single case without a solution: the exit code says so too
        print(f"deorbit: no solution: {out['reason']}", file=sys.stderr)
        return 1
    return 0


def _ei(args):
    v = DEFAULT_EI_SPEED_MPS if args.ei_speed is None else args.ei_speed
    g = DEFAULT_EI_FPA_DEG if args.ei_fpa is None else args.ei_fpa
    return v, g, args.ei_altitude_km * 1e3


def _single(args, mu, h_m, e, case):
    v, g, he = _ei(args)
    if args.ei_relation == "fixed" and e == 0.0:
        res = imp.circular_impulse(h_m, v, g, he, mu)
        out = {"kind": "circular", "method": "robertson", **res.as_dict()}
    else:
        kw = dict(ei_altitude_m=he, mu=mu)
        if args.ei_relation == "fixed":
            kw.update(ei_fpa_deg=g, ei_speed_mps=v)
        elif args.ei_relation == "free":
            kw.update(ei_fpa_deg=g)
        else:
            kw.update(relation=imp.EIRelation.shuttle(SHUTTLE_TARGETING))
        if case is not None:
            res = imp.optimal_impulse_for_case(case, **kw)
        else:
            res = imp.optimal_impulse_elliptic(h_m, e, **kw)
        out = {"kind": "elliptic" if e > 0 else "circular", "method": "optimal-point", **res.as_dict()}
    if case is not None:
        out["case"] = case.name
    return out


def _table_4_2(args, mu):
    v = TABLE_4_2_EI["speed_mps"] if args.ei_speed is None else args.ei_speed
    g = TABLE_4_2_EI["fpa_deg"] if args.ei_fpa is None else args.ei_fpa
    he = args.ei_altitude_km * 1e3
    he_t = he + THESIS_MODEL_EI_ALTITUDE_OFFSET_M
    rows = []
    for h_km, dv_p, d_p, t_p in TABLE_4_2:
        c = imp.circular_impulse(h_km * 1e3, v, g, he, mu)
        t = imp.circular_impulse_thesis_model(h_km * 1e3, v, g, he_t, mu)
        rows.append({"altitude_km": h_km,
                     "printed": {"delta_v_mps": dv_p * 1e3, "delta_deg": d_p, "time_to_ei_s": t_p},
                     "exists": c.exists,
                     "delta_v_mps": c.delta_v_mps, "delta_deg": c.delta_deg, "time_to_ei_s": c.time_to_ei_s,
                     "thesis_model": {"delta_v_mps": t["delta_v_mps"], "delta_deg": t["delta_deg"],
                                      "time_to_ei_s": t["time_to_ei_s"], "acos_clipped": t["clipped"]}})
    T = imp.transfer_orbit(v, g, he, mu)
    Tt = imp.transfer_orbit(v, g, he_t, mu)
    return {"table": "4.2", "ei_speed_mps": v, "ei_fpa_deg": g, "ei_altitude_m": he, "mu": mu,
            "transfer_apogee_altitude_m": T.apogee_altitude_m,
            "thesis_model": {"ei_altitude_m": he_t, "transfer_apogee_altitude_m": Tt.apogee_altitude_m,
                             "note": "EI radius 6378.137 km + h_EI, acos clipped, E = principal atan"},
            "rows": rows}


def _table_4_3(args, mu):
    if args.ei_speed is not None or args.ei_fpa is not None:
        raise UsageError("--table 4.3 has its own EI conditions; drop --ei-speed/--ei-fpa")
    he = args.ei_altitude_km * 1e3
    rows = []
    for g, v_p, ra_p, v_exact in TABLE_4_3:
        rows.append({"ei_fpa_deg": g, "ei_speed_mps": v_p, "printed_apogee_altitude_km": ra_p,
                     "apogee_altitude_m": imp.transfer_apogee_altitude_m(v_p, g, he, mu),
                     "ei_speed_exact_mps": v_exact,
                     "apogee_altitude_exact_speed_m": imp.transfer_apogee_altitude_m(v_exact, g, he, mu),
                     "apogee_altitude_thesis_model_m": imp.transfer_apogee_altitude_m(
                         v_p, g, he + THESIS_MODEL_EI_ALTITUDE_OFFSET_M, mu)})
    return {"table": "4.3", "ei_altitude_m": he, "mu": mu, "rows": rows}


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, bool) or o is None or isinstance(o, (int, str)):
        return o
    try:
        f = float(o)
    except (TypeError, ValueError):
        return o
    return f if math.isfinite(f) else None


def _f(x, fmt):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def _print(out):
    if out.get("table") == "4.2":
        print(f"Table 4.2  EI {out['ei_fpa_deg']:g} deg, {out['ei_speed_mps']:g} m/s, "
              f"{out['ei_altitude_m'] / 1e3:g} km; mu {out['mu']:.7e}; transfer apogee "
              f"{out['transfer_apogee_altitude_m'] / 1e3:.3f} km")
        print(f"thesis model: {out['thesis_model']['note']} (apogee "
              f"{out['thesis_model']['transfer_apogee_altitude_m'] / 1e3:.3f} km)")
        print(f"{'h km':>5} | {'printed dV':>10} {'delta':>7} {'dT_E':>5} | {'exists':>6} {'dV m/s':>8} "
              f"{'delta':>8} {'dT_E s':>7} | {'model dV':>8} {'delta':>7} {'dT_E':>5}")
        for r in out["rows"]:
            pr, tm = r["printed"], r["thesis_model"]
            print(f"{r['altitude_km']:>5} | {pr['delta_v_mps']:>10.1f} {pr['delta_deg']:>7.2f} {pr['time_to_ei_s']:>5} | "
                  f"{'yes' if r['exists'] else 'no':>6} {_f(r['delta_v_mps'], '8.2f'):>8} "
                  f"{_f(r['delta_deg'], '8.2f'):>8} {_f(r['time_to_ei_s'], '7.0f'):>7} | "
                  f"{tm['delta_v_mps']:>8.2f} {tm['delta_deg']:>7.2f} {tm['time_to_ei_s']:>5.0f}"
                  f"{' (clipped)' if tm['acos_clipped'] else ''}")
        return
    if out.get("table") == "4.3":
        print(f"Table 4.3  EI altitude {out['ei_altitude_m'] / 1e3:g} km; mu {out['mu']:.7e}")
        print(f"{'gamma':>7} {'V m/s':>8} | {'printed km':>10} | {'apogee km':>9} | {'V exact':>8} {'apogee km':>9} | "
              f"{'model km':>8}")
        for r in out["rows"]:
            print(f"{r['ei_fpa_deg']:>7.3f} {r['ei_speed_mps']:>8.2f} | {r['printed_apogee_altitude_km']:>10} | "
                  f"{r['apogee_altitude_m'] / 1e3:>9.3f} | {r['ei_speed_exact_mps']:>8.2f} "
                  f"{r['apogee_altitude_exact_speed_m'] / 1e3:>9.3f} | {r['apogee_altitude_thesis_model_m'] / 1e3:>8.3f}")
        print("model: EI radius 6378.137 km + h_EI (the setting that reproduces Table 4.2)")
        return
    skip = {"extra", "mu", "r_ref_m", "kind", "method"}
    head = f"{out.get('case', '')} {out['kind']} ({out['method']}"
    head += f", {out['mode']} EI speed)" if "mode" in out else ")"
    print(head.strip())
    if not out["exists"]:
        print(f"no solution: {out['reason']}")
    for k, v in out.items():
        if k in skip or k in ("exists", "reason", "case", "mode"):
            continue
        if isinstance(v, float):
            if not out["exists"] and not math.isfinite(v):
                continue
            if k.endswith("altitude_m"):
                k, v = k[:-2] + "_km", v / 1e3
            print(f"  {k:32s} {_f(v, '.4f')}")
    for k, v in out.get("extra", {}).items():
        print(f"  {k:32s} {_f(v, '.4f')}")
