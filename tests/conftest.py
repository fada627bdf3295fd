"""Shared fixtures: the repository root (for `validation`) and tests/helpers (the tests' own
modules, e.g. `domains`) on sys.path, logs out of home."""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "tests" / "helpers"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))
os.environ.setdefault("ROS_LOG_DIR", str(ROOT / ".ros_log"))

