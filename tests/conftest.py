"""Shared fixtures: the repository root on sys.path (for `validation`), logs out of home."""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("ROS_LOG_DIR", str(ROOT / ".ros_log"))

