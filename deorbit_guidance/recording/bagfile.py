"""rosbag2-compatible bag directories (MCAP storage), written and repaired without ROS.

A bag is a directory ``DIR`` holding ``DIR_0.mcap`` and ``metadata.yaml``, as ``ros2 bag record
-s mcap`` writes it:

- MCAP profile ``ros2``; one schema per message type with encoding ``ros2msg`` holding the FULL
  definition text: the type's own ``.msg`` text, then for each dependency (depth first, each once)
  a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's ``.msg`` text -- rosbag2's
  ``LocalMessageDefinitionSource`` format. Definitions come from the installed interface files
  (``<prefix>/share/<pkg>/msg/<Type>.msg`` under ``sys.prefix`` and ``AMENT_PREFIX_PATH``).
- Channels with message encoding ``cdr`` and metadata ``offered_qos_profiles`` (a YAML list, the
  version 9 form with policy names) and ``topic_type_hash`` (RIHS01, from the interface ``.json``).
- Chunked, zstd (default) or lz4 compressed, with message indexes, summary and statistics.
- MCAP metadata records: the run configuration (``deorbit_run_config``, a dict of strings, written
  right after the header so it survives a crash) and, at close, ``rosbag2`` with the serialized
  bag information, as rosbag2 writes it.
- ``metadata.yaml`` (version 9) written at close.

Crash safety: a chunk is closed and handed to the OS when it is ``flush_interval_s`` (0.5 s) old,
holds ``max_chunk_messages`` messages or ``chunk_size`` bytes; a SIGKILL therefore loses only the
open chunk (the last <= 0.5 s plus the caller's tick period). ``repair(dir)`` reads an unfinished
MCAP up to its last complete record, rewrites it with summary and footer, and regenerates
metadata.yaml. (Data handed to the OS survives a killed process; after a power loss only what the
OS had synced survives: call ``BagWriter.fsync()`` where that matters.)

Times are integers in nanoseconds. ``log_time`` is the receive time (rosbag2 semantics); the caller
chooses the clock (the recorder uses the middleware receive timestamp, system time).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

MCAP_MAGIC = b"\x89MCAP0\r\n"
METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
RUN_CONFIG_RECORD = "deorbit_run_config"
ROSBAG2_RECORD = "rosbag2"
ROS_DISTRO = "jazzy"
DELIMITER = "=" * 80

# rmw infinite duration, as rosbag2 writes it for Fast DDS
_INFINITE_TIME = {"sec": 9223372036854775807, "nsec": 4294967295}
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}
# first token of a line: a field or constant type (comment lines start with '#')
_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


class BagError(Exception):
    """A bag directory that cannot be opened, written or repaired (one clear line)."""


# --------------------------------------------------------------------------------------------
# interface definitions

def share_dirs() -> List[Path]:
    """Install prefixes' share dirs searched for interface files: sys.prefix, AMENT_PREFIX_PATH."""
    out: List[Path] = []
    prefixes = [sys.prefix] + os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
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


# --------------------------------------------------------------------------------------------
# QoS as rosbag2 stores it

def qos_profile(history="keep_last", depth=10, reliability="reliable", durability="volatile",
                liveliness="automatic", deadline=None, lifespan=None, lease=None,
                avoid_ros_namespace_conventions=False) -> dict:
    """One offered QoS profile, in rosbag2 metadata version 9 form (policy names, sec/nsec)."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(deadline or _INFINITE_TIME),
        "lifespan": dict(lifespan or _INFINITE_TIME),
        "liveliness": liveliness,
        "liveliness_lease_duration": dict(lease or _INFINITE_TIME),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: List[dict]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (YAML list, block style)."""
    if not profiles:
        return ""
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def _parse_qos(text: str) -> List[dict]:
    if not text:
        return []
    try:
        val = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    return val if isinstance(val, list) else []


# --------------------------------------------------------------------------------------------
# run configuration

def _git_revision(cwd: Path) -> str:
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True,
                             text=True, timeout=5)
        if rev.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd,
                               capture_output=True, text=True, timeout=5)
        return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def package_version() -> str:
    try:
        from importlib.metadata import PackageNotFoundError, version
        try:
            return version("deorbit_guidance")
        except PackageNotFoundError:
            return "unknown"
    except ImportError:  # pragma: no cover
        return "unknown"


