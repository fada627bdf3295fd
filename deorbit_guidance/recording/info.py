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
    out = {"path": str(bag_dir), "files": [], "topics": {}, "message_count": 0, "chunks_verified": 0,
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
        out["chunks_verified"] += verify_chunks(path)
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


def verify_chunks(path) -> int:
    """Read every record of an MCAP file, decompressing each chunk and checking the chunk and
    data-section CRCs; the number of chunks. Raises BagError naming the first bad one (a
    summary alone does not show a corrupted chunk)."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader, breakup_chunk
    n = 0
    try:
        with open(path, "rb") as f:
            for rec in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
                if isinstance(rec, Chunk):
                    n += 1
                    breakup_chunk(rec, validate_crc=True)
    except Exception as exc:       # noqa: BLE001 - zstd/lz4/CRC/record errors all mean a bad chunk
        raise BagError(f"{path}: corrupted data after {n} good chunk(s) "
                       f"({type(exc).__name__}: {' '.join(str(exc).split())})") from None
    return n


def format_info(info: dict) -> str:
    """The text of `deorbit bag info` for a bag_info dict."""
    lines = [f"bag:       {info['path']}",
             f"files:     {', '.join(info['files'])} ({info['size_bytes']} bytes)",
             f"messages:  {info['message_count']}",
             f"chunks:    {info.get('chunks_verified', 0)} (CRCs and decompression verified)",
             f"duration:  {info['duration_s']:.3f} s"]
    if info["start_ns"] is not None and info["start_ns"] < 10**9 * 86400 * 365:
        lines.append(f"start:     {info['start_ns'] / 1e9:.3f} s (sim time)")
    elif info["start_ns"] is not None:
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
