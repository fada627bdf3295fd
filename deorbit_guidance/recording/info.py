"""What a bag holds: topics, counts, times and MCAP metadata records (``deorbit bag info``)."""
from __future__ import annotations

import time
import zlib
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader

from .bagdir import ROSBAG2_RECORD, check_magic, is_complete, mcap_files
from .errors import BagError


def bag_info(bag_dir) -> dict:
    """Summary of a bag directory: topics, counts, times and MCAP metadata records.

    Raises BagError for a missing / invalid directory and for an unfinished bag (repair it).
    """
    bag_dir = Path(bag_dir)
    out = {"path": str(bag_dir), "files": [], "topics": {}, "message_count": 0,
           "start_ns": None, "end_ns": None, "metadata": {}, "size_bytes": 0}
    for path in mcap_files(bag_dir):
        check_magic(path)
        if not is_complete(path):
            raise BagError(f"{path} is unfinished (no summary/footer): run 'deorbit bag repair "
                           f"{bag_dir}'")
        try:
            with open(path, "rb") as f:
                reader = make_reader(f)
                header = reader.get_header()
                summary = reader.get_summary()
                metadata = {md.name: dict(md.metadata) for md in reader.iter_metadata()}
        except (McapError, ValueError, OSError, zlib.error) as exc:
            raise BagError(f"{path}: cannot read MCAP ({exc})") from None
        if header.profile != "ros2":
            raise BagError(f"{path}: MCAP profile {header.profile!r} is not ros2")
        if summary is None or summary.statistics is None:
            raise BagError(f"{path}: MCAP has no summary statistics")
        st = summary.statistics
        out["files"].append(path.name)
        out["size_bytes"] += path.stat().st_size
        out["message_count"] += st.message_count
        if st.message_count:
            s, e = st.message_start_time, st.message_end_time
            out["start_ns"] = s if out["start_ns"] is None else min(out["start_ns"], s)
            out["end_ns"] = e if out["end_ns"] is None else max(out["end_ns"], e)
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            t = out["topics"].setdefault(ch.topic, {"type": schema.name if schema else "",
                                                    "count": 0})
            t["count"] += st.channel_message_counts.get(cid, 0)
        metadata.pop(ROSBAG2_RECORD, None)
        out["metadata"].update(metadata)
    out["duration_s"] = ((out["end_ns"] - out["start_ns"]) / 1e9
                         if out["start_ns"] is not None else 0.0)
    return out


def format_info(info: dict) -> str:
    """The text of `deorbit bag info` for a bag_info dict."""
    lines = [f"bag:       {info['path']}",
             f"files:     {', '.join(info['files'])} ({info['size_bytes']} bytes)",
             f"messages:  {info['message_count']}",
             f"duration:  {info['duration_s']:.3f} s"]
    if info["start_ns"] is not None:
        lines.append("start:     %s.%09d UTC" % (
            time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(info["start_ns"] // 10**9)),
            info["start_ns"] % 10**9))
    lines.append("topics:")
    for name, t in sorted(info["topics"].items()):
        lines.append(f"  {name}  [{t['type']}]  {t['count']} messages")
    for rec, data in sorted(info["metadata"].items()):
        lines.append(f"metadata {rec}:")
        for k, v in data.items():
            lines.append(f"  {k}: {v}")
    return "\n".join(lines)
