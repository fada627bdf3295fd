"""`deorbit sim` over ROS 2: the nodes as child processes of this Python, and the run's output.

    python -m sim_node.node                              (plant, /clock, lockstep)
    python -m deorbit_guidance.nodes.guidance_node       (guidance)
    python -m deorbit_guidance.cli.record --bag DIR      (recorder node, with --bag)

Parameters go into rclpy parameter files in the run directory; the children run in a domain of
their own (ROS_DOMAIN_ID, discovery on localhost, ROS logs in the run directory). The launcher's
own node subscribes to the (transient-local) EntryInterfaceReport and the GuidanceStatus
(progress on stderr); at the end the children are stopped (SIGINT, then SIGTERM / kill after a
grace period). A Setup (cli.sim.Setup) is the run's input: config, case name, r0, v0, mass_kg,
plant_gravity.

Length: run_dds is one supervision loop (children, lifecycle, faults, respawns of the guidance
and the recorder, the report) whose steps share its local state.
"""
from __future__ import annotations

import importlib.util
import json
import math
import os
import shlex
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

from deorbit_guidance.closed_loop import verdict
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.ei import achieved_ei
from deorbit_guidance.errors import UsageError
from deorbit_guidance.guidance import make_guidance
from deorbit_guidance.interfaces import (
    EI_QOS,
    EI_TOPIC,
    PHASE_NAMES,
    RECORDED_QOS,
    RECORDED_TOPIC,
    RECORDER_WINDOW_S,
    STATE_QOS,
    STATE_TOPIC,
    STATUS_TOPIC,
    TOPIC_TYPES,
    Phase,
    qualified,
    roundtrip_s,
    stamp_to_s,
)

RECORDER_NODE_MODULE = "deorbit_guidance.recording.recorder_node"
RECORDER_MODULE = "deorbit_guidance.cli.record"      # its command line
SIM_MODULE = "sim_node.node"
GUIDANCE_MODULE = "deorbit_guidance.nodes.guidance_node"
RELAY_MODULE = "sim_node.fault_relay"                # --state-fault: states through a faulty link
PACINGS = ("lockstep", "realtime")                   # the sim node's `pacing` parameter
GRACE_S = 5.0
CHECKPOINT_NAME = "guidance_checkpoint.json"         # in the run directory (guidance checkpoint_path)
RECORDER_GRACE_S = 15.0
PROGRESS_EVERY_S = 2.0


# --- parameter files ----------------------------------------------------------------------
def _yaml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        s = repr(v)
        return s if any(c in s for c in ".en") else s + ".0"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_value(x) for x in v) + "]"
    return repr(v)


def params_yaml(node_name: str, params: dict) -> str:
    lines = [f"{node_name}:", "  ros__parameters:"]
    lines += [f"    {k}: {_yaml_value(v)}" for k, v in params.items()]
    return "\n".join(lines) + "\n"


def guidance_params(config: GuidanceConfig) -> dict:
    """The guidance node parameters that reproduce `config`: all of them, explicit (a value
    equal to a default must not let a preset override it)."""
    full = config.to_params()
    if GuidanceConfig.from_params(full) != config:
        raise RuntimeError("internal error: guidance parameters do not reproduce the config")
    return full


def sim_params(setup, args, min_subscribers: int, recorder_window_s: float = 0.0) -> dict:
    return {"case": setup.case_name, "initial_state": list(setup.r0) + list(setup.v0),
            "mass_kg": setup.mass_kg, "vehicle": setup.config.vehicle.name,
            "plant.gravity": setup.plant_gravity, "plant.mu_m3ps2": setup.config.profile.mu_m3ps2,
            "pacing": args.pacing, "speed_factor": float(args.speed_factor),
            "command_timeout_s": float(args.command_timeout_s), "step_s": 1.0,
            "max_time_s": float(args.max_sim_time_s),
            "startup_timeout_s": float(min(60.0, max(5.0, args.timeout_s / 2))),
            "min_state_subscribers": int(min_subscribers), "recorder_window_s": float(recorder_window_s)}


def run_metadata(setup, args, domain_id) -> dict:
    """Run configuration stored in the bag (recorder --metadata-json)."""
    return {"command": "deorbit sim", "case": setup.case_name, "initial_state": setup.r0 + setup.v0,
            "mass_kg": setup.mass_kg, "plant_gravity": setup.plant_gravity,
            "pacing": args.pacing, "speed_factor": args.speed_factor, "step_s": 1.0,
            "ros_domain_id": domain_id, "namespace": namespace_of(args),
            "start_s": getattr(setup, "start_s", 0.0),
            "guidance_params": setup.config.to_params()}


