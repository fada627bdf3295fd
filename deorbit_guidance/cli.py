"""`deorbit` command line: one sub-command per module (solve, sim, record, bag, replay, ...).

Each module that offers a sub-command exposes `register(subparsers)`; bad input exits 2
with one clear line, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .errors import UsageError

# module path -> provides register(subparsers); modules that do not exist yet are skipped
_COMMAND_MODULES = [
    "deorbit_guidance.solve_cli",
    "deorbit_guidance.launcher",
    "deorbit_guidance.recording.cli",
    "deorbit_guidance.recording.replay",
    "deorbit_guidance.recording.report",
    "deorbit_guidance.recording.golden",
    "deorbit_guidance.baselines.cli",
    "deorbit_guidance.validate_cli",
    "deorbit_guidance.compare_cli",
]




class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f"deorbit: error: {message}\n")


def build_parser():
    parser = _Parser(prog="deorbit", description="Autonomous optimal deorbit guidance")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in _COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name or (exc.name and name.startswith(exc.name)):
                continue
            raise
        mod.register(sub)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"deorbit: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:            # e.g. piped into `head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    # run through the package module so exception classes are the same objects
    from deorbit_guidance.cli import main as _main
    sys.exit(_main())
