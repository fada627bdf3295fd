"""Option parsing shared by sub-commands."""
from __future__ import annotations

import math

from deorbit_guidance.errors import UsageError


def parse_floats(text, n, opt):
    """n finite comma-separated numbers from an option value, or UsageError."""
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise UsageError(f"{opt} needs {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(x) for x in vals):
        raise UsageError(f"{opt} needs {n} finite comma-separated numbers, got {text!r}")
    return vals
