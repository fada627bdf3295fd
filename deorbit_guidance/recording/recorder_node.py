"""Recorder node: records deorbit topics (raw CDR) into a rosbag2-compatible MCAP bag.

    run(bag, topics=None, clock=False, all_topics=False, stop_on_ei=False, duration_s=None,
        metadata=None, use_sim_time=False, acknowledge=None)

started as its own process by `deorbit record` / `python -m deorbit_guidance.cli.record`
(the command line is in deorbit_guidance.cli.record; `deorbit sim --bag` starts it that way).

- Topics: by default the contract topics (`interfaces.TOPIC_TYPES` in the root namespace:
  ``/deorbit/vehicle_state``, ``/deorbit/thrust_command``, ``/deorbit/guidance_status``,
  ``/deorbit/entry_interface_report``), ``/clock`` too with ``clock``; or the ``topics`` given;
  or with ``all_topics`` every topic but ``/rosout`` and ``/parameter_events``. Names are
  stored fully qualified (``/deorbit/vehicle_state``).
- Topics are discovered from the graph (``get_topic_names_and_types`` every 0.2 s), so topics
  that appear later are recorded too. A topic is subscribed once it has a publisher, with a QoS
  compatible with all its publishers (reliable if all offer reliable, transient-local if all offer
  it; keep-last 1000) -- rosbag2's adaptive QoS -- and the publishers' QoS is stored as
  ``offered_qos_profiles``. Subscriptions are ``raw=True``: the CDR bytes are stored unchanged.
- Time stamps, with ``use_sim_time`` (what `deorbit sim` runs; rosbag2's ``--use-sim-time``):
  the recorder's clock is the clock topic (``/clock``, or the recorded topic ending in
  ``/clock``; subscribed for time even when not recorded), so ``log_time`` = the sim time at
  receive: the newest /clock seen, or the message's own stamp (a leading ``std_msgs/Header`` or
  ``builtin_interfaces/Time``) when that is later (a state can be delivered before the /clock
  of its own step); ``publish_time`` = that stamp, else log_time. Without it (rosbag2's
  default): ``log_time`` = the middleware's ``received_timestamp`` (system clock, ns since the
  epoch), ``publish_time`` = the publisher's ``source_timestamp``. Either way the writer puts
  the messages in log_time order across topics (``writer``: a reorder window of
  ``SIM_REORDER_WINDOW_NS`` of sim time, ``WALL_REORDER_WINDOW_NS`` of wall time).
- ``acknowledge`` = (state topic, ack topic): the recorder is part of a lockstep plant's step.
  It publishes on the ack topic (rosgraph_msgs/Clock, ``interfaces.RECORDED_QOS``) the stamp of
  the newest state it has handed to the writer, the first and then when ``RECORDED_EVERY_S``
  of sim time past the last acknowledged; the plant does not run more than its
  ``recorder_window_s`` ahead (sim_node.node).
- Executor: with ``use_sim_time`` the messages are taken without message info on the
  EventsExecutor (nodes.executor; raw subscriptions with info fail on it in Jazzy), and the
  MCAP ``sequence`` is the recorder's count per topic; without, the SingleThreadedExecutor
  with info (receive and source stamps, the publication sequence number).
- Stops and closes the bag cleanly (summary, footer, metadata.yaml) on SIGINT / SIGTERM, after
  ``duration_s``, or with ``stop_on_ei`` when an EntryInterfaceReport has been recorded
  (messages already delivered are drained for up to 0.3 s first).
- Crash safety: chunks are closed every 0.5 s, so SIGKILL loses at most ~0.6 s of messages
  plus the reorder window still in memory (10 s of sim time: ~20 ms of wall time at 500x;
  0.25 s on wall time); ``deorbit bag repair DIR`` makes such a bag readable.
- ``metadata``: run configuration (a dict), stored as the MCAP metadata record
  ``deorbit_run_config`` (strings; non-strings as JSON) with ``package_version`` and
  ``git_revision`` added (`runconfig.run_config`).

A bad bag directory raises BagError (the CLI exits 2).
"""
from __future__ import annotations

import os
import signal
import struct
import time
from typing import Dict, List, Optional, Tuple

from deorbit_guidance.interfaces import (
    EI_TOPIC,
    RECORDED_EVERY_S,
    RECORDED_QOS,
    TOPIC_TYPES,
    QosSpec,
    qualified,
)
from deorbit_guidance.nodes.qos import qos_profile as rclpy_qos

