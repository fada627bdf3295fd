"""`deorbit bag info|check|repair DIR`: inspect a bag, check its time order (exit 1 when out of
order, as `mcap doctor --strict-message-order` would complain), or make one left by a killed
recorder readable."""
from __future__ import annotations

import json

from deorbit_guidance.errors import UsageError
from deorbit_guidance.recording.errors import BagError
from deorbit_guidance.recording.info import bag_info, format_info
from deorbit_guidance.recording.order import check_bag
from deorbit_guidance.recording.repair import repair


def _cmd_info(args):
    try:
        info = bag_info(args.dir)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True))
    else:
        print(format_info(info))
    return 0


def _cmd_check(args):
    try:
        reports = check_bag(args.dir)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    for r in reports:
        print(r.summary())
    return 0 if all(r.ok for r in reports) else 1


def _cmd_repair(args):
    try:
        result = repair(args.dir, keep_original=args.keep_original)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    print(result.summary())
    for topic, count in sorted(result.topics.items()):
        print(f"  {topic}: {count} messages")
    return 0


def register(subparsers):
    bag = subparsers.add_parser("bag", help="inspect or repair recorded bags")
    # same parser class as `deorbit` itself (argparse errors exit 2 with one line)
    bag_sub = bag.add_subparsers(dest="bag_command", required=True, parser_class=type(bag))
    info = bag_sub.add_parser("info", help="topics, counts, duration and metadata of a bag")
    info.add_argument("dir", help="bag directory")
    info.add_argument("--json", action="store_true", help="print as JSON")
    info.set_defaults(func=_cmd_info)
    chk = bag_sub.add_parser("check", help="log times in order across topics, chunks apart in "
                             "time, Statistics matching the messages (exit 1 if not)")
    chk.add_argument("dir", help="bag directory")
    chk.set_defaults(func=_cmd_check)
    rep = bag_sub.add_parser("repair", help="make a bag left by a killed recorder readable")
    rep.add_argument("dir", help="bag directory")
    rep.add_argument("--keep-original", action="store_true",
                     help="keep the unrepaired file as *.mcap.unrepaired")
    rep.set_defaults(func=_cmd_repair)
