"""`deorbit solve`: plan a deorbit from a catalogue case or a given state."""
from __future__ import annotations

import json
import math
import sys
from dataclasses import replace

import numpy as np

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import COLD_FALLBACK_CHOICES, ConfigError, GuidanceConfig
from deorbit_guidance.constants import PROFILES, VEHICLES, with_overrides
from deorbit_guidance.errors import PlanError, UsageError
from deorbit_guidance.guidance import cold_fallback_for
from deorbit_guidance.interfaces import require_state
from deorbit_guidance.planning import plan_auto, plan_deorbit
from deorbit_guidance.planning.solver import cold_fallback
from deorbit_guidance.sequences import is_auto
from deorbit_guidance.shuttle import ShuttleGuidance
from deorbit_guidance.targets import TargetSpec

from .guidance_options import add_guidance_options, site_of
from .options import parse_floats


def add_common_options(p, *, solver: bool = False):
    """Options shared by solve and opportunities: the state, the mass, the guidance's options
    (guidance_options, the ones `deorbit sim` takes; with `solver` also --mode and --method),
    set5's EI point and the crossrange tolerance."""
    src = p.add_mutually_exclusive_group()
    src.add_argument("--case", help="catalogue case: circular-1..28, elliptic-1..30")
    src.add_argument("--state", help="ECI state x,y,z,vx,vy,vz in m and m/s")
    p.add_argument("--mass", type=float, help="mass in kg (default: the vehicle's)")
    add_guidance_options(p, solver=solver)
    p.add_argument("--ei-speed", type=float, help="set5 EI speed in m/s (default 7879.5)")
    p.add_argument("--ei-fpa", type=float, help="set5 EI flight-path angle in deg (default -1)")
    p.add_argument("--crossrange-tol-km", type=float, help="crossrange tolerance (default 1000 km)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def config_from_args(args) -> GuidanceConfig:
    """GuidanceConfig from parsed options; raises UsageError on bad input (the names are
    argparse choices already)."""
    try:
        site = site_of(args.site)
        kw = {}
        if args.ei_speed is not None:
            kw["speed_mps"] = args.ei_speed
        if args.ei_fpa is not None:
            kw["fpa_deg"] = args.ei_fpa
        targets = TargetSpec(args.targets, **kw)
        base = GuidanceConfig()
        limits = with_overrides(base.limits, crossrange_tol_m=None if args.crossrange_tol_km is None
                                else args.crossrange_tol_km * 1e3)
        return GuidanceConfig(vehicle=VEHICLES[args.vehicle], site=site, profile=PROFILES[args.profile],
                              targets=targets, sequence=args.sequence, limits=limits,
                              gravity=args.guidance_gravity, opportunity=args.opportunity)
    except (ConfigError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def state_from_args(args, config):
    """(r_m, v_mps, mass_kg, case name) from --case/--state/--mass."""
    if args.case:
        try:
            r, v = get_case(args.case).state(config.profile.mu_m3ps2)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        name = args.case
    elif args.state:
        vals = parse_floats(args.state, 6, "--state")
        r, v = np.array(vals[:3]), np.array(vals[3:])
        name = "state"
    else:
        raise UsageError("give --case or --state")
    mass = config.vehicle.mass_kg if args.mass is None else args.mass
    if not math.isfinite(mass) or mass <= 0:
        raise UsageError(f"--mass must be a positive number, got {mass}")
    return r, v, mass, name


def _convex_plan(config, r, v, mass):
    """`--method convex`: the convex guidance's first plan (target point, manual coast, ignition
    search) from the state; one burn (BC/CBC). (plan, "") or (None, why): a state the guidance
    refuses is bad input (PlanError), a solve that fails is not."""
    from deorbit_guidance.convex import ConvexGuidance
    require_state(r, v, mass, config)
    g = ConvexGuidance(config)
    out = g.update(0.0, r, v, mass)
    return g.first_plan, (out.reason or "the convex method found no plan")


def register(sub):
    p = sub.add_parser("solve", help="plan the optimal deorbit burn(s) from a state")
    add_common_options(p, solver=True)
    p.add_argument("--cold-fallback", default="none", choices=COLD_FALLBACK_CHOICES,
                   help="indirect method: start a failed cold start from the convex plan (docs/convex.md)")
    p.set_defaults(func=run)


def run(args):
    config = config_from_args(args)
    r, v, mass, name = state_from_args(args, config)
    if args.mode == "shuttle":
        return _run_shuttle(args, replace(config, mode="shuttle"), r, v, mass, name)
    try:
        if args.cold_fallback != "none":
            config = replace(config, cold_fallback=args.cold_fallback)
        if args.method == "convex":
            plan, why = _convex_plan(replace(config, method="convex"), r, v, mass)
            if plan is None:
                if args.json:
                    print(json.dumps({"converged": False, "reason": why, "case": name, "method": "convex"}))
                print(f"deorbit: solve did not converge: {why}", file=sys.stderr)
                return 1
        else:
            with cold_fallback(cold_fallback_for(config)):
                plan = (plan_auto if is_auto(config.sequence) else plan_deorbit)(0.0, r, v, mass, config)
    except PlanError as exc:
        raise UsageError(str(exc)) from None
    out = plan.as_dict()
    out["case"] = name
    out["guidance_gravity"] = config.gravity    # the model the plan was solved with
    # arc start times from the input state (an indirect plan starts after its manual coast; a
    # convex plan's arcs are from the input state already, its first coast includes it)
    shift = 0.0 if args.method == "convex" else plan.manual_coast_s
    for a in out["arcs"]:
        a["start_s"] += shift
    if out["ei"]:
        out["ei"]["time_s"] += shift
    if args.json:
        print(json.dumps(_clean(out)))
    else:
        _print_summary(out)
    if not plan.converged:            # the plan is printed (it says why); the exit code says it too
        print(f"deorbit: solve did not converge: {plan.reason}", file=sys.stderr)
        return 1
    return 0


def _run_shuttle(args, config, r, v, mass, name):
    """`deorbit solve --mode shuttle`: the Shuttle-style targeting from the state (coast, burn, coast)."""
    g = ShuttleGuidance(config)
    first = g.update(0.0, r, v, mass)
    if g.first_plan is None:
        out = {"converged": False, "reason": first.reason, "case": name}
        if args.json:
            print(json.dumps(_clean(out)))
        print(f"deorbit: shuttle targeting failed: {first.reason}", file=sys.stderr)
        return 1
    out = g.first_plan.as_dict()
    out["case"] = name
    out["shuttle"] = None if g.first_target is None else g.first_target.as_dict()
    if args.json:
        print(json.dumps(_clean(out)))
    else:
        _print_summary(out)
    return 0


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, np.integer):
        return int(o)
    return o


def _print_summary(o):
    w = sys.stdout.write
    w(f"{o['case']}: {o['sequence']} to {o['targets']}: {'converged' if o['converged'] else 'NOT converged'}"
      f"{'' if o['converged'] else ' (' + o['reason'] + ')'}\n")
    w(f"  manual coast {o['manual_coast_s']:.1f} s\n")
    for a in o["arcs"]:
        w(f"  {a['kind']:5s} from {a['start_s']:10.2f} s for {a['duration_s']:9.2f} s\n")
    w(f"  burn {o['burn_time_s']:.2f} s, propellant {o['propellant_kg']:.1f} kg, dV {o['delta_v_mps']:.2f} m/s\n")
    e = o["ei"]
    if e:
        w(f"  EI at {e['time_s']:.1f} s: altitude {e['altitude_m'] / 1e3:.3f} km, speed {e['speed_mps']:.2f} m/s, "
          f"FPA {e['fpa_deg']:.4f} deg, range {e['range_angle_rad']:.4f} rad, crossrange {e['crossrange_km']:.1f} km\n")
    u = o.get("usability")
    if u:
        window = ("off" if u["ei_range_min_rad"] <= 0 and u["ei_range_max_rad"] >= 3.14159
                  else f"[{u['ei_range_min_rad']:g}, {u['ei_range_max_rad']:g}] rad")
        w(f"  usable EI: {'yes' if u['usable'] else 'NO'} (range {u['ei_range_rad']:.4f} rad, window {window}; "
          f"final coast {u['final_coast_s']:.0f} s, minimum {u['min_final_coast_s']:g} s; lowest altitude before EI "
          f"{u['min_altitude_before_ei_m'] / 1e3:.1f} km, floor {u['floor_altitude_m'] / 1e3:g} km)\n")
        for why in u["reasons"]:
            w(f"    - {why}\n")
    if o.get("note"):
        w(f"  note: {o['note']}\n")
    w(f"  {o['iterations']} iterations, {o['solve_time_ms']:.1f} ms\n")
    for c in o.get("candidates", []):
        w(f"  candidate {c['sequence']:5s}: " + (f"burn {c['burn_time_s']:8.2f} s, propellant {c['propellant_kg']:8.1f} kg"
          if c["converged"] else f"invalid ({c['reason']})")
          + ("" if c.get("usable", True) or not c["converged"] else f", not usable: {c.get('dropped', '')}") + "\n")
