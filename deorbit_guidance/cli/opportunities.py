"""`deorbit opportunities`: the passes over the landing site within a horizon, each with its
estimate, and the order in which guidance.opportunity would fly them (docs/opportunities.md)."""
from __future__ import annotations

import json
import math
import sys

from deorbit_guidance.config import ConfigError
from deorbit_guidance.errors import PlanError, UsageError
from deorbit_guidance.interfaces import require_state
from deorbit_guidance.planning.opportunities import list_opportunities, ranked
from deorbit_guidance.planning.outer_loop import reachable_site

from .solve import _clean, add_common_options, config_from_args, state_from_args


def register(sub):
    p = sub.add_parser("opportunities", help="list the deorbit opportunities (passes over the site) in a horizon")
    add_common_options(p)
    p.add_argument("--horizon-h", type=float, default=24.0, help="hours ahead (default 24, at most 168)")
    p.set_defaults(func=run)


def run(args):
    config = config_from_args(args)
    r, v, mass, name = state_from_args(args, config)
    if not (math.isfinite(args.horizon_h) and 0 < args.horizon_h <= 168):
        raise UsageError(f"--horizon-h must be in (0, 168], got {args.horizon_h:g}")
    try:
        r, v = require_state(r, v, mass, config)
        reachable_site(0.0, r, v, config)
        opps = list_opportunities(0.0, r, v, mass, config, args.horizon_h * 3600.0)
    except (PlanError, ConfigError) as exc:
        raise UsageError(str(exc)) from None
    policy = config.opportunity_policy
    order = [o.index for o in ranked(opps, policy)] if policy.kind != "thesis" else []
    if args.json:
        print(json.dumps(_clean({"case": name, "policy": policy.text, "horizon_s": args.horizon_h * 3600.0,
                                 "chosen": order[0] if order else None, "order": order,
                                 "opportunities": [o.as_dict() for o in opps]})))
    else:
        _print_table(name, policy.text, args.horizon_h, opps, order)
    if not any(o.usable for o in opps):
        print(f"deorbit: no usable opportunity within {args.horizon_h:g} h", file=sys.stderr)
        return 1
    return 0


def _print_table(name, policy, horizon_h, opps, order):
    w = sys.stdout.write
    w(f"{name}: {len(opps)} opportunities within {horizon_h:g} h (policy {policy}"
      + (f": flies #{order[0]}" if order else "") + ")\n")
    w("   #  pt   ignition s   burn-start window s     EI time s   Θ_EI rad  crossrange km  burn s  "
      "propellant kg  usable\n")
    for o in opps:
        mark = "*" if order and o.index == order[0] else " "
        lo, hi = o.burn_start_window_s
        w(f"{mark}{o.index:3d}  {o.point:2d}  {o.ignition_s:11.0f}  {lo:10.0f} - {hi:10.0f}  {o.ei_time_s:12.0f}"
          f"  {o.range_angle_rad:9.3f}  {o.crossrange_km:13.0f}  {o.burn_time_s:6.1f}  {o.propellant_kg:13.0f}  "
          + ("yes" if o.usable else f"no: {o.reason}")
          + (f" (estimated final coast {o.final_coast_s:.0f} s, below the minimum: the estimate is optimistic)"
             if o.usable and o.final_coast_short else "") + "\n")
