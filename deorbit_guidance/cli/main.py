"""The `deorbit` parser, built from the sub-command modules, and the entry point `main`.

Each module in COMMAND_MODULES exposes `register(subparsers)`; they are imported when the parser
is built (so `python -m deorbit_guidance.cli.record`, the recorder process, imports only what
it needs).
"""
from __future__ import annotations

import importlib
import sys

from deorbit_guidance.errors import UsageError

from .parser import Parser

# in the order of `deorbit --help`
COMMAND_MODULES = (
    "deorbit_guidance.cli.solve",
    "deorbit_guidance.cli.opportunities",
    "deorbit_guidance.cli.sim",
    "deorbit_guidance.cli.record",
    "deorbit_guidance.cli.bag",
    "deorbit_guidance.cli.replay",
    "deorbit_guidance.cli.report",
    "deorbit_guidance.cli.bags",
    "deorbit_guidance.cli.impulsive",
    "deorbit_guidance.cli.validate",
    "deorbit_guidance.cli.compare",
    "deorbit_guidance.cli.bench",
    "deorbit_guidance.cli.montecarlo",
)


def build_parser() -> Parser:
    parser = Parser(prog="deorbit", description="Autonomous optimal deorbit guidance")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv=None) -> int:
    """Run one sub-command: bad input (UsageError, a file that cannot be read as it should or
    an output that cannot be written) is one line on stderr and exit 2, never a traceback."""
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
    except UnicodeError as exc:        # a binary or non-UTF-8 input file
        print(f"deorbit: error: an input file is not UTF-8 text ({exc.__class__.__name__}: "
              f"{' '.join(str(exc).split())})", file=sys.stderr)
        return 2
    except OSError as exc:             # unreadable input, unwritable output
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"deorbit: error: cannot use{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
