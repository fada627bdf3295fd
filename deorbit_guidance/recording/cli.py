"""`deorbit record` and `deorbit bag info|repair`.

    deorbit record --bag DIR [--topics T ...] [--all] [--clock] [--stop-on-ei]
                   [--duration-s N] [--metadata-json JSON_OR_FILE]
    deorbit bag info DIR
    deorbit bag repair DIR [--keep-original]

Bad bag directories and arguments exit 2 with one line (UsageError).
"""
from __future__ import annotations

import json

from .bagfile import BagError


def _usage_error(exc: Exception):
    from deorbit_guidance.cli import UsageError
    return UsageError(str(exc))


def _cmd_record(args):
    from .recorder_node import run_from_args
    try:
        run_from_args(args)
    except BagError as exc:
        raise _usage_error(exc) from None
    return 0


def _cmd_info(args):
    from .bagfile import bag_info, format_info
    try:
        info = bag_info(args.dir)
    except BagError as exc:
        raise _usage_error(exc) from None
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True))
    else:
        print(format_info(info))
    return 0


def _cmd_repair(args):
    from .bagfile import repair
    try:
        result = repair(args.dir, keep_original=args.keep_original)
    except BagError as exc:
        raise _usage_error(exc) from None
    print(result.summary())
    for topic, count in sorted(result.topics.items()):
        print(f"  {topic}: {count} messages")
    return 0


def register(subparsers):
    from .recorder_node import add_arguments

    rec = subparsers.add_parser("record", help="record deorbit topics into an MCAP bag",
                                description="Record topics of a running system into a "
                                "rosbag2-compatible MCAP bag directory (Ctrl-C to stop).")
    add_arguments(rec)
    rec.set_defaults(func=_cmd_record)

    bag = subparsers.add_parser("bag", help="inspect or repair recorded bags")
    # same parser class as `deorbit` itself (argparse errors exit 2 with one line)
    bag_sub = bag.add_subparsers(dest="bag_command", required=True, parser_class=type(bag))
    info = bag_sub.add_parser("info", help="topics, counts, duration and metadata of a bag")
    info.add_argument("dir", help="bag directory")
    info.add_argument("--json", action="store_true", help="print as JSON")
    info.set_defaults(func=_cmd_info)
    rep = bag_sub.add_parser("repair", help="make a bag left by a killed recorder readable")
    rep.add_argument("dir", help="bag directory")
    rep.add_argument("--keep-original", action="store_true",
                     help="keep the unrepaired file as *.mcap.unrepaired")
    rep.set_defaults(func=_cmd_repair)