from .errors import BagError
from .qos import INFINITE_TIME, qos_profile
from .reader import message_class
from .runconfig import run_config
from .schemas import message_definition, type_description_hash
from .writer import BagWriter

# the contract topics in the root namespace, as `deorbit sim` runs the nodes
DEFAULT_TOPICS: Dict[str, str] = {qualified(t): ty for t, ty in TOPIC_TYPES.items()}
CLOCK_TOPIC = "/clock"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
EI_TYPE = TOPIC_TYPES[EI_TOPIC]
RECORD_DEPTH = 1000                # keep-last depth of the recorder's subscriptions
EXCLUDED_WITH_ALL = {"/rosout", "/parameter_events"}
DISCOVERY_PERIOD_S = 0.2
DRAIN_S = 0.3
SIM_REORDER_WINDOW_NS = 10 * 10**9      # 10 s of sim time (10 lockstep steps)
WALL_REORDER_WINDOW_NS = 250 * 10**6    # 0.25 s of receive time
STAMP_FIRST_TYPES = ("std_msgs/Header", "builtin_interfaces/Time")


def leads_with_stamp(type_name: str) -> bool:
    """True if the type's first field is a Header or a Time (its stamp is the CDR's first 8
    bytes after the encapsulation): the stamp is then read without deserializing."""
    try:
        _, text = message_definition(type_name)
    except BagError:
        return False
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            kind = line.split()[0]
            return kind in STAMP_FIRST_TYPES or kind in ("Header", "builtin_interfaces/msg/Time")
    return False


def cdr_stamp_ns(data: bytes) -> Optional[int]:
    """The leading Time (sec int32, nanosec uint32) of a CDR message, in ns (None if short)."""
    if len(data) < 12:
        return None
    fmt = "<iI" if data[1] & 1 else ">iI"      # encapsulation: CDR_LE (0x0001) or CDR_BE
    sec, nsec = struct.unpack_from(fmt, data, 4)
    return sec * 10**9 + nsec


def _abs(topic: str) -> str:
    topic = topic.strip()
    return topic if topic.startswith("/") else "/" + topic


