"""Error types shared by every layer (no project imports: the bottom of the graph)."""
from __future__ import annotations

import importlib
from types import ModuleType


class UsageError(Exception):
    """Bad input from the user: the CLI prints it as one line and exits 2."""


class PlanError(ValueError):
    """Input that cannot be planned for (the message says why)."""


class MissingDependency(UsageError):
    """A third-party package a feature needs is not installed (a ROS/rosdep install without it, a
    hand-made venv): one line naming the feature and what to install, not a traceback deep in it."""


def require(module: str, feature: str, pip_names: str) -> ModuleType:
    """`module` imported, or MissingDependency: `feature` needs `pip_names` (what to pip-install;
    `pip install deorbit_guidance` brings them all, setup.py install_requires)."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependency(f"{feature} needs {module}, which is not installed ({exc}): "
                                f"pip install {pip_names} (the tested versions: requirements.txt)") from None
