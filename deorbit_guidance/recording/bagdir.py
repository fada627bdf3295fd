"""The rosbag2 bag directory: its files, ``metadata.yaml`` and the bag information record.

A bag is a directory ``DIR`` holding ``DIR_0.mcap`` and ``metadata.yaml``, as ``ros2 bag record
-s mcap`` writes it: MCAP profile ``ros2``, channels with message encoding ``cdr``, and at close
an MCAP metadata record ``rosbag2`` with the serialized bag information; ``metadata.yaml``
(version 9) holds the same information (and the run configuration as ``custom_data``).
Times are integers in nanoseconds.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional

import yaml
from mcap.opcode import Opcode
from mcap.writer import CompressionType

from .errors import BagError

MCAP_MAGIC = b"\x89MCAP0\r\n"
METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
RUN_CONFIG_RECORD = "deorbit_run_config"
ROSBAG2_RECORD = "rosbag2"
ROS_DISTRO = "jazzy"
LIBRARY = "deorbit_guidance.recording"     # MCAP header library name (with the version)


@dataclass
class Stats:
    """Message count and first/last log time of a bag."""
    start: Optional[int] = None
    end: Optional[int] = None
    count: int = 0

    def add(self, t: int):
        self.start = t if self.start is None else min(self.start, t)
        self.end = t if self.end is None else max(self.end, t)
        self.count += 1


def mcap_file_name(bag_dir: Path) -> str:
    """The one MCAP file of a bag directory, named after it (as rosbag2 names it)."""
    return f"{Path(bag_dir).name}_0.mcap"


def compression_type(name: str) -> CompressionType:
    try:
        return {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE, "": CompressionType.NONE}[name]
    except KeyError:
        raise BagError(f"unknown compression {name!r} (zstd, lz4 or none)") from None


def bag_information(files: List[str], topics, stats: Stats,
                    custom_data: Optional[Dict[str, str]] = None) -> dict:
    """rosbag2's bag information (metadata.yaml version 9); topics: (name, type, qos list,
    type hash, message count) tuples."""
    start = stats.start or 0
    duration = (stats.end - stats.start) if stats.count else 0
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(stats.count),
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": type_name, "serialization_format": "cdr",
                                "offered_qos_profiles": list(qos),
                                "type_description_hash": thash},
             "message_count": int(count)}
            for name, type_name, qos, thash, count in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": list(files),
        "files": [{"path": f, "starting_time": {"nanoseconds_since_epoch": int(start)},
                   "duration": {"nanoseconds": int(duration)},
                   "message_count": int(stats.count)} for f in files],
        "custom_data": None,
        "ros_distro": ROS_DISTRO,
    }


def rosbag2_record(info: dict) -> Dict[str, str]:
    """The ``rosbag2`` MCAP metadata record of a bag information dict, as rosbag2 writes it."""
    return {"serialized_metadata": yaml.safe_dump(info, default_flow_style=False,
                                                  sort_keys=False).strip(),
            "ros_distro": ROS_DISTRO}


def write_metadata_yaml(bag_dir: Path, info: dict, run_cfg: Optional[Dict[str, str]] = None):
    """metadata.yaml (atomically replaced), with the run configuration as custom_data."""
    info = dict(info)
    if run_cfg:
        info["custom_data"] = {str(k): str(v) for k, v in run_cfg.items()}
    text = yaml.safe_dump({"rosbag2_bagfile_information": info}, default_flow_style=False,
                          sort_keys=False)
    tmp = bag_dir / (METADATA_FILE + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, bag_dir / METADATA_FILE)


def mcap_files(bag_dir) -> List[Path]:
    """The MCAP files of a bag directory (from metadata.yaml if present); BagError if none."""
    bag_dir = Path(bag_dir)
    if not bag_dir.exists():
        raise BagError(f"bag directory {bag_dir} does not exist")
    if not bag_dir.is_dir():
        raise BagError(f"{bag_dir} is not a bag directory")
    meta = bag_dir / METADATA_FILE
    files: List[Path] = []
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            files = [bag_dir / p for p in info["relative_file_paths"]]
        except (yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f"{meta}: not a rosbag2 metadata file ({exc})") from None
        if info.get("storage_identifier") != "mcap":
            raise BagError(f"{bag_dir}: storage {info.get('storage_identifier')!r} is not mcap")
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f"{bag_dir}: files listed in metadata.yaml are missing: {missing}")
    else:
        files = sorted(bag_dir.glob("*.mcap"))
    if not files:
        raise BagError(f"{bag_dir} holds no .mcap file (not a bag directory)")
    return files


def check_magic(path: Path):
    """BagError unless the file starts with the MCAP magic."""
    with open(path, "rb") as f:
        if f.read(8) != MCAP_MAGIC:
            raise BagError(f"{path} is not an MCAP file")


def is_complete(path: Path) -> bool:
    """True if the MCAP file ends with a footer and the closing magic."""
    size = path.stat().st_size
    if size < 8 + 9 + 20 + 8:
        return False
    with open(path, "rb") as f:
        f.seek(size - 8 - 29)
        tail = f.read()
    return tail[-8:] == MCAP_MAGIC and tail[0] == Opcode.FOOTER
