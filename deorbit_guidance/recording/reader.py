"""Reading recorded bags back as rclpy messages (for replay and analysis).

    for topic, log_time_ns, msg in read_bag("runs/circular-15"):
        ...

Topics are as recorded (fully qualified, e.g. ``/deorbit/vehicle_state``); ``log_time_ns`` is
the receive time (sim time for a bag recorded with ``--use-sim-time``, as `deorbit sim` records,
else system time, ns since the epoch); messages are instances of the generated
Python classes (``deorbit_msgs.msg.VehicleState`` ...), deserialized with
``rclpy.serialization.deserialize_message`` (no ROS context needed). A channel recorded under
another definition of its type than the installed one (a bag older than a message's new
fields) is decoded with the bag's own schema instead and copied onto the installed class:
fields the bag lacks keep their defaults, fields the installed type lacks are dropped. Messages
come in log-time order. An unfinished bag (recorder killed) must be repaired first
(``deorbit bag repair``).
"""
from __future__ import annotations

import importlib
from pathlib import Path
from typing import Callable, Dict, Iterable, Iterator, NamedTuple, Optional

from mcap.exceptions import McapError
from mcap.reader import make_reader

from .bagdir import check_magic, is_complete, mcap_files
from .errors import BagError
from .schemas import message_definition, split_type

_MISSING = object()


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


def _copy_onto(cls, src):
    """An instance of the installed class `cls` with the fields of `src` (a message decoded
    from a bag's own schema) that `cls` has; nested messages and sequences of them recurse."""
    out = cls()
    for name, kind in cls.get_fields_and_field_types().items():
        val = getattr(src, name, _MISSING)
        if val is _MISSING:
            continue                                   # a field newer than the bag: its default
        inner = kind[len("sequence<"):-1] if kind.startswith("sequence<") else kind
        inner = inner.split(",")[0]
        if "/" in inner:                               # a message type (pkg/Type)
            pkg, typ = inner.split("/")
            sub = message_class(f"{pkg}/msg/{typ}")
            val = [_copy_onto(sub, v) for v in val] if inner != kind else _copy_onto(sub, val)
        elif isinstance(val, (list, tuple)) and kind.startswith(("sequence<", "double[", "float[")):
            val = list(val)
        setattr(out, name, val)
    return out


def _decoder(schema, cls):
    """bytes -> an instance of `cls` for one channel: rclpy's deserializer when the bag's
    definition is the installed one, else the bag's own schema (mcap_ros2) copied onto `cls`."""
    from rclpy.serialization import deserialize_message

    encoding, installed = message_definition(schema.name)
    if schema.encoding != "ros2msg" or (encoding == "ros2msg" and schema.data.decode() == installed):
        return lambda data: deserialize_message(data, cls)
    from mcap_ros2.decoder import DecoderFactory
    decode = DecoderFactory().decoder_for("cdr", schema)
    if decode is None:
        raise BagError(f"{schema.name}: the bag's schema cannot be decoded")
    return lambda data: _copy_onto(cls, decode(data))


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
    wanted = None if topics is None else {str(t) for t in topics}
    decoders: Dict[int, Callable] = {}
    for path in _complete_files(bag_dir):
        with open(path, "rb") as f:
            reader = make_reader(f)
            try:
                for schema, channel, msg in reader.iter_messages(topics=wanted,
                                                                 log_time_order=True):
                    if channel.message_encoding != "cdr":
                        raise BagError(f"{channel.topic}: message encoding "
                                       f"{channel.message_encoding!r} is not cdr")
                    decode = decoders.get(channel.id)
                    if decode is None:
                        if schema is None:
                            raise BagError(f"{channel.topic}: no schema (message type unknown)")
                        decode = decoders[channel.id] = _decoder(schema, message_class(schema.name))
                    yield BagMessage(channel.topic, msg.log_time, decode(msg.data))
            except McapError as exc:
                raise BagError(f"{path}: cannot read MCAP ({exc})") from None
