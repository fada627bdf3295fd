"""Which test files need ROS at import time, and whether they say so (the `ros` marker).

Read with `ast`, nothing imported: a module-level import of a ROS package (by name pattern,
ROS_PATTERNS) or a module-level `pytest.importorskip` of one means the file cannot even be
collected without the ROS wheels; such a file must set `pytestmark` to include
`pytest.mark.ros`, and then `-m "not ros"` does not collect it at all (conftest.py)."""
from __future__ import annotations

import ast
from fnmatch import fnmatch
from pathlib import Path

# ROS 2 packages by name: the client library and its C layers, every message package, the
# launch system, the interface generators; plus the two message-less ones the project uses.
ROS_PATTERNS = ("rclpy", "rcl*", "*_msgs", "*_interfaces", "launch*", "rosidl*", "rosbag2*", "ament_index_python")


def is_ros(module: str) -> bool:
    """A ROS 2 package (the top-level name of an import matches ROS_PATTERNS)."""
    top = module.split(".")[0]
    return any(fnmatch(top, p) for p in ROS_PATTERNS)


def _top_level(tree: ast.Module):
    """Module-level statements, the bodies of module-level if/try/with blocks included."""
    stack = list(tree.body)
    while stack:
        node = stack.pop(0)
        yield node
        if isinstance(node, ast.If | ast.Try | ast.With | ast.ExceptHandler):
            inner = [n for f in ("body", "orelse", "finalbody", "handlers") for n in getattr(node, f, [])]
            stack[0:0] = inner


def module_level_ros(tree: ast.Module) -> list[str]:
    """ROS packages the module imports (or importorskips) when it is imported."""
    out = []
    for node in _top_level(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names if is_ros(a.name)]
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module and is_ros(node.module):
            out.append(node.module)
        for call in ast.walk(node) if isinstance(node, ast.Assign | ast.Expr) else ():
            if (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
                    and call.func.attr == "importorskip" and call.args
                    and isinstance(call.args[0], ast.Constant) and is_ros(str(call.args[0].value))):
                out.append(str(call.args[0].value))
    return out


def marked_ros(tree: ast.Module) -> bool:
    """`pytestmark` at module level names pytest.mark.ros (alone or in a list)."""
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "pytestmark"
                                                for t in node.targets):
            return any(isinstance(n, ast.Attribute) and n.attr == "ros" for n in ast.walk(node.value))
    return False


def needs_ros(path: Path) -> bool:
    """The test file cannot be imported without ROS."""
    return bool(module_level_ros(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))))
