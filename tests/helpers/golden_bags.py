"""The golden bags of bags/ as pytest parameters, the long ones marked slow.

circular-1-cbc (37,500 s) and elliptic-1-cbc (59,000 s) hold 150,000 and 236,000 messages: every
pass over them (reading, a report, a replay) takes 10-60 s, so their cases run in CI's full
suite (test-all), not in the quick subset (`-m "not slow"`: tests under ~10 s).
"""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

BAGS_DIR = Path(__file__).resolve().parents[2] / "bags"
LONG_BAG_MESSAGES = 50_000


def message_count(bag: Path) -> int:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return int(meta["message_count"])


def bag_params(bags, also_slow=()):
    """pytest.param per bag (id: its name), marked slow when long or named in `also_slow`."""
    return [pytest.param(b, id=b.name, marks=pytest.mark.slow)
            if b.name in also_slow or message_count(b) > LONG_BAG_MESSAGES else pytest.param(b, id=b.name)
            for b in bags]