def target_point_of(setup):
    """The target point the guidance picks at its first update (deterministic replay)."""
    g = make_guidance(setup.config)
    g.step(roundtrip_s(0.0), setup.r0, setup.v0, setup.mass_kg)
    return g.target_point


# --- output --------------------------------------------------------------------------------
def print_report(rep: dict, as_json: bool, out=sys.stdout):
    if as_json:
        print(json.dumps(rep, indent=2, allow_nan=True), file=out)
        return
    v = rep.get("verdict")
    units = {"time_s": "s", "altitude_m": "m", "speed_mps": "m/s", "fpa_deg": "deg",
             "range_angle_rad": "rad", "crossrange_km": "km", "burn_time_s": "s",
             "propellant_kg": "kg", "sim_time_s": "s", "wall_time_s": "s", "mass_kg": "kg"}
    print(f"EI {'reached' if rep.get('reached') else 'NOT reached'} ({rep.get('case', '')})", file=out)
    for k, val in rep.items():
        if k in ("reached", "case", "verdict", "ok"):
            continue
        text = f"{val:.6f}" if isinstance(val, float) else str(val)
        print(f"  {k:<18} {text} {units.get(k, '')}".rstrip(), file=out)
    if v is not None:
        print(f"verdict: {'ok' if v['ok'] else 'NOT ok'}", file=out)
        for reason in v["reasons"]:
            print(f"  - {reason}", file=out)


class StatusFields(NamedTuple):
    t_s: float          # state_stamp: the sim time of the state answered
    phase: int
    reason: str


def status_fields(data: bytes) -> StatusFields:
    """state_stamp, phase and reason of a serialized GuidanceStatus (CDR, either byte order),
    without deserializing the plan it carries: header (stamp, frame_id), phase, converged and
    reason lead; state_stamp is the last field."""
    e = "<" if data[1] & 1 else ">"
    at = 4 + 8                                           # encapsulation, header.stamp
    (n,) = struct.unpack_from(e + "I", data, at)
    at += 4 + n                                          # header.frame_id
    phase = data[at]
    at += 2                                              # phase, converged
    at += -(at - 4) % 4                                  # the string's length is 4-aligned
    (n,) = struct.unpack_from(e + "I", data, at)
    reason = bytes(data[at + 4:at + 4 + max(0, n - 1)]).decode("utf-8", "replace")
    end = len(data) - (data[3] & 3)                      # the encapsulation's padding count
    sec, nsec = struct.unpack_from(e + "iI", data, end - 8)
    return StatusFields(sec + nsec * 1e-9, phase, reason)


class Progress:
    """Progress lines on stderr (every PROGRESS_EVERY_S of wall time)."""

    def __init__(self, enabled):
        self.enabled = enabled
        self.t0 = time.monotonic()
        self.last = self.t0
        self.shown = False

    def __call__(self, sim_t, phase, reason=""):
        now = time.monotonic()
        if not self.enabled or now - self.last < PROGRESS_EVERY_S:
            return
        self.last = now
        self.shown = True
        extra = f" ({reason})" if phase == Phase.FAULT and reason else ""
        print(f"[deorbit sim] wall {now - self.t0:6.1f} s  sim t {sim_t:8.1f} s  phase "
              f"{PHASE_NAMES.get(phase, phase)}{extra}", file=sys.stderr, flush=True)


