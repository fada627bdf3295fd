"""Repair of a bag left by a killed recorder, and counting what such a bag holds.

``repair(dir)`` reads an unfinished MCAP up to its last complete record (a chunk that is cut off
or fails its CRC ends the scan), rewrites it with summary, indexes and footer, and regenerates
metadata.yaml; ``scan_counts(dir)`` counts the messages per topic in the complete records
(also while a bag is being written).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Dict, Iterator, List, Tuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import Writer

from .bagdir import (
    LIBRARY,
    MCAP_MAGIC,
    ROSBAG2_RECORD,
    RUN_CONFIG_RECORD,
    Stats,
    bag_information,
    check_magic,
    compression_type,
    is_complete,
    mcap_files,
    rosbag2_record,
    write_metadata_yaml,
)
from .errors import BagError
from .qos import parse_qos
from .runconfig import package_version


@dataclass
class _Scan:
    schemas: Dict[int, Schema] = field(default_factory=dict)
    channels: Dict[int, Channel] = field(default_factory=dict)
    metadata: List[Metadata] = field(default_factory=list)
    valid_bytes: int = 0
    complete: bool = False
    stop_reason: str = ""


def _iter_records(path: Path, scan: _Scan) -> Iterator[object]:
    """Records of an MCAP file in order (chunks broken up), stopping cleanly at the first
    incomplete or corrupt record. ``scan`` receives what is valid and why the scan stopped."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        if f.read(8) != MCAP_MAGIC:
            raise BagError(f"{path} is not an MCAP file")
        pos = 8
        scan.valid_bytes = pos
        while True:
            head = f.read(9)
            if len(head) < 9:
                scan.stop_reason = "end of file" if not head else "truncated record header"
                return
            opcode = head[0]
            length = int.from_bytes(head[1:], "little")
            if pos + 9 + length > size:
                scan.stop_reason = f"truncated record (opcode 0x{opcode:02x}) at byte {pos}"
                return
            body = f.read(length)
            try:
                records = _parse_record(opcode, body)
            except Exception as exc:  # corrupt record: stop here
                scan.stop_reason = f"corrupt record (opcode 0x{opcode:02x}) at byte {pos}: {exc}"
                return
            pos += 9 + length
            for rec in records:
                if isinstance(rec, (DataEnd, Footer)):
                    scan.valid_bytes = pos
                    scan.complete = True
                    scan.stop_reason = "data end"
                    return
                yield rec
            scan.valid_bytes = pos


def _parse_record(opcode: int, body: bytes) -> list:
    stream = ReadDataStream(BytesIO(body))
    if opcode == Opcode.CHUNK:
        return breakup_chunk(Chunk.read(stream), validate_crc=True)
    if opcode == Opcode.MESSAGE:
        return [Message.read(stream, len(body))]
    if opcode == Opcode.SCHEMA:
        return [Schema.read(stream)]
    if opcode == Opcode.CHANNEL:
        return [Channel.read(stream)]
    if opcode == Opcode.METADATA:
        return [Metadata.read(stream)]
    if opcode == Opcode.HEADER:
        return [Header.read(stream)]
    if opcode == Opcode.DATA_END:
        return [DataEnd.read(stream)]
    if opcode == Opcode.FOOTER:
        return [Footer.read(stream)]
    return []  # indexes, attachments, statistics: rebuilt by the writer


def complete_messages(bag_dir) -> Iterator[Tuple[str, "Message | None"]]:
    """(topic, None) for each channel and (topic, message) for each message in the complete
    records of a bag's MCAP files -- also while one is being written or after a crash (what
    `repair` would recover); nothing if there is no MCAP yet."""
    try:
        files = mcap_files(bag_dir)
    except BagError:
        return
    for path in files:
        scan = _Scan()
        try:
            for rec in _iter_records(path, scan):
                if isinstance(rec, Channel):
                    scan.channels[rec.id] = rec
                    yield rec.topic, None
                elif isinstance(rec, Message) and rec.channel_id in scan.channels:
                    yield scan.channels[rec.channel_id].topic, rec
        except BagError:
            continue


def scan_counts(bag_dir) -> Dict[str, int]:
    """Messages per topic in the complete records of a bag's MCAP (complete_messages);
    {} if there is no MCAP yet."""
    counts: Dict[str, int] = {}
    for topic, msg in complete_messages(bag_dir):
        counts[topic] = counts.get(topic, 0) + (msg is not None)
    return counts


@dataclass
class RepairResult:
    path: Path
    was_complete: bool
    messages: int
    topics: Dict[str, int]
    bytes_before: int
    bytes_dropped: int
    stop_reason: str

    def summary(self) -> str:
        if self.was_complete:
            return (f"{self.path}: already complete ({self.messages} messages); "
                    f"metadata.yaml regenerated")
        return (f"{self.path}: recovered {self.messages} messages on {len(self.topics)} topics; "
                f"dropped {self.bytes_dropped} trailing bytes ({self.stop_reason})")


