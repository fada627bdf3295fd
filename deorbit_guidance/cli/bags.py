"""`deorbit bags list|regenerate`: the golden bags of bags/ (deorbit_guidance.recording.golden).

    deorbit bags list                          the named runs and their exact commands
    deorbit bags list --markdown [--write]     bags/README.md generated from the bags
    deorbit bags regenerate [--only NAME ...]  re-record them (real DDS runs), check each EI
                                               report, replay each new bag, then replace
                                               bags/NAME (exit 1 if a run failed)
"""
from __future__ import annotations

from pathlib import Path

from deorbit_guidance.errors import UsageError
from deorbit_guidance.recording.bags_readme import readme_markdown
from deorbit_guidance.recording.errors import ReplayError
from deorbit_guidance.recording.golden import GOLDEN_RUNS, default_bags_dir, regenerate, runs_by_name


def _cmd_list(args):
    if args.markdown:
        bags_dir = Path(args.dir) if args.dir else default_bags_dir(write=args.write)
        if not bags_dir.is_dir():
            raise UsageError(f"--dir {bags_dir}: no such directory")
        text = readme_markdown(bags_dir)
        if args.write:
            (bags_dir / "README.md").write_text(text, encoding="utf-8")
        else:
            print(text, end="")
        return 0
    if args.write:
        raise UsageError("--write needs --markdown")
    for r in GOLDEN_RUNS:
        print(f"{r.name:<22} {r.description}")
        print(f"{'':<22} {' '.join(r.command())}")
    return 0


def _cmd_regenerate(args):
    try:
        bags_dir = Path(args.dir) if args.dir else default_bags_dir(write=True)
        failed = regenerate(bags_dir, args.only, args.domain_id, args.timeout_s, args.retries)
    except ReplayError as exc:
        raise UsageError(str(exc)) from None
    (bags_dir / "README.md").write_text(readme_markdown(bags_dir), encoding="utf-8")
    print(f"[bags] wrote {bags_dir / 'README.md'}")
    return 1 if failed else 0


def register(subparsers):
    p = subparsers.add_parser("bags", help="golden bags: list or regenerate (real DDS runs)")
    sub = p.add_subparsers(dest="bags_command", required=True, parser_class=type(p))
    ls = sub.add_parser("list", help="the named golden runs and their commands")
    ls.add_argument("--markdown", action="store_true",
                    help="print bags/README.md generated from the bags (EI figures, revisions)")
    ls.add_argument("--write", action="store_true", help="with --markdown: write DIR/README.md")
    ls.add_argument("--dir", help="bags directory (default: bags/ of this source tree)")
    ls.set_defaults(func=_cmd_list)
    rg = sub.add_parser("regenerate", help="re-record golden bags with deorbit sim over DDS")
    rg.add_argument("--only", nargs="+", metavar="NAME",
                    help=f"only these runs ({', '.join(runs_by_name())})")
    rg.add_argument("--dir", help="bags directory (default: bags/ of this source tree)")
    rg.add_argument("--domain-id", type=int, help="base ROS_DOMAIN_ID (default: from the pid)")
    rg.add_argument("--timeout-s", type=float, default=900.0, help="wall limit of each run")
    rg.add_argument("--retries", type=int, default=2,
                    help="re-record a run whose recording was incomplete (default 2)")
    rg.set_defaults(func=_cmd_regenerate)
