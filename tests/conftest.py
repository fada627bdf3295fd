"""Shared fixtures: the repository root on sys.path (for `validation`), logs out of home."""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("ROS_LOG_DIR", str(ROOT / ".ros_log"))


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long runs (full fuzzing, DDS fault scenarios); "
                                       "skipped unless selected with -m slow")


def pytest_collection_modifyitems(config, items):
    import pytest
    if "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow: run with -m slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