def repair(bag_dir, *, compression: str = "zstd", keep_original: bool = False) -> RepairResult:
    """Makes an unfinished bag (recorder killed) readable again.

    Reads the MCAP up to its last complete record (a chunk that is cut off or fails its CRC ends
    the scan), rewrites it with summary, indexes and footer, and regenerates metadata.yaml. The
    run-configuration metadata and all complete chunks are kept. A bag that is already complete
    only gets its metadata.yaml regenerated. With keep_original the old file is kept beside the
    new one as ``*.mcap.unrepaired``.
    """
    bag_dir = Path(bag_dir)
    files = mcap_files(bag_dir)
    if len(files) != 1:
        raise BagError(f"{bag_dir}: repair handles one .mcap file, found {len(files)}")
    path = files[0]
    check_magic(path)
    size = path.stat().st_size
    complete = is_complete(path)

    if complete:
        info, run_cfg = _info_from_complete(path)
        write_metadata_yaml(bag_dir, info, run_cfg)
        return RepairResult(path, True, info["message_count"],
                            {t["topic_metadata"]["name"]: t["message_count"]
                             for t in info["topics_with_message_count"]}, size, 0, "complete")

    # pass 1: what is valid
    scan = _Scan()
    for rec in _iter_records(path, scan):
        if isinstance(rec, Schema):
            scan.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            scan.channels[rec.id] = rec
    # pass 2: rewrite
    tmp = path.with_name(path.name + ".repair-tmp")
    stats = Stats()
    counts: Dict[int, int] = {}
    run_cfg: Dict[str, str] = {}
    with open(tmp, "wb") as out:
        w = Writer(out, compression=compression_type(compression))
        w.start(profile="ros2", library=f"{LIBRARY}/{package_version()} (repair)")
        schema_map: Dict[int, int] = {}
        channel_map: Dict[int, int] = {}
        scan2 = _Scan()
        for rec in _iter_records(path, scan2):
            if isinstance(rec, Schema):
                if rec.id not in schema_map:
                    schema_map[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                if rec.id not in channel_map:
                    channel_map[rec.id] = w.register_channel(
                        rec.topic, rec.message_encoding, schema_map.get(rec.schema_id, 0),
                        dict(rec.metadata))
                    counts[rec.id] = 0
            elif isinstance(rec, Metadata):
                if rec.name == ROSBAG2_RECORD:
                    continue
                if rec.name == RUN_CONFIG_RECORD:
                    run_cfg = dict(rec.metadata)
                w.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Message):
                if rec.channel_id not in channel_map:
                    continue  # channel record lost: cannot be decoded
                w.add_message(channel_map[rec.channel_id], rec.log_time, rec.data,
                              rec.publish_time, rec.sequence)
                counts[rec.channel_id] += 1
                stats.add(rec.log_time)
        topics = []
        for cid, ch in scan.channels.items():
            if cid not in channel_map:
                continue
            schema = scan.schemas.get(ch.schema_id)
            qos = parse_qos(ch.metadata.get("offered_qos_profiles", ""))
            topics.append((ch.topic, schema.name if schema else "", qos,
                           ch.metadata.get("topic_type_hash", ""), counts[cid]))
        info = bag_information([path.name], topics, stats, run_cfg)
        w.add_metadata(ROSBAG2_RECORD, rosbag2_record(info))
        w.finish()
        out.flush()
        os.fsync(out.fileno())
    if keep_original:
        os.replace(path, path.with_name(path.name + ".unrepaired"))
    os.replace(tmp, path)
    write_metadata_yaml(bag_dir, info, run_cfg)
    return RepairResult(path, False, stats.count,
                        {t[0]: t[4] for t in topics}, size, size - scan.valid_bytes,
                        scan.stop_reason)


def _info_from_complete(path: Path) -> Tuple[dict, Dict[str, str]]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise BagError(f"{path}: MCAP has no summary statistics")
        run_cfg: Dict[str, str] = {}
        for md in reader.iter_metadata():
            if md.name == RUN_CONFIG_RECORD:
                run_cfg = dict(md.metadata)
    st = summary.statistics
    stats = Stats(st.message_start_time if st.message_count else None,
                   st.message_end_time if st.message_count else None, st.message_count)
    topics = []
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        topics.append((ch.topic, schema.name if schema else "",
                       parse_qos(ch.metadata.get("offered_qos_profiles", "")),
                       ch.metadata.get("topic_type_hash", ""),
                       st.channel_message_counts.get(cid, 0)))
    return bag_information([path.name], topics, stats), run_cfg
