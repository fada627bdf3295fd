"""The plant's own error for a parameter it cannot use (its nodes log it and exit 2)."""
from __future__ import annotations


class ParameterError(ValueError):
    """A sim/nav node parameter that is out of its choices or range (the message says which)."""
