"""The argument parser class of every `deorbit` (sub-)command: errors exit 2 with one line."""
from __future__ import annotations

import argparse


class Parser(argparse.ArgumentParser):
    """argparse with `deorbit: error: ...` and exit code 2 for bad options."""

    def error(self, message):
        self.exit(2, f"deorbit: error: {message}\n")
