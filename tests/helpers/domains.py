"""ROS_DOMAIN_IDs for the DDS tests: one block of ids per pytest-xdist worker (no rclpy here).

Every test that starts DDS participants takes its domain from `domain_id(offset)`, so two
tests that run at the same time on different xdist workers never share a domain.
"""
from __future__ import annotations

import os


def xdist_worker() -> tuple[int, int]:
    """(this pytest-xdist worker's index, the number of workers); (0, 1) without xdist."""
    name = os.environ.get("PYTEST_XDIST_WORKER", "")          # "gw0", "gw1", ...
    count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
    index = int(name[2:]) if name.startswith("gw") and name[2:].isdigit() else 0
    return index, max(1, count)


def domain_id(offset: int = 0) -> int:
    """A ROS_DOMAIN_ID in 1..100 for this test process; `offset` tells apart the domains one
    test module uses. Under pytest-xdist each worker draws from its own block of 100 // n
    ids, so tests running at the same time on different workers never share a domain (within
    a worker the tests run one after another)."""
    index, count = xdist_worker()
    size = 100 // count
    return 1 + index * size + (os.getpid() + 37 * offset) % size