# --- running ---------------------------------------------------------------------------------
class _Child:
    def __init__(self, name, cmd, env, log_path, grace_s):
        self.name, self.cmd, self.log_path, self.grace_s = name, cmd, log_path, grace_s
        self.self_stopping = False      # stops by itself at EI (recorder --stop-on-ei)
        self.log = open(log_path, "w")
        self.proc = subprocess.Popen(cmd, env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    def poll(self):
        return self.proc.poll()

    def tail(self, n=8):
        try:
            lines = Path(self.log_path).read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(lines[-n:])


def _stop_children(children):
    """SIGINT all, wait their grace period, then SIGTERM, then kill. Returns {name: rc}."""
    alive = [c for c in children if c.poll() is None]
    for c in alive:
        if not c.self_stopping:
            c.proc.send_signal(signal.SIGINT)
    for c in alive:
        if c.self_stopping:
            # let it finish by itself (it has to see the EI report), then ask it to stop
            deadline = time.monotonic() + c.grace_s
            while c.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
            if c.poll() is None:
                c.proc.send_signal(signal.SIGINT)
    for sig, extra in ((signal.SIGTERM, 0.0), (signal.SIGKILL, 3.0)):
        for c in alive:
            deadline = time.monotonic() + (c.grace_s if sig == signal.SIGTERM else extra)
            while c.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
        alive = [c for c in alive if c.poll() is None]
        for c in alive:
            print(f"[deorbit sim] {c.name} did not stop; sending {sig.name}", file=sys.stderr)
            c.proc.send_signal(sig)
    for c in children:
        try:
            c.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        c.log.close()
    return {c.name: c.poll() for c in children}


def plant_figures(m) -> dict:
    """What the plant counted and measured, from its EntryInterfaceReport (never its log): the
    command timeouts by phase, the answer latency {count, median, p99, max} ms (a state
    published to its command taken), its holds for a new recorder [{sim_t_s, wall_s, released}]
    and its waits for the recorder's acknowledgements {waits, wall_s, timed_out}."""
    n = int(m.answer_count)
    latency = {"count": n} if not n else {"count": n, "median": float(m.answer_latency_median_ms),
                                          "p99": float(m.answer_latency_p99_ms),
                                          "max": float(m.answer_latency_max_ms)}
    holds = [{"sim_t_s": float(t), "wall_s": float(w), "released": bool(r)}
             for t, w, r in zip(m.hold_sim_time_s, m.hold_wall_s, m.hold_released, strict=True)]
    return {"timeouts_burning": int(m.timeouts_burning), "timeouts_coasting": int(m.timeouts_coasting),
            "answer_latency_ms": latency, "plant_holds": holds,
            "plant_waits": {"waits": int(m.recorder_waits), "wall_s": float(m.recorder_wait_s),
                            "timed_out": int(m.recorder_waits_late)}}


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def env_for(domain_id, log_dir):
    """The children's environment: their domain, discovery on localhost, logs in log_dir."""
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)     # deprecated; conflicts with the discovery range
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(log_dir), PYTHONUNBUFFERED="1")
    return env


class LauncherNode:
    """A launcher process's own ROS context, node and executor in a run's domain (`env` from
    env_for: domain, discovery range and log directory, set before init for the logging);
    close() shuts them down and gives the process its environment back. One set-up for
    `deorbit sim`, `deorbit montecarlo --rerun` and the fault probes."""

    KEYS = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR")

    def __init__(self, env: dict, domain_id: int, name: str):
        import rclpy
        from rclpy.context import Context

        from deorbit_guidance.nodes.executor import make_executor
        self._saved = {k: os.environ.get(k) for k in self.KEYS + ("ROS_LOCALHOST_ONLY",)}
        os.environ.update({k: env[k] for k in self.KEYS})
        os.environ.pop("ROS_LOCALHOST_ONLY", None)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f"{name}_{os.getpid()}", context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)

    def close(self):
        import rclpy
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def namespace_of(args) -> str:
    """The run's ROS namespace ('/' = none) from --namespace."""
    ns = (getattr(args, "namespace", None) or "/").strip()
    return "/" + ns.strip("/") if ns.strip("/") else "/"


def ros_args_for(ns: str) -> list:
    """Remappings that put a node into the vehicle's namespace: its relative topics by __ns,
    and /clock onto <ns>/clock, so two plants in one domain do not share a time source."""
    if ns == "/":
        return []
    return ["-r", f"__ns:={ns}", "-r", f"/clock:={qualified('clock', ns)}"]


RECORDER_HOLD_S = 60.0       # --respawn: the plant holds at most this long for a restarted recorder
LIFECYCLE_RETRY_S = 5.0      # a lifecycle call unanswered this long is asked again (see drive_lifecycle)
RESPAWN_ANSWER_S = 60.0      # --respawn: a restarted guidance answers a state within this (or 2 command timeouts)
PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"     # Fast DDS 2.x: its default XML profile
RESPAWN_PARTICIPANT_ID0 = 16  # a restarted node's Fast DDS participant id: 16, 17, ...
LOCAL_PARTICIPANT_IDS = 32   # rmw_fastrtps, localhost discovery: the participant ids it probes


