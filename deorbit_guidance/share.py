"""The package's share files (config/, launch/, bags/), wherever the package was installed.

Looked up in order: the ament index (`get_package_share_directory`: a colcon workspace, plain or
symlink install, or a ROS install), the source checkout this module lives in (an editable install:
scripts/dev.sh), then <sys.prefix>/share/deorbit_guidance (a plain `pip install .`).
"""
import sys
from pathlib import Path
from typing import List

PACKAGE = "deorbit_guidance"


def source_checkout() -> Path | None:
    """The source tree this module was imported from (None when installed)."""
    root = Path(__file__).resolve().parents[1]
    return root if (root / "package.xml").is_file() and (root / "config").is_dir() else None


def share_dirs() -> List[Path]:
    """Candidate share directories, first match wins."""
    out: List[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        out.append(Path(get_package_share_directory(PACKAGE)))
    except (ImportError, LookupError, OSError, ValueError):
        pass   # no ament index (AMENT_PREFIX_PATH unset) or the package is not in it
    src = source_checkout()
    if src is not None:
        out.append(src)
    out.append(Path(sys.prefix) / "share" / PACKAGE)
    return out


def share_path(*parts: str) -> Path:
    """<share>/<parts> in the first share directory that has it; the last candidate otherwise
    (so an error message names a path)."""
    dirs = share_dirs()
    for d in dirs:
        p = d.joinpath(*parts)
        if p.exists():
            return p
    return dirs[-1].joinpath(*parts)
