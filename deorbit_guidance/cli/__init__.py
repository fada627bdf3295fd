"""`deorbit` command line: one module per sub-command, each exposing `register(subparsers)`.

`main(argv)` is the console entry point (`deorbit = deorbit_guidance.cli:main`); bad input
exits 2 with one clear line, never a traceback. The modules here are thin: they parse
options, call the ROS-free core, recording/ or the nodes, and map their errors to
`deorbit_guidance.errors.UsageError`.
"""
from .main import build_parser, main

__all__ = ["build_parser", "main"]