def respawn_env(env: dict, run_dir: Path, n: int) -> dict:
    """The environment of the `n`th (1, 2, ...) restarted node of a run: a Fast DDS default
    profile that gives its participant an id no process of the run has had
    (RESPAWN_PARTICIPANT_ID0 - 1 + n), so its ports are not a dead process's.

    Without it the new process takes the lowest free id, the dead one's, and so its
    shared-memory port (rmw_fastrtps with localhost discovery always adds the SHM transport;
    discovery runs over UDP). It finds that port a zombie and creates it afresh, while the plant
    keeps writing into the old segment it has mapped until its SHM watchdog declares the old
    port broken, which it does only when the dead listener froze waiting or processing. A node
    SIGKILLed between the two (rare; likelier on a loaded machine) leaves the old port looking
    healthy for good: discovery matches the new node, the plant counts it as a state subscriber,
    and no state ever reaches it (a respawned guidance active but silent, the lockstep plant
    waiting out its command timeout at every step). A profile file the user set is kept."""
    pid = RESPAWN_PARTICIPANT_ID0 - 1 + n
    if PROFILES_ENV in env or pid >= LOCAL_PARTICIPANT_IDS:
        return env
    path = Path(run_dir) / f"fastdds_respawn_{n}.xml"
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
        '  <participant profile_name="deorbit_respawn" is_default_profile="true">\n'
        f'    <rtps><participantID>{pid}</participantID></rtps>\n'
        '  </participant>\n'
        '</profiles>\n')
    return dict(env, **{PROFILES_ENV: str(path)})


class RespawnWatch:
    """`deorbit sim --respawn`: a restarted guidance node must answer a state (a GuidanceStatus
    for a state after the last one answered before it died) within `limit_s` of wall time, else
    the run fails naming it instead of crawling on, the lockstep plant waiting out its command
    timeout at every step (see respawn_env: a node that no state reaches)."""

    def __init__(self, limit_s: float, clock=time.monotonic):
        self.limit_s, self.clock = float(limit_s), clock
        self.waiting = None             # (sim t answered before the death, give-up time)

    def respawned(self, last_answered_s: float):
        self.waiting = (last_answered_s, self.clock() + self.limit_s)

    def status(self, t_s: float):
        if self.waiting is not None and t_s > self.waiting[0]:
            self.waiting = None

    def failure(self) -> str | None:
        """The reason to end the run, or None."""
        if self.waiting is None or self.clock() <= self.waiting[1]:
            return None
        return (f"timeout: the respawned guidance_node answered no state within {self.limit_s:g} s "
                f"(none after sim t {self.waiting[0]:.0f} s reached it, or it could not solve)")


def drive_lifecycle(node, executor, target: str, deadline: float, children) -> str | None:
    """Configure, then activate the managed guidance node `target` (its change_state service);
    the reason of a failure, or None. A service response can be lost while the reply path of a
    new client is not matched yet (rmw_fastrtps: "failed to send response (timeout): client will
    not receive response", seen on a loaded machine; the launcher then waited out its whole run
    timeout), so an unanswered call is abandoned after LIFECYCLE_RETRY_S and the node's state asked
    again (get_state is idempotent; a transition is only requested from the state it starts at)."""
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    client = node.create_client(ChangeState, f"{target}/change_state")
    getter = node.create_client(GetState, f"{target}/get_state")

    def call(cli, request):
        """The response, None when unanswered within LIFECYCLE_RETRY_S ('deadline' past the run's)."""
        fut = cli.call_async(request)
        give_up = min(time.monotonic() + LIFECYCLE_RETRY_S, deadline)
        while not fut.done() and time.monotonic() < give_up:
            executor.spin_once(timeout_sec=0.1)
        if fut.done():
            return fut.result()
        cli.remove_pending_request(fut)
        return "deadline" if time.monotonic() >= deadline else None

    steps = {State.PRIMARY_STATE_UNCONFIGURED: (Transition.TRANSITION_CONFIGURE, "configure"),
             State.PRIMARY_STATE_INACTIVE: (Transition.TRANSITION_ACTIVATE, "activate")}

    def dead():
        for c in children:
            if c.poll() is not None:
                return f"{c.name} exited with code {c.poll()} before the lifecycle:\n{c.tail()}"
        return None

    try:
        while not (client.service_is_ready() and getter.service_is_ready()):
            executor.spin_once(timeout_sec=0.1)
            if (why := dead()) is not None:
                return why
            if time.monotonic() > deadline:
                return f"timeout: no lifecycle service {target}/change_state"
        last = "say its lifecycle state"
        while True:
            if (why := dead()) is not None:
                return why
            res = call(getter, GetState.Request())
            if res == "deadline":
                return f"timeout: guidance node did not {last}"
            if res is None:
                continue
            state = res.current_state
            if state.id == State.PRIMARY_STATE_ACTIVE:
                return None
            if state.id not in steps:
                if state.id in (State.TRANSITION_STATE_CONFIGURING, State.TRANSITION_STATE_ACTIVATING):
                    executor.spin_once(timeout_sec=0.1)
                    continue                  # a transition under way: ask again
                return f"guidance node in lifecycle state {state.label!r}"
            tid, last = steps[state.id]
            res = call(client, ChangeState.Request(transition=Transition(id=tid)))
            if res == "deadline":
                return f"timeout: guidance node did not {last}"
            if res is not None and not res.success:
                return f"guidance node refused to {last}"
    finally:
        node.destroy_client(client)
        node.destroy_client(getter)