def run_config(config: Optional[dict] = None) -> Dict[str, str]:
    """Run configuration as an MCAP metadata dict (strings only).

    Values that are not strings are stored as JSON. ``package_version`` and ``git_revision``
    (of this source tree; '-dirty' with uncommitted changes) are added unless given.
    """
    out: Dict[str, str] = {}
    for key, value in (config or {}).items():
        out[str(key)] = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    out.setdefault("package_version", package_version())
    out.setdefault("git_revision", _git_revision(Path(__file__).resolve().parent))
    out.setdefault("recorded_at_utc", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    return out


# --------------------------------------------------------------------------------------------
# writer

@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    qos: List[dict]
    type_hash: str
    count: int = 0


@dataclass
class _Stats:
    start: Optional[int] = None
    end: Optional[int] = None
    count: int = 0

    def add(self, t: int):
        self.start = t if self.start is None else min(self.start, t)
        self.end = t if self.end is None else max(self.end, t)
        self.count += 1


def mcap_file_name(bag_dir: Path) -> str:
    return f"{Path(bag_dir).name}_0.mcap"


def _compression(name: str) -> CompressionType:
    try:
        return {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE, "": CompressionType.NONE}[name]
    except KeyError:
        raise BagError(f"unknown compression {name!r} (zstd, lz4 or none)") from None


class BagWriter:
    """Writes one rosbag2 bag directory (MCAP storage). Not thread-safe.

    >>> w = BagWriter("out/run1", run_config={"case": "circular-15"})
    >>> w.add_topic("/deorbit/vehicle_state", "deorbit_msgs/msg/VehicleState")
    >>> w.write("/deorbit/vehicle_state", cdr_bytes, log_time_ns)
    >>> w.tick()      # call periodically: closes a chunk older than flush_interval_s
    >>> w.close()     # summary, footer, metadata.yaml
    """

    def __init__(self, bag_dir, *, run_config: Optional[Dict[str, str]] = None,
                 compression: str = "zstd", flush_interval_s: float = 0.5,
                 max_chunk_messages: int = 1000, chunk_size: int = 256 * 1024):
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists() and (not self.bag_dir.is_dir() or any(self.bag_dir.iterdir())):
            raise BagError(f"bag directory {self.bag_dir} already exists and is not empty")
        try:
            self.bag_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BagError(f"cannot create bag directory {self.bag_dir}: {exc.strerror}") from None
        self.file_name = mcap_file_name(self.bag_dir)
        self.path = self.bag_dir / self.file_name
        self.compression = compression
        self.flush_interval_s = float(flush_interval_s)
        self.max_chunk_messages = int(max_chunk_messages)
        self._stream = open(self.path, "wb")
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=_compression(compression))
        self._writer.start(profile="ros2",
                           library=f"deorbit_guidance.recording/{package_version()}")
        self._schemas: Dict[str, int] = {}
        self._topics: Dict[str, _Topic] = {}
        self._stats = _Stats()
        self._open_chunk_since: Optional[float] = None
        self._open_chunk_messages = 0
        self._closed = False
        self.run_config = dict(run_config) if run_config else {}
        if self.run_config:
            self.add_metadata(RUN_CONFIG_RECORD, self.run_config)
        self._stream.flush()

    # -- topics and data
    @property
    def topics(self) -> Dict[str, _Topic]:
        return self._topics

    @property
    def message_count(self) -> int:
        return self._stats.count

    def add_topic(self, name: str, type_name: str, qos_profiles: Optional[List[dict]] = None,
                  type_hash: Optional[str] = None) -> int:
        """Registers a topic (once); returns its channel id."""
        if name in self._topics:
            t = self._topics[name]
            if t.type != full_type(type_name):
                raise BagError(f"topic {name} already recorded as {t.type}, not {type_name}")
            return t.channel_id
        type_name = full_type(type_name)
        if type_name not in self._schemas:
            encoding, text = message_definition(type_name)
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=encoding, data=text.encode("utf-8"))
        qos = list(qos_profiles) if qos_profiles is not None else [qos_profile()]
        thash = type_description_hash(type_name) if type_hash is None else type_hash
        meta = {"offered_qos_profiles": qos_yaml(qos)}
        if thash:
            meta["topic_type_hash"] = thash
        cid = self._writer.register_channel(topic=name, message_encoding="cdr",
                                            schema_id=self._schemas[type_name], metadata=meta)
        self._topics[name] = _Topic(name, type_name, cid, qos, thash)
        return cid

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None, sequence: int = 0):
        if self._closed:
            raise BagError("bag is closed")
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f"topic {topic} was not added to the bag")
        log_time_ns = int(log_time_ns)
        self._writer.add_message(channel_id=t.channel_id, log_time=log_time_ns, data=bytes(data),
                                 publish_time=int(publish_time_ns if publish_time_ns is not None
                                                  else log_time_ns),
                                 sequence=int(sequence) & 0xFFFFFFFF)
        t.count += 1
        self._stats.add(log_time_ns)
        if self._open_chunk_since is None:
            self._open_chunk_since = time.monotonic()
        self._open_chunk_messages += 1
        if self._open_chunk_messages >= self.max_chunk_messages:
            self.flush()
        else:
            self.tick()

    def add_metadata(self, name: str, data: Dict[str, str]):
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def tick(self, now: Optional[float] = None):
        """Closes the open chunk if it is older than flush_interval_s (call periodically)."""
        if self._open_chunk_since is None:
            return
        now = time.monotonic() if now is None else now
        if now - self._open_chunk_since >= self.flush_interval_s:
            self.flush()

    def flush(self):
        """Closes the open chunk and hands everything written so far to the OS."""
        if self._closed:
            return
        self._writer.flush()
        self._open_chunk_since = None
        self._open_chunk_messages = 0

    def fsync(self):
        self.flush()
        os.fsync(self._stream.fileno())

    # -- close
    def close(self) -> dict:
        """Writes summary, footer and metadata.yaml; returns the bag information dict."""
        if self._closed:
            return self.info
        topics = [(t.name, t.type, t.qos, t.type_hash, t.count) for t in self._topics.values()]
        self.info = _bag_information([self.file_name], topics, self._stats)
        self.add_metadata(ROSBAG2_RECORD, {
            "serialized_metadata": yaml.safe_dump(self.info, default_flow_style=False,
                                                  sort_keys=False).strip(),
            "ros_distro": ROS_DISTRO})
        self._writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        self._closed = True
        _write_metadata_yaml(self.bag_dir, self.info, self.run_config)
        return self.info

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _bag_information(files: List[str], topics, stats: _Stats,
                     custom_data: Optional[Dict[str, str]] = None) -> dict:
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


