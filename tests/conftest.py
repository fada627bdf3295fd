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



def pytest_ignore_collect(collection_path, config):
    """`-m` that deselects `ros` does not even import a file marked `ros` at module level (it may
    import rclpy at its top: without the ROS wheels it could not be collected). Which files need
    the marker is checked by test_architecture.py (tests/helpers/ros_imports.py)."""
    expr = config.getoption("markexpr", "")
    if not expr or collection_path.suffix != ".py" or not collection_path.name.startswith("test_"):
        return None
    from itertools import product

    from _pytest.mark.expression import Expression
    compiled = Expression.compile(expr)
    others = sorted({line.split(":")[0].strip() for line in config.getini("markers")} - {"ros"})
    for values in product((False, True), repeat=len(others)):    # a ros test with any other markers
        marks = dict(zip(others, values, strict=True), ros=True)
        if compiled.evaluate(lambda name, marks=marks, **kw: marks.get(name, False)):
            return None      # some ros test would be selected: collect as usual
    import ast

    from ros_imports import marked_ros
    return True if marked_ros(ast.parse(collection_path.read_text(encoding="utf-8"))) else None