HOLD_SERVICE_WAIT_S = 10.0     # PlantHold.discover: the plant's parameter service found by then


class PlantHold:
    """`deorbit sim --respawn` with a bag, lockstep: the recorder is part of the step. When the
    recorder dies the launcher sets the plant's hold_for_recorder (sim_node.node): the plant
    does not advance, sending its last state again meanwhile, until the new recorder
    acknowledges a state at or after the one the plant was held at (on the ack topic,
    interfaces.RECORDED_TOPIC: the dead recorder acknowledged only earlier states, some perhaps
    still queued), the new recorder exits, or RECORDER_HOLD_S. What the dead
    recorder had not yet written (its open chunk and reorder window) is lost all the same:
    recording.coverage measures it and the verdict names those seconds."""

    def __init__(self, node, sim_node: str, ack_topic: str):
        from rcl_interfaces.srv import SetParameters
        from rosgraph_msgs.msg import Clock

        from deorbit_guidance.nodes.qos import qos_profile
        self.client = node.create_client(SetParameters, f"{sim_node}/set_parameters")
        self.acked_s = -math.inf        # the newest state time acknowledged, by any recorder
        node.create_subscription(Clock, ack_topic, self._on_ack, qos_profile(RECORDED_QOS))
        self.waiting = None             # (recorder child, give-up monotonic time)
        self.held_at_s = math.inf       # the newest state time seen when the plant was held
        self.held = False

    def discover(self) -> bool:
        """Wait (at most HOLD_SERVICE_WAIT_S) until the plant's parameter service is discovered,
        before the flight starts: a recorder can die in the first seconds of a fast lockstep
        flight, before the service would be found otherwise."""
        return self.client.wait_for_service(timeout_sec=HOLD_SERVICE_WAIT_S)

    def _on_ack(self, msg):
        self.acked_s = max(self.acked_s, stamp_to_s(msg.clock.sec, msg.clock.nanosec))

    def _set(self, value: bool) -> bool:
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        if not self.client.service_is_ready():
            print("[deorbit sim] warning: the plant's parameter service is not ready: it does not hold for "
                  "the new recorder", file=sys.stderr)
            return False
        v = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        self.client.call_async(SetParameters.Request(parameters=[Parameter(name="hold_for_recorder", value=v)]))
        return True

    def hold(self, sim_t_s: float):
        """The recorder died: hold the plant (before the new recorder starts); `sim_t_s` is the
        newest state time seen."""
        self.held_at_s = sim_t_s
        self.held = self._set(True)

    def wait_for(self, rec):
        """Release the plant once `rec`, the new recorder, records (see poll)."""
        if self.held:
            self.waiting = (rec, time.monotonic() + RECORDER_HOLD_S)

    def poll(self):
        if self.waiting is None:
            return
        rec, give_up = self.waiting
        if self.acked_s >= self.held_at_s - 1e-6 or rec.poll() is not None or time.monotonic() > give_up:
            self.waiting = None
            self._set(False)