def _duration_dict(d) -> dict:
    ns = int(d.nanoseconds)
    if ns >= 2**63 - 1 or ns < 0:
        return dict(INFINITE_TIME)
    return {"sec": ns // 10**9, "nsec": ns % 10**9}


def qos_to_dict(q) -> dict:
    """rclpy QoSProfile -> rosbag2 (version 9) offered QoS profile dict."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, ReliabilityPolicy

    def name(enum, v):
        try:
            return enum(int(v)).name.lower()
        except ValueError:
            return "unknown"
    return qos_profile(history=name(HistoryPolicy, q.history), depth=q.depth,
                       reliability=name(ReliabilityPolicy, q.reliability),
                       durability=name(DurabilityPolicy, q.durability),
                       liveliness=name(LivelinessPolicy, q.liveliness),
                       deadline=_duration_dict(q.deadline), lifespan=_duration_dict(q.lifespan),
                       lease=_duration_dict(q.liveliness_lease_duration),
                       avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions)


def adapted_qos(offered):
    """Subscription QoS compatible with every offered publisher QoS (rosbag2's approach)."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return rclpy_qos(QosSpec(depth=RECORD_DEPTH, reliable=reliable, transient_local=latched))


class Recorder:
    """Records topics of a running ROS graph into a BagWriter (single-threaded executor)."""

    def __init__(self, node, writer: BagWriter, topics: Optional[Dict[str, Optional[str]]] = None,
                 all_topics: bool = False, stop_on_ei: bool = False, log=None,
                 use_sim_time: bool = False, acknowledge: Optional[Tuple[str, str]] = None):
        self.node = node
        self.writer = writer
        # topic -> expected type (None: take it from the graph)
        self.wanted: Dict[str, Optional[str]] = dict(topics or {})
        self.all_topics = all_topics
        self.stop_on_ei = stop_on_ei
        self.stop_reason: Optional[str] = None
        self.subscriptions = {}
        self.received = 0
        self.use_sim_time = use_sim_time
        # the middleware's message info (receive and source stamps) only for wall-clock log
        # times: without it the EventsExecutor takes the messages (raw with info fails on it)
        self.with_info = not use_sim_time
        self._counts: Dict[str, int] = {}    # messages per topic (the MCAP sequence without info)
        self.clock_topic = next((t for t in self.wanted if t == CLOCK_TOPIC or
                                 t.endswith(CLOCK_TOPIC)), CLOCK_TOPIC)
        self.sim_ns = 0                      # the recorder's clock (sim time) with use_sim_time
        self._stamped: Dict[str, bool] = {}
        self._first: set = set()             # topics with a message recorded
        self._log = log or (lambda text: print(text, flush=True))
        self.acked_topic, self._ack_pub, self._acked_ns = None, None, None
        if acknowledge:
            from rosgraph_msgs.msg import Clock
            self.acked_topic = _abs(acknowledge[0])
            self._ack_pub = node.create_publisher(Clock, _abs(acknowledge[1]), rclpy_qos(RECORDED_QOS))
            self._ack_msg = Clock()
        self._timer = node.create_timer(DISCOVERY_PERIOD_S, self.discover)
        self.discover()

    def _wants(self, name: str) -> bool:
        if self.use_sim_time and name == self.clock_topic:
            return True                      # the recorder's clock (recorded if wanted)
        if name in self.wanted:
            return True
        return self.all_topics and name not in EXCLUDED_WITH_ALL

    def discover(self):
        for name, types in self.node.get_topic_names_and_types():
            if name in self.subscriptions or not self._wants(name) or not types:
                continue
            infos = [i for i in self.node.get_publishers_info_by_topic(name)
                     if i.node_name != self.node.get_name()]
            if not infos:
                continue  # wait for a publisher: its QoS decides ours
            want_type = self.wanted.get(name)
            if want_type is None and name == self.clock_topic:
                want_type = CLOCK_TYPE
            if want_type is not None and want_type not in types:
                self._log(f"recorder: {name} has type {types}, expected {want_type}: skipped")
                self.subscriptions[name] = None
                continue
            type_name = want_type or types[0]
            if len(types) > 1:
                self._log(f"recorder: {name} has several types {types}; recording {type_name}")
            try:
                cls = message_class(type_name)
            except BagError as exc:
                self._log(f"recorder: {name}: {exc}: skipped")
                self.subscriptions[name] = None
                continue
            offered = [i.qos_profile for i in infos if i.topic_type == type_name]
            thash = type_description_hash(type_name)
            if not thash and infos:
                thash = str(getattr(infos[0], "topic_type_hash", "") or "")
            if self._records(name):
                self.writer.add_topic(name, type_name, [qos_to_dict(q) for q in offered], thash)
            self._stamped[name] = leads_with_stamp(type_name)
            is_ei = type_name == EI_TYPE

            if self.with_info:
                def callback(data, info, _name=name, _is_ei=is_ei):
                    self._on_message(_name, data, info, _is_ei)
            else:
                def callback(data, _name=name, _is_ei=is_ei):
                    self._on_message(_name, data, None, _is_ei)

            self.subscriptions[name] = self.node.create_subscription(
                cls, name, callback, adapted_qos(offered), raw=True)
            self._log(f"recorder: {'recording' if self._records(name) else 'clock from'} "
                      f"{name} [{type_name}]")

    def _records(self, name: str) -> bool:
        return name in self.wanted or (self.all_topics and name not in EXCLUDED_WITH_ALL)

    def now_ns(self) -> int:
        """The recorder's clock: sim time with use_sim_time, else system time."""
        return self.sim_ns if self.use_sim_time else time.time_ns()

    def _on_message(self, name, data, info, is_ei):
        if info is not None:
            seq = info.get("publication_sequence_number") or 0
        else:
            seq = self._counts[name] = self._counts.get(name, 0) + 1
        if self.use_sim_time:
            stamp = cdr_stamp_ns(data) if self._stamped.get(name) else None
            if name == self.clock_topic and stamp is not None:
                self.sim_ns = max(self.sim_ns, stamp)
            log_ns = self.sim_ns if stamp is None else max(self.sim_ns, stamp)
            pub_ns = log_ns if stamp is None else stamp
        else:
            log_ns = (info or {}).get("received_timestamp") or time.time_ns()
            pub_ns = (info or {}).get("source_timestamp") or log_ns
        if not self._records(name):
            return
        self.writer.write(name, data, log_ns, pub_ns, seq)
        self.received += 1
        if name == self.acked_topic:
            self._acknowledge(data)
        if name not in self._first:
            # (`deorbit sim --respawn` releases a plant held for a restarted recorder on this line)
            self._first.add(name)
            self._log(f"recorder: first message on {name}")
        if is_ei and self.stop_on_ei and self.stop_reason is None:
            self.stop_reason = "entry interface report"

    def _acknowledge(self, data):
        """The stamp of the state just written: the first, then RECORDED_EVERY_S past the last
        acknowledged (by time, not count: after a gap the next state is acknowledged at once),
        and again for the same state sent again (a plant held for this recorder resends its
        last state: a first acknowledgement published before its reader was discovered is
        not lost for good)."""
        ns = cdr_stamp_ns(data)
        if ns is not None and (self._acked_ns is None or ns == self._acked_ns
                               or ns - self._acked_ns >= RECORDED_EVERY_S * 1e9):
            self._acked_ns = ns
            self._ack_msg.clock.sec, self._ack_msg.clock.nanosec = divmod(ns, 10**9)
            self._ack_pub.publish(self._ack_msg)


def wanted_topics(topics: Optional[List[str]], clock: bool) -> Dict[str, Optional[str]]:
    if topics:
        out = {_abs(t): DEFAULT_TOPICS.get(_abs(t)) for t in topics}
        if _abs(CLOCK_TOPIC) in out:
            out[CLOCK_TOPIC] = CLOCK_TYPE
    else:
        out = dict(DEFAULT_TOPICS)
    if clock:
        out[CLOCK_TOPIC] = CLOCK_TYPE
    return out


def run(bag: str, topics: Optional[List[str]] = None, clock: bool = False,
        all_topics: bool = False, stop_on_ei: bool = False, duration_s: Optional[float] = None,
        metadata: Optional[dict] = None, compression: str = "zstd", log=None,
        use_sim_time: bool = False, acknowledge: Optional[Tuple[str, str]] = None) -> int:
    """Records until SIGINT/SIGTERM, duration_s, or (stop_on_ei) an EI report; closes the bag.

    Raises BagError for a bad bag directory. Returns the number of messages recorded.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    log = log or (lambda text: print(text, flush=True))
    if duration_s is not None and duration_s <= 0:
        raise BagError("--duration-s must be positive")
    window = SIM_REORDER_WINDOW_NS if use_sim_time else WALL_REORDER_WINDOW_NS
    writer = BagWriter(bag, run_config=run_config(metadata), compression=compression,
                       reorder_window_ns=window)
    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signal.Signals(signum).name

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node(f"deorbit_recorder_{os.getpid()}", context=context)
        # raw subscriptions with message info (wall-clock log times): the SingleThreadedExecutor
        # (rclpy's EventsExecutor fails on them in Jazzy: SystemError); without, the faster one
        from rclpy.executors import SingleThreadedExecutor

        from deorbit_guidance.nodes.executor import make_executor
        executor = make_executor(context) if use_sim_time else SingleThreadedExecutor(context=context)
        executor.add_node(node)
        log(f"recorder: started, bag {writer.bag_dir}")
        rec = Recorder(node, writer, wanted_topics(topics, clock), all_topics, stop_on_ei, log,
                       use_sim_time=use_sim_time, acknowledge=acknowledge)
        deadline = None if duration_s is None else time.monotonic() + duration_s
        while stop["signal"] is None and rec.stop_reason is None:
            if deadline is not None and time.monotonic() >= deadline:
                rec.stop_reason = "duration"
                break
            executor.spin_once(timeout_sec=0.1)
            writer.tick(log_now_ns=rec.now_ns())
        reason = stop["signal"] or rec.stop_reason
        # drain what the middleware has already delivered
        end = time.monotonic() + DRAIN_S
        last = -1
        while time.monotonic() < end and rec.received != last:
            last = rec.received
            executor.spin_once(timeout_sec=0.05)
        info = writer.close()
        late = f" ({writer.late_messages} later than the reorder window)" \
            if writer.late_messages else ""
        log(f"recorder: stopped ({reason}); closed bag {writer.bag_dir}: "
            f"{info['message_count']} messages{late}, "
            f"{'sim' if use_sim_time else 'system'} time")
        return info["message_count"]
    finally:
        if not getattr(writer, "_closed", True):
            writer.close()
        if node is not None:
            node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
        for s, h in old.items():
            signal.signal(s, h)
