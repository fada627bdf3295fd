"""Error types shared by every layer (no project imports: the bottom of the graph)."""
from __future__ import annotations


class UsageError(Exception):
    """Bad input from the user: the CLI prints it as one line and exits 2."""


class PlanError(ValueError):
    """Input that cannot be planned for (the message says why)."""
