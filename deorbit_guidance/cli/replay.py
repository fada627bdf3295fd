"""`deorbit replay BAG`: replay a recorded bag against the current guidance (regression check).

A thin layer over deorbit_guidance.recording.replay (see its module doc for what is compared).
Exit codes: 0 all within tolerance, 1 regression (a diff table on stdout, or the JSON with
"ok": false), 2 bad input: missing/unfinished bag (run `deorbit bag repair`), wrong message
types, no run configuration, bad --set / tolerances.
"""
from __future__ import annotations

import json

from deorbit_guidance.errors import UsageError
from deorbit_guidance.recording.errors import ReplayError
from deorbit_guidance.recording.formatting import format_table
from deorbit_guidance.recording.loading import parse_overrides
from deorbit_guidance.recording.replay import MODES, replay
from deorbit_guidance.recording.tolerances import load_tolerances


def _cmd_replay(args):
    try:
        tol = load_tolerances(args.tolerances, args.tol)
        overrides = parse_overrides(args.set)
        res = replay(args.bag, overrides, tol, mode=args.mode, separate=args.separate,
                     until_s=args.until_s)
    except ReplayError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(res.as_dict(), indent=2, allow_nan=False))
    else:
        print(format_table(res))
    return 0 if res.ok else 1


def register(subparsers):
    p = subparsers.add_parser(
        "replay", help="replay a recorded bag against the current guidance (regression check)",
        description="Replay a bag recorded by 'deorbit sim --bag': open loop (recorded states "
        "-> fresh Guidance, commands compared) and closed loop (re-fly from the first state, "
        "EI report compared). Exit 0 ok, 1 regression, 2 bad bag or input.")
    p.add_argument("bag", help="bag directory")
    p.add_argument("--mode", choices=MODES, default="both",
                   help="open (commands), closed (EI report) or both (default)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                   help="override a guidance parameter (repeatable), e.g. "
                   "targets.gamma_offset_deg=-4.50")
    p.add_argument("--tolerances", metavar="FILE.yaml",
                   help="tolerances: a YAML mapping of name: value (see --help of the module)")
    p.add_argument("--tol", action="append", metavar="NAME=VALUE", default=[],
                   help="one tolerance, e.g. ei.fpa_deg=1e-3 (repeatable; wins over the file)")
    p.add_argument("--until-s", type=float, metavar="T",
                   help="with --mode open: compare only the commands for states at t <= T")
    p.add_argument("--separate", action="store_true",
                   help="always run the open loop as its own pass (no shared pass)")
    p.add_argument("--json", action="store_true",
                   help="print every quantity with recorded and replayed values and the verdict")
    p.set_defaults(func=_cmd_replay)
