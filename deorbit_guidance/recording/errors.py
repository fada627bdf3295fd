"""Errors of the recording layer: each is one clear line; the CLI turns them into exit 2.

They do not derive from the CLI's UsageError: recording/ knows nothing of the command line.
"""
from __future__ import annotations


class BagError(Exception):
    """A bag directory that cannot be opened, written or repaired (one clear line)."""


class ReplayError(Exception):
    """The bag (or the replay input) cannot be used: exit 2, one line."""


class ReportError(Exception):
    """Bad bag or output directory (exit 2)."""
