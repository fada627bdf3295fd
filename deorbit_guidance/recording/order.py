"""The time order of an MCAP file, as Foxglove's ``mcap doctor --strict-message-order`` asks it.

    check_file(path) -> OrderReport     one .mcap file
    check_bag(bag_dir) -> [OrderReport]  every file of a bag directory

One sequential read of the whole file (every chunk decompressed), no index trusted:

- messages: log_time non-decreasing in file order, across all channels (the count of messages
  earlier than one already written, and the largest step back);
- chunks: each chunk's [message_start_time, message_end_time] is what its messages span, and
  starts at or after the previous chunk ends (chunks do not overlap in time); the summary's chunk
  indexes name the same chunks (offsets, times), in file order;
- Statistics: present, and its message count, per-channel counts, first and last log time and
  chunk count equal what the full read found.

Why: readers (Foxglove, ``ros2 bag play``) take log_time as the timeline; messages out of order
or overlapping chunks make them seek and merge, or play out of order.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

from mcap.exceptions import McapError
from mcap.records import Chunk, ChunkIndex, Message, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk

from .bagdir import mcap_files
from .errors import BagError


@dataclass
class OrderReport:
    """What one file's read found; ``problems`` empty means in order."""
    path: str
    messages: int = 0
    chunks: int = 0
    out_of_order: int = 0            # messages earlier than one already in the file
    max_step_back_ns: int = 0
    overlapping_chunks: int = 0
    problems: List[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def summary(self) -> str:
        head = f"{self.path}: {self.messages} messages in {self.chunks} chunks"
        return head + (": in order" if self.ok else ": " + "; ".join(self.problems))


def _fmt_s(ns: int) -> str:
    return f"{ns / 1e9:.6f} s"


def check_file(path) -> OrderReport:
    """Reads one MCAP file start to end; BagError if it cannot be read (see the module doc)."""
    path = Path(path)
    rep = OrderReport(str(path))
    counts: Counter = Counter()
    first: Optional[int] = None
    newest: Optional[int] = None
    chunks: List[tuple] = []             # (start, end) as the chunk records say
    indexes: List[ChunkIndex] = []
    stats: Optional[Statistics] = None

    def on_message(m: Message):
        nonlocal first, newest
        rep.messages += 1
        counts[m.channel_id] += 1
        first = m.log_time if first is None else min(first, m.log_time)
        if newest is not None and m.log_time < newest:
            rep.out_of_order += 1
            rep.max_step_back_ns = max(rep.max_step_back_ns, newest - m.log_time)
        newest = m.log_time if newest is None else max(newest, m.log_time)

    try:
        with open(path, "rb") as f:
            reader = StreamReader(f, emit_chunks=True)
            for record in reader.records:
                if isinstance(record, Chunk):
                    times = []
                    for inner in breakup_chunk(record):
                        if isinstance(inner, Message):
                            on_message(inner)
                            times.append(inner.log_time)
                    chunks.append((record.message_start_time, record.message_end_time))
                    if times and (min(times), max(times)) != (record.message_start_time,
                                                               record.message_end_time):
                        rep.problems.append(
                            f"chunk {len(chunks)} says {_fmt_s(record.message_start_time)}.."
                            f"{_fmt_s(record.message_end_time)}, its messages span "
                            f"{_fmt_s(min(times))}..{_fmt_s(max(times))}")
                elif isinstance(record, Message):
                    on_message(record)
                elif isinstance(record, ChunkIndex):
                    indexes.append(record)
                elif isinstance(record, Statistics):
                    stats = record
    except (McapError, OSError, EOFError, ValueError) as exc:
        raise BagError(f"{path}: cannot read MCAP ({type(exc).__name__}: {exc})") from None
    rep.chunks = len(chunks)

    if rep.out_of_order:
        rep.problems.append(f"{rep.out_of_order} messages have a log_time earlier than one "
                            f"already written (largest step back {_fmt_s(rep.max_step_back_ns)})")
    for i in range(1, len(chunks)):
        if chunks[i][0] < chunks[i - 1][1]:
            rep.overlapping_chunks += 1
    if rep.overlapping_chunks:
        rep.problems.append(f"{rep.overlapping_chunks} chunks start before the previous one ends")

    idx = [(c.message_start_time, c.message_end_time) for c in indexes]
    offsets = [c.chunk_start_offset for c in indexes]
    if idx != chunks:
        rep.problems.append(f"the summary's {len(indexes)} chunk indexes do not match the "
                            f"{len(chunks)} chunks of the file (times or order)")
    elif offsets != sorted(offsets):
        rep.problems.append("the chunk indexes are not in file order")

    if stats is None:
        rep.problems.append("no Statistics record")
        return rep
    want: Dict[str, object] = {
        "message_count": rep.messages, "chunk_count": rep.chunks,
        "channel_message_counts": dict(counts),
        "message_start_time": first if first is not None else 0,
        "message_end_time": newest if newest is not None else 0}
    got: Dict[str, object] = {
        "message_count": stats.message_count, "chunk_count": stats.chunk_count,
        "channel_message_counts": {k: v for k, v in stats.channel_message_counts.items() if v},
        "message_start_time": stats.message_start_time,
        "message_end_time": stats.message_end_time}
    for key, value in want.items():
        if got[key] != value:
            rep.problems.append(f"Statistics {key} is {got[key]}, the file holds {value}")
    return rep


def check_bag(bag_dir) -> List[OrderReport]:
    """check_file for every MCAP file of a bag directory."""
    return [check_file(p) for p in mcap_files(bag_dir)]
