"""Reading recorded bags back as rclpy messages (for replay and analysis).

    for topic, log_time_ns, msg in read_bag("runs/circular-15"):
        ...

Topics are as recorded (fully qualified, e.g. ``/deorbit/vehicle_state``); ``log_time_ns`` is
the receive time (sim time for a bag recorded with ``--use-sim-time``, as `deorbit sim` records,
else system time, ns since the epoch); messages are instances of the generated
Python classes (``deorbit_msgs.msg.VehicleState`` ...), deserialized with
``rclpy.serialization.deserialize_message`` (no ROS context needed). Messages come in log-time
order. An unfinished bag (recorder killed) must be repaired first (``deorbit bag repair``).
"""
from __future__ import annotations

import importlib
from pathlib import Path
from typing import Dict, Iterable, Iterator, NamedTuple, Optional

from mcap.exceptions import McapError
from mcap.reader import make_reader

from .bagdir import check_magic, is_complete, mcap_files
from .errors import BagError
from .schemas import split_type


class BagMessage(NamedTuple):
    topic: str
    log_time_ns: int
    message: object


def message_class(type_name: str):
    """'pkg/msg/Type' -> the generated Python class (imported from pkg.msg)."""
    pkg, ns, name = split_type(type_name)
    try:
        module = importlib.import_module(f"{pkg}.{ns}")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise BagError(f"message type {type_name} is not installed (no {pkg}.{ns}.{name})") \
            from None


def read_metadata(bag_dir) -> Dict[str, Dict[str, str]]:
    """The MCAP metadata records of a bag: {record name: {key: value}}."""
    out: Dict[str, Dict[str, str]] = {}
    for path in mcap_files(bag_dir):
        with open(path, "rb") as f:
            for md in make_reader(f).iter_metadata():
                out[md.name] = dict(md.metadata)
    return out


def _complete_files(bag_dir):
    files = mcap_files(bag_dir)
    for path in files:
        check_magic(path)
        if not is_complete(Path(path)):
            raise BagError(f"{path} is unfinished (no summary/footer): run 'deorbit bag repair "
                           f"{Path(bag_dir)}'")
    return files


def bag_topics(bag_dir) -> Dict[str, str]:
    """{topic as recorded: message type} of a bag, from its MCAP summary.

    Raises BagError for a missing, invalid or unfinished bag."""
    out: Dict[str, str] = {}
    for path in _complete_files(bag_dir):
        with open(path, "rb") as f:
            try:
                summary = make_reader(f).get_summary()
            except McapError as exc:
                raise BagError(f"{path}: cannot read MCAP ({exc})") from None
        if summary is None:
            raise BagError(f"{path}: MCAP has no summary")
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            out.setdefault(ch.topic, schema.name if schema else "")
    return out


def read_bag(bag_dir, topics: Optional[Iterable[str]] = None) -> Iterator[BagMessage]:
    """Yields (topic, log_time_ns, message) of a bag directory in log-time order.

    ``topics``: only these topics (names as recorded, e.g. '/deorbit/vehicle_state').
    Raises BagError for a missing, invalid or unfinished bag and for uninstalled types.
    """
    from rclpy.serialization import deserialize_message

    wanted = None if topics is None else {str(t) for t in topics}
    classes: Dict[int, object] = {}
    for path in _complete_files(bag_dir):
        with open(path, "rb") as f:
            reader = make_reader(f)
            try:
                for schema, channel, msg in reader.iter_messages(topics=wanted,
                                                                 log_time_order=True):
                    if channel.message_encoding != "cdr":
                        raise BagError(f"{channel.topic}: message encoding "
                                       f"{channel.message_encoding!r} is not cdr")
                    cls = classes.get(channel.id)
                    if cls is None:
                        if schema is None:
                            raise BagError(f"{channel.topic}: no schema (message type unknown)")
                        cls = classes[channel.id] = message_class(schema.name)
                    yield BagMessage(channel.topic, msg.log_time,
                                     deserialize_message(msg.data, cls))
            except McapError as exc:
                raise BagError(f"{path}: cannot read MCAP ({exc})") from None
