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
chooses the clock (the recorder: the sim time of its /clock with ``use_sim_time``, else the
middleware receive timestamp, system time).

Order (what ``mcap doctor --strict-message-order`` and ``order.check_file`` ask): messages are
written to the file in non-decreasing log_time across all channels. ``write`` puts a message in a
reorder buffer (a heap by log_time, then arrival); a message leaves it once the newest log_time
seen (or the caller's ``tick(log_now_ns=...)``) is more than ``reorder_window_ns`` past it, and
everything leaves at ``flush_pending`` / ``close``. Memory is bounded by the window times the
message rate. A message later than the window (its log_time before one already written) is
written with the last written log_time (counted in ``late_messages``), so the order always
holds; chunks then never overlap in time, and the Statistics record (kept by ``mcap.Writer``
from the messages written) matches them. The buffer holds at most one window of messages, so
a SIGKILL loses that too (repair cannot recover it).
"""
from __future__ import annotations

import heapq
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Tuple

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


# heap entry: (log_time, arrival, topic, data, publish_time, sequence)
_Pending = Tuple[int, int, str, bytes, int, int]
DEFAULT_REORDER_WINDOW_NS = 100_000_000    # 0.1 s of log time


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
                 max_chunk_messages: int = 1000, chunk_size: int = 256 * 1024,
                 reorder_window_ns: int = DEFAULT_REORDER_WINDOW_NS):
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
        self.reorder_window_ns = max(0, int(reorder_window_ns))
        self._pending: List[_Pending] = []
        self._arrivals = 0
        self._newest: Optional[int] = None       # newest log_time handed to write()
        self._last_written: Optional[int] = None  # log_time of the last message in the file
        self.late_messages = 0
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

    @property
    def pending(self) -> int:
        """Messages in the reorder buffer (not yet in the file)."""
        return len(self._pending)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None, sequence: int = 0):
        """Queues one message; it reaches the file in log_time order (see the module doc)."""
        if self._closed:
            raise BagError("bag is closed")
        if topic not in self._topics:
            raise BagError(f"topic {topic} was not added to the bag")
        log_time_ns = int(log_time_ns)
        pub = int(publish_time_ns if publish_time_ns is not None else log_time_ns)
        heapq.heappush(self._pending, (log_time_ns, self._arrivals, topic, bytes(data), pub,
                                       int(sequence) & 0xFFFFFFFF))
        self._arrivals += 1
        if self._newest is None or log_time_ns > self._newest:
            self._newest = log_time_ns
        self._release(self._newest - self.reorder_window_ns)
        self.tick()

    def _release(self, until_ns: Optional[int]):
        """Writes the buffered messages with log_time <= until_ns (all with None)."""
        while self._pending and (until_ns is None or self._pending[0][0] <= until_ns):
            log_time, _, topic, data, pub, seq = heapq.heappop(self._pending)
            if self._last_written is not None and log_time < self._last_written:
                log_time = self._last_written
                self.late_messages += 1
            self._emit(self._topics[topic], data, log_time, pub, seq)

    def _emit(self, t: _Topic, data: bytes, log_time_ns: int, publish_time_ns: int,
              sequence: int):
        self._writer.add_message(channel_id=t.channel_id, log_time=log_time_ns, data=data,
                                 publish_time=publish_time_ns, sequence=sequence)
        self._last_written = log_time_ns
        t.count += 1
        self._stats.add(log_time_ns)
        if self._open_chunk_since is None:
            self._open_chunk_since = time.monotonic()
        self._open_chunk_messages += 1
        if self._open_chunk_messages >= self.max_chunk_messages:
            self._close_chunk()

    def flush_pending(self):
        """Writes every buffered message (the end of a recording, or before a cut)."""
        self._release(None)

    def add_metadata(self, name: str, data: Dict[str, str]):
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def tick(self, now: Optional[float] = None, log_now_ns: Optional[int] = None):
        """Call periodically: releases buffered messages older than the window before
        log_now_ns (the caller's clock, when it has one), and closes the open chunk if it is
        older than flush_interval_s (monotonic seconds)."""
        if log_now_ns is not None and not self._closed:
            self._release(int(log_now_ns) - self.reorder_window_ns)
        if self._open_chunk_since is None:
            return
        now = time.monotonic() if now is None else now
        if now - self._open_chunk_since >= self.flush_interval_s:
            self._close_chunk()

    def _close_chunk(self):
        self._writer.flush()
        self._open_chunk_since = None
        self._open_chunk_messages = 0

    def flush(self):
        """Writes the reorder buffer, closes the open chunk and hands everything to the OS
        (a cut: a message queued later with an earlier log_time is late)."""
        if self._closed:
            return
        self.flush_pending()
        self._close_chunk()

    def fsync(self):
        self.flush()
        os.fsync(self._stream.fileno())

    # -- close
    def close(self) -> dict:
        """Writes summary, footer and metadata.yaml; returns the bag information dict."""
        if self._closed:
            return self.info
        self.flush_pending()
        topics = [(t.name, t.type, t.qos, t.type_hash, t.count) for t in self._topics.values()]
        # the embedded copy (the `rosbag2` record) equals metadata.yaml, custom_data included
        self.info = bag_information([self.file_name], topics, self._stats, self.run_config)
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