def _write_metadata_yaml(bag_dir: Path, info: dict, run_cfg: Optional[Dict[str, str]] = None):
    info = dict(info)
    if run_cfg:
        info["custom_data"] = {str(k): str(v) for k, v in run_cfg.items()}
    text = yaml.safe_dump({"rosbag2_bagfile_information": info}, default_flow_style=False,
                          sort_keys=False)
    tmp = bag_dir / (METADATA_FILE + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, bag_dir / METADATA_FILE)


# --------------------------------------------------------------------------------------------
# reading, info and repair

def _mcap_files(bag_dir) -> List[Path]:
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


def _check_magic(path: Path):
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


def scan_counts(bag_dir) -> Dict[str, int]:
    """Messages per topic in the complete records of a bag's MCAP -- also while it is being
    written or after a crash (what `repair` would recover). {} if there is no MCAP yet."""
    try:
        files = _mcap_files(bag_dir)
    except BagError:
        return {}
    counts: Dict[str, int] = {}
    for path in files:
        scan = _Scan()
        try:
            for rec in _iter_records(path, scan):
                if isinstance(rec, Channel):
                    scan.channels[rec.id] = rec
                    counts.setdefault(rec.topic, 0)
                elif isinstance(rec, Message) and rec.channel_id in scan.channels:
                    counts[scan.channels[rec.channel_id].topic] += 1
        except BagError:
            continue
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
    files = _mcap_files(bag_dir)
    if len(files) != 1:
        raise BagError(f"{bag_dir}: repair handles one .mcap file, found {len(files)}")
    path = files[0]
    _check_magic(path)
    size = path.stat().st_size
    complete = is_complete(path)

    if complete:
        info, run_cfg = _info_from_complete(path)
        _write_metadata_yaml(bag_dir, info, run_cfg)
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
    stats = _Stats()
    counts: Dict[int, int] = {}
    run_cfg: Dict[str, str] = {}
    with open(tmp, "wb") as out:
        w = Writer(out, compression=_compression(compression))
        w.start(profile="ros2", library=f"deorbit_guidance.recording/{package_version()} (repair)")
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
            qos = _parse_qos(ch.metadata.get("offered_qos_profiles", ""))
            topics.append((ch.topic, schema.name if schema else "", qos,
                           ch.metadata.get("topic_type_hash", ""), counts[cid]))
        info = _bag_information([path.name], topics, stats)
        w.add_metadata(ROSBAG2_RECORD, {
            "serialized_metadata": yaml.safe_dump(info, default_flow_style=False,
                                                  sort_keys=False).strip(),
            "ros_distro": ROS_DISTRO})
        w.finish()
        out.flush()
        os.fsync(out.fileno())
    if keep_original:
        os.replace(path, path.with_name(path.name + ".unrepaired"))
    os.replace(tmp, path)
    _write_metadata_yaml(bag_dir, info, run_cfg)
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
    stats = _Stats(st.message_start_time if st.message_count else None,
                   st.message_end_time if st.message_count else None, st.message_count)
    topics = []
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        topics.append((ch.topic, schema.name if schema else "",
                       _parse_qos(ch.metadata.get("offered_qos_profiles", "")),
                       ch.metadata.get("topic_type_hash", ""),
                       st.channel_message_counts.get(cid, 0)))
    return _bag_information([path.name], topics, stats), run_cfg


def bag_info(bag_dir) -> dict:
    """Summary of a bag directory: topics, counts, times and MCAP metadata records.

    Raises BagError for a missing / invalid directory and for an unfinished bag (repair it).
    """
    bag_dir = Path(bag_dir)
    out = {"path": str(bag_dir), "files": [], "topics": {}, "message_count": 0,
           "start_ns": None, "end_ns": None, "metadata": {}, "size_bytes": 0}
    for path in _mcap_files(bag_dir):
        _check_magic(path)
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
