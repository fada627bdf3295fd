"""The run configuration stored in a bag (MCAP metadata record ``deorbit_run_config``).

Written right after the MCAP header so it survives a crash; strings only (other values as
JSON), with ``package_version``, ``git_revision`` and ``recorded_at_utc`` added.
"""
from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Dict, Optional


def git_revision(cwd: Path) -> str:
    """HEAD of the tree at `cwd`, '-dirty' with uncommitted changes to tracked files."""
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True,
                             text=True, timeout=5)
        if rev.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd,
                               capture_output=True, text=True, timeout=5)
        return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def short_revision(rev: str) -> str:
    """'<12 hex>' or '<12 hex>-dirty' of a git_revision (what a generated document names)."""
    return rev[:12] + ("-dirty" if rev.endswith("-dirty") else "")


def package_version() -> str:
    try:
        from importlib.metadata import PackageNotFoundError, version
        try:
            return version("deorbit_guidance")
        except PackageNotFoundError:
            return "unknown"
    except ImportError:  # pragma: no cover
        return "unknown"


def run_config(config: Optional[dict] = None) -> Dict[str, str]:
    """Run configuration as an MCAP metadata dict (strings only).

    Values that are not strings are stored as JSON. ``package_version`` and ``git_revision``
    (of this source tree; '-dirty' with uncommitted changes) are added unless given.
    """
    out: Dict[str, str] = {}
    for key, value in (config or {}).items():
        out[str(key)] = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    out.setdefault("package_version", package_version())
    out.setdefault("git_revision", git_revision(Path(__file__).resolve().parent))
    out.setdefault("recorded_at_utc", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    return out
