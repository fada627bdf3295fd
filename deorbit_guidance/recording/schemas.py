"""Message definitions and type hashes as rosbag2 stores them, read from installed interfaces.

One schema per message type with encoding ``ros2msg`` holding the FULL definition text: the
type's own ``.msg`` text, then for each dependency (depth first, each once) a line of 80 ``=``,
a line ``MSG: pkg/Type`` and that type's ``.msg`` text -- rosbag2's
``LocalMessageDefinitionSource`` format. Definitions come from the installed interface files
(``<prefix>/share/<pkg>/msg/<Type>.msg`` under ``sys.prefix`` and ``AMENT_PREFIX_PATH``); the
channel's ``topic_type_hash`` (RIHS01) from the interface ``.json``.
"""
from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path
from typing import List, Optional, Tuple

from .errors import BagError

DELIMITER = "=" * 80
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}
# first token of a line: a field or constant type (comment lines start with '#')
_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


def share_dirs() -> List[Path]:
    """Install prefixes' share dirs searched for interface files: AMENT_PREFIX_PATH (a sourced
    workspace overlays the venv, as its Python modules do), then sys.prefix."""
    out: List[Path] = []
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) + [sys.prefix]
    for prefix in prefixes:
        if not prefix:
            continue
        p = Path(prefix) / "share"
        if p.is_dir() and p not in out:
            out.append(p)
    return out


def split_type(type_name: str) -> Tuple[str, str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> (pkg, 'msg', Type)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise BagError(f"message type name not understood: {type_name!r}")


def full_type(type_name: str) -> str:
    """'pkg/Type' -> 'pkg/msg/Type' (as topics and rosbag2 name them)."""
    pkg, ns, name = split_type(type_name)
    return f"{pkg}/{ns}/{name}"


def interface_file(type_name: str, ext: str) -> Optional[Path]:
    pkg, ns, name = split_type(type_name)
    for share in share_dirs():
        f = share / pkg / ns / f"{name}.{ext}"
        if f.is_file():
            return f
    return None


def _msg_dependencies(text: str, package: str) -> List[str]:
    deps = set()
    for m in _FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        if t == "Header":  # ROS 1 shorthand, still accepted by rosidl for std_msgs/Header
            t = "std_msgs/Header"
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


def message_definition(type_name: str) -> Tuple[str, str]:
    """Full definition of a message type as rosbag2 stores it: (schema encoding, text).

    ``ros2msg`` from the .msg files when they are installed, else ``ros2idl`` from the .idl
    files, else ("", "") (the bag can still be written; readers then need the type themselves).
    """
    if interface_file(type_name, "msg") is not None:
        seen = set()

        def text_of(name: str, depth: int) -> str:
            if depth <= 0:
                raise BagError(f"message definition of {type_name} nests too deeply")
            f = interface_file(name, "msg")
            if f is None:
                raise BagError(f"no .msg definition installed for {name} (needed by {type_name})")
            text = f.read_text(encoding="utf-8")
            pkg = split_type(name)[0]
            out = text
            for dep in _msg_dependencies(text, pkg):
                if dep not in seen:
                    seen.add(dep)
                    out += "\n" + DELIMITER + "\nMSG: " + dep + "\n" + text_of(dep, depth - 1)
            return out

        return "ros2msg", text_of(type_name, 50)
    if interface_file(type_name, "idl") is not None:
        seen = set()
        parts = []

        def add_idl(name: str):
            f = interface_file(name, "idl")
            if f is None:
                raise BagError(f"no .idl definition installed for {name} (needed by {type_name})")
            text = f.read_text(encoding="utf-8")
            parts.append(DELIMITER + "\nIDL: " + full_type(name) + "\n" + text)
            for dep in sorted(set(re.findall(r'#include\s+["<]([a-zA-Z0-9_/]+)\.idl[">]', text))):
                if dep not in seen:
                    seen.add(dep)
                    add_idl(dep)

        seen.add(full_type(type_name))
        add_idl(type_name)
        return "ros2idl", "\n".join(parts)
    return "", ""


def type_description_hash(type_name: str) -> str:
    """RIHS01 hash of a type from its installed type-description .json ('' if not found)."""
    f = interface_file(type_name, "json")
    if f is None:
        return ""
    try:
        data = json.loads(f.read_text(encoding="utf-8"))
        want = full_type(type_name)
        for item in data.get("type_hashes", []):
            if item.get("type_name") == want:
                return str(item.get("hash_string", ""))
    except (OSError, ValueError):
        pass
    return ""