def run_dds(setup, args):
    """Runs `setup` over DDS (see the module doc); the exit code of `deorbit sim`."""
    domain_id = args.domain_id if args.domain_id is not None else 1 + os.getpid() % 100
    run_dir = Path(args.run_dir) if args.run_dir else Path(tempfile.mkdtemp(prefix="deorbit-sim-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    log_dir = run_dir / "ros_log"
    env = env_for(domain_id, log_dir)
    want_bag = bool(args.bag)
    have_recorder = importlib.util.find_spec(RECORDER_NODE_MODULE) is not None if want_bag else False
    if want_bag and not have_recorder:
        raise UsageError(f"--bag needs {RECORDER_NODE_MODULE}, which is not installed")
    if want_bag and Path(args.bag).exists() and (not Path(args.bag).is_dir()
                                                 or any(Path(args.bag).iterdir())):
        raise UsageError(f"--bag {args.bag}: exists and is not an empty directory")

    gpath, spath = run_dir / "guidance.yaml", run_dir / "sim.yaml"
    managed = not args.guidance_node_cmd       # our guidance node: the launcher drives its lifecycle
    gpar = dict(guidance_params(setup.config), use_sim_time=True)
    if managed:
        gpar["autostart"] = False
        # the guidance keeps its plan here, so a respawned node resumes it (restart.py); one
        # left by an earlier run in this directory is not this flight's
        checkpoint = run_dir / CHECKPOINT_NAME
        checkpoint.unlink(missing_ok=True)
        gpar["checkpoint_path"] = str(checkpoint)
    # '/**': each process runs one node, whatever its namespace (a plain 'guidance_node' key
    # matches only /guidance_node)
    gpath.write_text(params_yaml("/**", gpar))
    # the plant waits for the guidance and the recorder
    # (and, in lockstep, does not run more than RECORDER_WINDOW_S ahead of what it recorded)
    window = RECORDER_WINDOW_S if have_recorder and args.pacing == "lockstep" else 0.0
    spath.write_text(params_yaml("/**", sim_params(setup, args, 2 if have_recorder else 1, window)))

    ros = LauncherNode(env, domain_id, "deorbit_launcher")
    node, executor = ros.node, ros.executor
    from deorbit_msgs.msg import EntryInterfaceReport, GuidanceStatus

    from deorbit_guidance.nodes.qos import qos_profile

    got = {}
    prog = Progress(not args.quiet)

    def on_ei(msg):
        got.setdefault("ei", msg)

    watch = RespawnWatch(max(RESPAWN_ANSWER_S, 2.0 * float(args.command_timeout_s)))

    def on_status(data):
        try:
            got["status"] = st = status_fields(data)
        except (struct.error, IndexError):     # not a GuidanceStatus after all: keep the last
            return
        watch.status(st.t_s)
        prog(st.t_s, st.phase, st.reason)

    ns = namespace_of(args)
    node.create_subscription(EntryInterfaceReport, qualified(EI_TOPIC, ns), on_ei, qos_profile(EI_QOS))
    # raw: the launcher reads three fields of every status, not the whole plan in it
    node.create_subscription(GuidanceStatus, qualified(STATUS_TOPIC, ns), on_status, qos_profile(STATE_QOS),
                             raw=True)
    ros_ns = ros_args_for(ns)
    py = sys.executable
    children = []
    guidance_alive = False
    respawns: list = []
    faults_done: list = []
    stopped = None                          # (child, wall time to continue it): a SIGSTOP fault
    failure = None
    old_handlers = {sig: signal.signal(sig, _raise_interrupt)
                    for sig in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.monotonic()
    try:
        rec = None
        bags = [str(args.bag)] if want_bag else []
        if have_recorder:
            meta = run_dir / "run_config.json"
            meta.write_text(json.dumps(run_metadata(setup, args, domain_id), indent=1))
            topics = (["--clock"] if ns == "/" else
                      ["--topics", *(qualified(t, ns) for t in TOPIC_TYPES), qualified("clock", ns)])

            def recorder(bag, log_name, child_env=env):
                r = _Child("recorder", [py, "-m", RECORDER_MODULE, "--bag", bag, *topics,
                                        "--stop-on-ei", "--use-sim-time", "--acknowledge",
                                        qualified(STATE_TOPIC, ns), qualified(RECORDED_TOPIC, ns),
                                        "--metadata-json", str(meta)],
                           child_env, run_dir / log_name, RECORDER_GRACE_S)
                r.self_stopping = True
                return r
            rec = recorder(str(args.bag), "recorder.log")
            children.append(rec)
        gcmd = (shlex.split(args.guidance_node_cmd) if args.guidance_node_cmd
                else [py, "-m", GUIDANCE_MODULE])
        state_faults = getattr(args, "state_faults", [])
        if state_faults:
            # the guidance hears the states through the faulty link, not from the plant
            from sim_node.fault_relay import RELAYED_STATE_TOPIC
            ros_g = [*ros_ns, "-r", f"{STATE_TOPIC}:={RELAYED_STATE_TOPIC}"]
            children.append(_Child("state_fault_relay", [py, "-m", RELAY_MODULE, *state_faults, "--ros-args",
                                                         *ros_ns], env, run_dir / "state_fault_relay.log", GRACE_S))
        else:
            ros_g = list(ros_ns)
        guidance = _Child("guidance_node", gcmd + ["--ros-args", "--params-file", str(gpath), *ros_g],
                          env, run_dir / "guidance_node.log", GRACE_S)
        children.append(guidance)
        children.append(_Child("sim_node", [py, "-m", SIM_MODULE, "--ros-args", "--params-file",
                                            str(spath), *ros_ns], env, run_dir / "sim_node.log",
                               GRACE_S))
        # a recorder is part of the step: the plant holds while a respawned recorder starts
        hold = (PlantHold(node, qualified("sim_node", ns), qualified(RECORDED_TOPIC, ns))
                if have_recorder and getattr(args, "respawn", False) and args.pacing == "lockstep" else None)
        if hold is not None and not hold.discover():
            print("[deorbit sim] warning: the plant's parameter service was not found: it will not hold for a "
                  "restarted recorder", file=sys.stderr)
        deadline = wall0 + args.timeout_s
        pending = sorted(getattr(args, "faults", []), key=lambda f: f[1])
        if managed:
            failure = drive_lifecycle(node, executor, qualified("guidance_node", ns), deadline,
                                      children)
        while "ei" not in got and not failure:
            executor.spin_once(timeout_sec=0.1)
            st = got.get("status")
            sim_t = st.t_s if st is not None else -1.0
            while pending and sim_t >= pending[0][1] and stopped is None:
                action, at_s, dur_s = pending.pop(0)
                target = "recorder" if action.endswith("rec") else "guidance_node"
                print(f"[deorbit sim] fault: {action} {target} at sim t {sim_t:.0f} s", file=sys.stderr)
                faults_done.append({"action": action, "sim_t_s": sim_t, "wall_s": dur_s})
                if action == "kill":
                    guidance.proc.send_signal(signal.SIGKILL)
                elif action == "killrec":
                    if rec is not None:
                        rec.proc.send_signal(signal.SIGKILL)
                elif action == "stoprec":
                    if rec is not None:
                        rec.proc.send_signal(signal.SIGSTOP)
                        stopped = (rec, time.monotonic() + dur_s)
                else:
                    guidance.proc.send_signal(signal.SIGSTOP)
                    stopped = (guidance, time.monotonic() + dur_s)
            if stopped is not None and time.monotonic() >= stopped[1]:
                stopped[0].proc.send_signal(signal.SIGCONT)
                stopped = None
            if (getattr(args, "respawn", False) and guidance.poll() is not None and "ei" not in got
                    and sum(r["node"] == "guidance_node" for r in respawns) < args.max_respawns):
                respawns.append({"node": "guidance_node", "exit": guidance.poll(), "sim_t_s": sim_t})
                n_g = sum(r["node"] == "guidance_node" for r in respawns)
                print(f"[deorbit sim] guidance_node exited ({guidance.poll()}) at sim t {sim_t:.0f} s: "
                      f"respawn {n_g}", file=sys.stderr)
                guidance.log.close()
                children.remove(guidance)
                # a respawned node configures and activates itself (no lifecycle driver now)
                guidance = _Child("guidance_node", gcmd + ["--ros-args", "--params-file", str(gpath), *ros_g,
                                                           "-p", "autostart:=true"],
                                  respawn_env(env, run_dir, len(respawns)),
                                  run_dir / f"guidance_node.{n_g}.log", GRACE_S)
                children.append(guidance)
                watch.respawned(sim_t)
            if (why := watch.failure()) is not None and "ei" not in got:
                failure = why
                break
            if (getattr(args, "respawn", False) and rec is not None and rec.poll() is not None
                    and "ei" not in got and len(bags) <= args.max_respawns):
                # as rosbag2 would: a new bag (a sibling directory), the old one left as it is
                respawns.append({"node": "recorder", "exit": rec.poll(), "sim_t_s": sim_t})
                print(f"[deorbit sim] recorder exited ({rec.poll()}) at sim t {sim_t:.0f} s: new bag "
                      f"{args.bag}.{len(bags)}", file=sys.stderr)
                if hold is not None:
                    hold.hold(sim_t)
                rec.log.close()
                children.remove(rec)
                rec = recorder(f"{args.bag}.{len(bags)}", f"recorder.{len(bags)}.log",
                               respawn_env(env, run_dir, len(respawns)))
                bags.append(f"{args.bag}.{len(bags)}")
                children.append(rec)
                if hold is not None:
                    hold.wait_for(rec)
            if hold is not None:
                hold.poll()
            for c in children:
                rc = c.poll()
                if rc is not None and "ei" not in got:
                    executor.spin_once(timeout_sec=0.2)   # it may have just sent the report
                    if "ei" not in got:
                        failure = f"{c.name} exited with code {rc} before EI:\n{c.tail()}"
                        break
            if failure:
                break
            if time.monotonic() > deadline:
                st = got.get("status")
                where = (f" (sim t {st.t_s:.0f} s, phase {PHASE_NAMES.get(st.phase)})"
                         if st is not None else " (no guidance status seen)")
                failure = f"timeout: no EI report within {args.timeout_s:g} s{where}"
                break
        guidance_alive = all(c.poll() is None for c in children if c.name == "guidance_node")
    except KeyboardInterrupt:
        failure = "interrupted"
    finally:
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
        if stopped is not None and stopped[0].poll() is None:
            stopped[0].proc.send_signal(signal.SIGCONT)
        codes = _stop_children(children)
        ros.close()
    wall = time.monotonic() - wall0
    if failure:
        print(f"deorbit sim: failed: {failure}", file=sys.stderr)
        print(f"deorbit sim: logs in {run_dir}", file=sys.stderr)
        return 130 if failure == "interrupted" else 1
    m = got["ei"]
    pos = [m.position_m.x, m.position_m.y, m.position_m.z]
    vel = [m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z]
    rep = achieved_ei(pos, vel, m.time_s, setup.config.site, setup.config.profile, None)
    if math.isfinite(m.range_angle_rad) and math.isfinite(m.crossrange_km):
        # measured by the plant against the guidance's published target (GuidanceTarget)
        rep.update(range_angle_rad=float(m.range_angle_rad), crossrange_km=float(m.crossrange_km))
    else:
        try:
            tp = target_point_of(setup) if not args.guidance_node_cmd else None
        except ModuleNotFoundError:
            tp = None
        rep = achieved_ei(pos, vel, m.time_s, setup.config.site, setup.config.profile, tp)
    rep.update(burn_time_s=m.burn_time_s, propellant_kg=m.propellant_used_kg, sim_time_s=m.time_s,
               wall_time_s=wall, command_timeouts=int(m.command_timeouts), reached=bool(m.reached),
               mass_kg=m.mass_kg, case=m.case_name, bag=str(args.bag) if want_bag else None, bags=bags,
               domain_id=domain_id, run_dir=str(run_dir))
    bad = {n: rc for n, rc in codes.items() if rc not in (0, -signal.SIGINT)}
    if bad:
        print(f"deorbit sim: warning: child exit codes {bad} (logs in {run_dir})", file=sys.stderr)
    # the EI report carries the command timeouts by phase and the answer latency
    figures = plant_figures(m)
    rep["timeouts_burning"], rep["timeouts_coasting"] = figures["timeouts_burning"], figures["timeouts_coasting"]
    rep["respawns"], rep["faults"] = respawns, faults_done
    rep["answer_latency_ms"] = figures["answer_latency_ms"]
    rep["guidance_alive"] = guidance_alive
    rep["guidance_reason"] = "" if guidance_alive else "the guidance node had exited before EI"
    if want_bag:
        # no silent gaps: which states the bags (the first and any respawned recorder's) hold
        from deorbit_guidance.recording.coverage import coverage
        rep["recording"] = coverage(bags, qualified(STATE_TOPIC, ns), float(m.time_s), 1.0)
        rep["recording"]["plant_holds"] = figures["plant_holds"]
        rep["recording"]["plant_waits"] = figures["plant_waits"]
    v = verdict(rep, setup.config)
    rep["ok"], rep["verdict"] = v["ok"], v
    print_report(rep, args.json)
    return 0 if rep["ok"] else 1
