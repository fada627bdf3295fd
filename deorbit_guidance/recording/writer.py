"""The bag writer: one rosbag2 bag directory (MCAP storage), written without ROS.

- MCAP profile ``ros2``; one schema per message type (``schemas.message_definition``);
  channels with message encoding ``cdr`` and metadata ``offered_qos_profiles`` (``qos``) and
  ``topic_type_hash``.
- Chunked, zstd (default) or lz4 compressed, with message indexes, summary and statistics.
- MCAP metadata records: the run configuration (``deorbit_run_config``, a dict of strings, written
  right after the header so it survives a crash) and, at close, ``rosbag2`` with the serialized
  bag information, as rosbag2 writes it; ``metadata.yaml`` (version 9) written at close.

Crash safety: a chunk is closed and handed to the OS when it is ``flush_interval_s`` (0.5 s) old,
holds ``max_chunk_messages`` messages or ``chunk_size`` bytes; a SIGKILL therefore loses only the
open chunk (the last <= 0.5 s plus the caller's tick period); ``repair.repair(dir)`` makes such a
bag readable. (Data handed to the OS survives a killed process; after a power loss only what the
OS had synced survives: call ``BagWriter.fsync()`` where that matters.)

Times are integers in nanoseconds. ``log_time`` is the receive time (rosbag2 semantics); the caller
chooses the clock (the recorder uses the middleware receive timestamp, system time).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional

from mcap.writer import Writer

from .bagdir import (
    LIBRARY,
    ROSBAG2_RECORD,
    RUN_CONFIG_RECORD,
    Stats,
    bag_information,
    compression_type,
    mcap_file_name,
    rosbag2_record,
    write_metadata_yaml,
)
from .errors import BagError
from .qos import qos_profile, qos_yaml
from .runconfig import package_version
from .schemas import full_type, message_definition, type_description_hash


@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    qos: List[dict]
    type_hash: str
    count: int = 0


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
                              compression=compression_type(compression))
        self._writer.start(profile="ros2",
                           library=f"{LIBRARY}/{package_version()}")
        self._schemas: Dict[str, int] = {}
        self._topics: Dict[str, _Topic] = {}
        self._stats = Stats()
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
        self.info = bag_information([self.file_name], topics, self._stats)
        self.add_metadata(ROSBAG2_RECORD, rosbag2_record(self.info))
        self._writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        self._closed = True
        write_metadata_yaml(self.bag_dir, self.info, self.run_config)
        return self.info

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
