"""`deorbit report BAG --out DIR`: plots and a Markdown summary of a recorded run
(deorbit_guidance.recording.report)."""
from __future__ import annotations

from deorbit_guidance.errors import UsageError
from deorbit_guidance.recording.errors import ReportError
from deorbit_guidance.recording.report import make_report


def _cmd_report(args):
    try:
        paths = make_report(args.bag, args.out)
    except ReportError as exc:
        raise UsageError(str(exc)) from None
    for p in paths.values():
        print(p)
    return 0


def register(subparsers):
    p = subparsers.add_parser("report", help="plots and a Markdown summary of a recorded run",
                              description="Headless PNG plots (altitude, thrust angle, ground "
                              "track, EI vs targeting functions) and summary.md from a bag.")
    p.add_argument("bag", help="bag directory")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=_cmd_report)
