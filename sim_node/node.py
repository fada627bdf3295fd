"""ROS 2 sim node: a thin rclpy wrapper around the ROS-free Plant.

Publishes /clock (rosgraph_msgs/Clock) and deorbit/vehicle_state (deorbit_msgs/VehicleState,
header.stamp = simulation time, frame_id 'eci') once per step_s of simulation time, and
subscribes deorbit/thrust_command. At EI it publishes deorbit/entry_interface_report
(reliable, transient-local: late subscribers get it) and stops stepping.

pacing:
  lockstep (default)  after publishing the state at t, wait for the ThrustCommand with
                      state_stamp == t (or command_timeout_s of wall time), then advance step_s.
                      A peer that appears meanwhile (a respawned guidance, a restarted
                      recorder) gets the awaited state again: states are volatile, so a node
                      that joins late would otherwise not see it and the wait would time out.
                      A recorder is part of the step: when `deorbit sim --respawn` restarts a
                      dead recorder it sets the parameter hold_for_recorder, and the plant does
                      not advance until it is set false again (the new recorder has recorded a
                      state), at most startup_timeout_s; meanwhile it sends its last state again
                      every HOLD_RESEND_S (unchanged, as to a new peer). With recorder_window_s
                      > 0 (`deorbit sim --bag`) the plant also does not run more than that far
                      ahead of the states the recorder acknowledges (interfaces.RECORDED_TOPIC),
                      waiting at most recorder_timeout_s each time: a recorder slower than the
                      loop slows the loop instead of losing states.
  realtime            advance step_s every step_s / speed_factor seconds of wall time with the
                      latest valid command.
Invalid commands (valid=False, NaN, non-unit direction, wrong frame) are rejected with a
logged reason and counted. A valid command is obeyed for its hold_s from the state it answers
and never longer: without a fresh one the engine takes the safe action (parameter safe_action,
default engine off) and the step counts as a command timeout, during a burn or not
(sim_node.engine.step_plant, as the in-process loop). The command logic is the one of
the in-process loop (sim_node.engine.CommandHolder), so both give the same trajectory. Topics,
QoS and frame are the contract's (deorbit_guidance.interfaces, QoS built by nodes.qos).

    python -m sim_node.node --ros-args --params-file config/sim.yaml

Length: one node class whose parameters, two pacings, re-send to late peers, EI report and
answer-latency figure share the plant and the command holder.
"""
from __future__ import annotations

import math
import sys
import time

import rclpy
from deorbit_msgs.msg import EntryInterfaceReport, GuidanceTarget, ThrustCommand, VehicleState
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from deorbit_guidance import interfaces
from deorbit_guidance.cases import get_case
from deorbit_guidance.constants import MU_WGS84_M3PS2, VEHICLES, ParamSpec, Profile, Site
from deorbit_guidance.ei import DEFAULT_PROFILE, achieved_ei
from deorbit_guidance.interfaces import (
    COMMAND_TOPIC,
    EI_TOPIC,
    FRAME_ID,
    RECORDED_TOPIC,
    STATE_TOPIC,
    TARGET_TOPIC,
    Command,
    s_to_stamp,
    stamp_to_s,
)
from deorbit_guidance.nodes.descriptors import descriptor
from deorbit_guidance.nodes.executor import make_executor
from deorbit_guidance.nodes.qos import qos_profile

from .engine import SAFE_ACTIONS, CommandHolder, step_plant
from .errors import ParameterError
from .gravity import GRAVITY_MODELS
from .plant import Plant

CLOCK_TOPIC = "/clock"                  # the ROS time source (absolute: not namespaced)
PACINGS = ("lockstep", "realtime")      # also the choices of `deorbit sim --pacing`
REPUBLISH_DELAYS_S = (0.05, 0.5)        # lockstep: the awaited state again this long after a new peer
HOLD_RESEND_S = 0.25                    # hold_for_recorder: the last state again this often

STATE_QOS = qos_profile(interfaces.STATE_QOS)
PUBLISHED_QOS = qos_profile(interfaces.LOOP_PUBLISHED_QOS)     # state and /clock
EI_QOS = qos_profile(interfaces.EI_QOS)
RECORDED_QOS = qos_profile(interfaces.RECORDED_QOS)
TARGET_QOS = qos_profile(interfaces.TARGET_QOS)


def report_geometry(msg: GuidanceTarget) -> tuple:
    """(Site, Profile, target unit vector) that measure EI as the guidance that sent `msg`:
    the plant takes the EI definition from the message, never from the guidance's config."""
    if msg.crossrange not in ("plane", "target"):
        raise ValueError(f"crossrange must be 'plane' or 'target', got {msg.crossrange!r}")
    profile = Profile(msg.profile or DEFAULT_PROFILE.name, float(msg.mu_m3ps2), float(msg.earth_angle_deg),
                      msg.crossrange, float(msg.r_ref_m), float(msg.omega_earth_radps))
    site = Site(msg.site_name, float(msg.site_lat_deg), float(msg.site_lon_deg))
    t = msg.target_unit_eci
    return site, profile, (float(t.x), float(t.y), float(t.z))


SENT_KEPT = 64          # publish times of unanswered states kept for the latency figure


def latency_summary(ms: list) -> dict:
    """Count, median, 99th percentile and max of answer latencies (ms)."""
    if not ms:
        return {"count": 0}
    xs = sorted(ms)

    def q(p):
        return xs[min(len(xs) - 1, int(p * (len(xs) - 1) + 0.5))]
    return {"count": len(xs), "median": q(0.5), "p99": q(0.99), "max": xs[-1]}


_READ_ONLY = dict(read_only=True)
# the sim node's parameters, declared once (constants.ParamSpec): its declarations and
# descriptors, and config/sim.yaml's check (tests/test_parameters.py)
SIM_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("case", "circular-15", "", "case name (deorbit_guidance.cases); used unless initial_state is set",
              **_READ_ONLY),
    ParamSpec("initial_state", (0.0,), "m, m/s", "ECI x, y, z, vx, vy, vz at t = 0; [0.0] = use the case",
              **_READ_ONLY),
    ParamSpec("mass_kg", 0.0, "kg", "initial mass; 0 = the vehicle's", low=0.0, high=1e7, **_READ_ONLY),
    ParamSpec("vehicle", "shuttle-oms", "", "vehicle preset", choices=tuple(VEHICLES), **_READ_ONLY),
    ParamSpec("plant.gravity", "kepler", "", "plant gravity model", choices=tuple(GRAVITY_MODELS),
              **_READ_ONLY),
    ParamSpec("plant.mu_m3ps2", MU_WGS84_M3PS2, "m^3/s^2", "gravitational parameter of the plant and case",
              low=1e13, high=1e15, **_READ_ONLY),
    ParamSpec("pacing", "lockstep", "", "lockstep: wait for each state's command; realtime: wall-clock paced",
              choices=PACINGS, **_READ_ONLY),
    ParamSpec("speed_factor", 1.0, "", "realtime pacing: simulated seconds per wall second", low=1e-3, high=1e4),
    ParamSpec("command_timeout_s", 10.0, "s", "lockstep: wall seconds to wait for the command answering a state",
              low=1e-3, high=3600.0),
    ParamSpec("step_s", 1.0, "s", "simulation step = state period", low=1e-3, high=60.0, **_READ_ONLY),
    ParamSpec("max_time_s", 24.0 * 3600.0, "s", "stop (EI not reached) after this much simulated time",
              low=1.0, high=1e7, **_READ_ONLY),
    ParamSpec("startup_timeout_s", 60.0, "s", "wall seconds to wait for the guidance (and recorder) to match",
              low=0.0, high=3600.0, **_READ_ONLY),
    ParamSpec("min_state_subscribers", 1, "", "subscribers of the state topic to wait for before the first "
              "state (2 when a recorder must see it)", low=0, high=100, **_READ_ONLY),
    ParamSpec("safe_action", "engine_off", "", "what the engine does without a fresh valid command (a command "
              "is good for its hold_s from the state it answers); hold_last is unsafe, the old behaviour",
              choices=SAFE_ACTIONS, **_READ_ONLY),
    ParamSpec("dispersions.file", "", "", "Monte Carlo: dispersion YAML; '' = the nominal engine", **_READ_ONLY),
    ParamSpec("dispersions.seed", "", "", "Monte Carlo: the run's seed (decimal string, 64 bits) for the draws",
              **_READ_ONLY),
    ParamSpec("hold_for_recorder", False, "", "lockstep: true (set by the launcher when it restarts a dead "
              "recorder) and the plant does not advance until it is false again, at most startup_timeout_s, "
              "sending its last state again meanwhile (a recorder is part of the step)"),
    ParamSpec("recorder_window_s", 0.0, "s", "lockstep: run at most this much sim time ahead of the newest "
              "state the recorder acknowledged (deorbit/recorded_state), waiting up to recorder_timeout_s; "
              "0 = do not wait for a recorder", low=0.0, high=1e6, **_READ_ONLY),
    ParamSpec("recorder_timeout_s", 10.0, "s", "lockstep, recorder_window_s > 0: wall seconds to wait for the "
              "recorder's acknowledgement before going on without it (logged; the bag may miss states)",
              low=1e-3, high=3600.0, **_READ_ONLY),
)


class SimNode(Node):
    """Plant + lockstep/realtime stepping. Construct, then call run(executor)."""

    def __init__(self, **kwargs):
        super().__init__("sim_node", **kwargs)
        for spec in SIM_PARAMETERS:
            value = self.declare_parameter(spec.name, list(spec.default) if spec.kind is list else spec.default,
                                           descriptor(spec)).value
            if spec.problem(value):
                raise ParameterError(spec.problem(value))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        p = self.get_parameter
        self.case_name = p("case").value
        self.pacing = p("pacing").value
        gravity = p("plant.gravity").value
        vehicle = VEHICLES[p("vehicle").value]       # pacing, gravity, vehicle: checked choices
        mu = p("plant.mu_m3ps2").value
        x0 = list(p("initial_state").value)
        if len(x0) == 6:
            r0, v0 = x0[:3], x0[3:]
            self.case_name = self.case_name if self.case_name else "state"
        elif len(x0) == 1 and x0[0] == 0.0:
            try:
                r0, v0 = get_case(self.case_name).state(mu)
            except ValueError as exc:
                raise ParameterError(str(exc)) from None
        else:
            raise ParameterError(f"initial_state needs 6 values (x,y,z,vx,vy,vz), got {len(x0)}")
        mass = p("mass_kg").value or None
        try:
            self.plant = self._make_plant(r0, v0, dict(t_s=0.0, mass_kg=mass, vehicle=vehicle,
                                                       gravity_model=gravity, mu_m3ps2=mu))
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.step_s = p("step_s").value
        self.t_end = p("max_time_s").value
        try:
            self.holder = CommandHolder(p("safe_action").value)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.stale_commands = 0
        self.republished = 0              # lockstep: awaited states sent again to a new peer
        self._last_state = None
        self.sequence = 0
        self._firing = False        # engine firing at the end of the last step
        self.finished = False
        self._awaited = None        # (sec, nanosec) of the state waiting for its command
        self._answer = None
        self._timer = None
        self._sent = {}             # (sec, nanosec) -> monotonic time the state was published
        self._hold = None           # monotonic time hold_for_recorder was set (None: not held)
        self._hold_released = False
        self.holds = []             # (sim t, wall seconds held, released by the launcher)
        self.latency_ms = []        # answer latency: a state published to its command taken
        self.recorder_window_s = p("recorder_window_s").value
        self._recorded_s = 0.0      # the newest state the recorder acknowledged (sim s)
        self.recorder_waits = [0, 0.0, 0]   # waits, wall seconds waited, waits timed out
        # EI report fields that need the guidance's target (range angle, crossrange): from the
        # guidance's latched GuidanceTarget; without one they stay NaN
        self._report_site: Site | None = None
        self._report_profile = DEFAULT_PROFILE
        self._target = None
        self.flown_sequence = ""

        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, PUBLISHED_QOS)
        self.state_pub = self.create_publisher(VehicleState, STATE_TOPIC, PUBLISHED_QOS)
        self.ei_pub = self.create_publisher(EntryInterfaceReport, EI_TOPIC, EI_QOS)
        self.cmd_sub = self.create_subscription(ThrustCommand, COMMAND_TOPIC, self._on_command,
                                                STATE_QOS)
        self.target_sub = self.create_subscription(GuidanceTarget, TARGET_TOPIC, self._on_target,
                                                   TARGET_QOS)
        if self.recorder_window_s > 0.0:
            self.recorded_sub = self.create_subscription(Clock, RECORDED_TOPIC, self._on_recorded,
                                                         RECORDED_QOS)
        self.get_logger().info(
            f"case {self.case_name}, plant gravity {gravity}, mass {self.plant.mass_kg:.3f} kg, "
            f"pacing {self.pacing}, step {self.step_s} s")

    def _make_plant(self, r0, v0, kw):
        """Plant, or with dispersions.file a DispersedPlant with the engine errors of the run's
        draws (the same as `deorbit montecarlo` flies in-process; mass_kg is the true mass)."""
        path = self.get_parameter("dispersions.file").value
        if not path:
            return Plant(r0, v0, **kw)
        from .dispersions import draw, load_spec
        from .engine_errors import DispersedPlant, EngineErrors
        seed = self.get_parameter("dispersions.seed").value
        try:
            seed = int(seed)
        except ValueError:
            raise ParameterError(f"dispersions.seed must be a decimal integer, got {seed!r}") from None
        draws = draw(load_spec(path), seed)
        self.get_logger().info(f"dispersed engine from {path}, seed {seed}")
        return DispersedPlant(r0, v0, errors=EngineErrors.from_draws(draws), **kw)

    # --- parameters ------------------------------------------------------------------
    def _on_set_parameters(self, params):
        for prm in params:
            if prm.name == "hold_for_recorder":
                if prm.value is True:
                    self._hold, self._hold_released = time.monotonic(), False
                else:
                    self._hold_released = True
            if prm.name in ("speed_factor", "command_timeout_s"):
                if not (isinstance(prm.value, float) and math.isfinite(prm.value)
                        and prm.value > 0.0):
                    return SetParametersResult(successful=False,
                                               reason=f"{prm.name} must be a finite float > 0")
        return SetParametersResult(successful=True)

    # --- messages ----------------------------------------------------------------------
    def _publish_state(self):
        pl = self.plant
        sec, nsec = s_to_stamp(pl.t_s)
        clk = Clock()
        clk.clock.sec, clk.clock.nanosec = sec, nsec
        self.clock_pub.publish(clk)
        m = VehicleState()
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        m.header.frame_id = FRAME_ID
        r, v = pl.r_m, pl.v_mps
        m.position_m.x, m.position_m.y, m.position_m.z = (float(c) for c in r)
        m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z = (float(c) for c in v)
        m.mass_kg = float(pl.mass_kg)
        # the engine as it was at this state's time: firing at the end of the step that
        # reached it (the plant does not know the answer to this state yet)
        burning = self._firing and pl.mass_kg > pl.dry_mass_kg
        m.engine_on = bool(burning)
        m.thrust_n = float(pl.thrust_n) if burning else 0.0
        m.sequence = self.sequence & 0xFFFFFFFF
        self.sequence += 1
        self.state_pub.publish(m)
        if len(self._sent) >= SENT_KEPT:        # unanswered states (realtime pacing): forget the oldest
            self._sent.pop(next(iter(self._sent)))
        self._sent[(sec, nsec)] = time.monotonic()
        self._last_state = (clk, m)
        return sec, nsec

    def _hold_for_recorder(self, executor):
        """lockstep, hold_for_recorder set: do not advance until it is false again (at most
        startup_timeout_s of wall time), the last state sent again every HOLD_RESEND_S so that
        the new recorder has one to record (the launcher releases the hold when it has)."""
        t0 = self._hold
        limit = self.get_parameter("startup_timeout_s").value
        resend = time.monotonic()
        while (rclpy.ok(context=self.context) and not self._hold_released
               and time.monotonic() - t0 < limit):
            if self._last_state is not None and time.monotonic() >= resend:
                self._republish_state()
                self.republished += 1
                resend = time.monotonic() + HOLD_RESEND_S
            executor.spin_once(timeout_sec=0.02)
        held, released = time.monotonic() - t0, self._hold_released
        self._hold = None
        self.holds.append((self.plant.t_s, held, released))
        (self.get_logger().info if released else self.get_logger().warn)(
            f"held at t={self.plant.t_s:.3f} s for {held:.2f} s: "
            + ("released (the new recorder records)" if released else f"not released within {limit:.1f} s"))

    def _on_recorded(self, msg: Clock):
        self._recorded_s = max(self._recorded_s, stamp_to_s(msg.clock.sec, msg.clock.nanosec))

    def _wait_for_recorder(self, executor):
        """lockstep, recorder_window_s > 0: wait (at most recorder_timeout_s) until the recorder
        has acknowledged a state within the window of the next one."""
        if self.plant.t_s - self._recorded_s <= self.recorder_window_s:
            return
        t0 = time.monotonic()
        limit = self.get_parameter("recorder_timeout_s").value
        while (rclpy.ok(context=self.context) and self.plant.t_s - self._recorded_s > self.recorder_window_s
               and time.monotonic() - t0 < limit):
            executor.spin_once(timeout_sec=0.05)
        waited = time.monotonic() - t0
        self.recorder_waits[0] += 1
        self.recorder_waits[1] += waited
        if self.plant.t_s - self._recorded_s > self.recorder_window_s:
            self.recorder_waits[2] += 1
            self.get_logger().warn(
                f"recorder: no acknowledgement of a state after t={self._recorded_s:.3f} s within "
                f"{limit:.3f} s at t={self.plant.t_s:.3f} s; going on (the bag may miss states)")
            self._recorded_s = self.plant.t_s

    def _peers(self):
        return self.state_pub.get_subscription_count(), self.cmd_sub.get_publisher_count()

    def _republish_state(self):
        """The awaited state (and its /clock) again, unchanged: stamp and sequence number."""
        clk, m = self._last_state
        self.clock_pub.publish(clk)
        self.state_pub.publish(m)

    @staticmethod
    def _to_command(msg: ThrustCommand) -> Command:
        d = msg.direction_eci
        return Command(bool(msg.engine_on), (d.x, d.y, d.z), float(msg.switch_after_s),
                       stamp_to_s(msg.state_stamp.sec, msg.state_stamp.nanosec),
                       valid=bool(msg.valid), plan_id=int(msg.plan_id), hold_s=float(msg.hold_s),
                       frame_id=msg.header.frame_id)

    def _offer(self, cmd: Command):
        reason = self.holder.offer(cmd)
        if reason is not None:
            self.get_logger().warn(
                f"rejected ThrustCommand for t={cmd.stamp_s:.3f} s: {reason} "
                f"(rejected {self.holder.rejected}); the last valid command holds for its hold_s only")

    def _on_command(self, msg: ThrustCommand):
        stamp = (msg.state_stamp.sec, msg.state_stamp.nanosec)
        sent = self._sent.pop(stamp, None)
        if sent is not None:
            self.latency_ms.append((time.monotonic() - sent) * 1e3)
        if self.pacing == "lockstep":
            if self._awaited is not None and stamp == self._awaited and self._answer is None:
                self._answer = msg
            else:
                self.stale_commands += 1
                self.get_logger().debug(f"ignored ThrustCommand for stamp {stamp}")
            return
        # realtime: take the newest command that is not older than the one held
        cmd = self._to_command(msg)
        cur = self.holder.current
        if cur is not None and cmd.stamp_s < cur.stamp_s:
            self.stale_commands += 1
            return
        self._offer(cmd)

    def _on_target(self, msg: GuidanceTarget):
        """The guidance fixed (or re-fixed) its target: measure EI against it."""
        try:
            site, profile, tp = report_geometry(msg)
        except (ValueError, TypeError) as exc:
            self.get_logger().warn(f"ignored GuidanceTarget: {exc}")
            return
        if not all(math.isfinite(c) for c in tp):
            self.get_logger().warn("ignored GuidanceTarget: non-finite target point")
            return
        self._report_site, self._report_profile, self._target = site, profile, tp
        self.flown_sequence = msg.sequence

    def _publish_ei(self):
        pl = self.plant
        st = pl.ei_state if pl.ei_state is not None else pl.state
        rep = achieved_ei(st.r_m, st.v_mps, st.t_s, self._report_site, self._report_profile, self._target)
        m = EntryInterfaceReport()
        m.header.stamp.sec, m.header.stamp.nanosec = s_to_stamp(st.t_s)
        m.header.frame_id = FRAME_ID
        m.time_s = float(st.t_s)
        m.altitude_m = rep["altitude_m"]
        m.speed_mps = rep["speed_mps"]
        m.fpa_deg = rep["fpa_deg"]
        m.range_angle_rad = rep["range_angle_rad"]
        m.crossrange_km = rep["crossrange_km"]
        m.propellant_used_kg = float(pl.propellant_used_kg)
        m.burn_time_s = float(pl.total_burn_time_s)
        m.mass_kg = float(st.mass_kg)
        m.position_m.x, m.position_m.y, m.position_m.z = (float(c) for c in st.r_m)
        m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z = (float(c) for c in st.v_mps)
        m.case_name = self.case_name
        m.command_timeouts = self.command_timeouts
        m.reached = bool(pl.done)
        m.timeouts_burning = self.holder.timeouts_burning
        m.timeouts_coasting = self.holder.timeouts_coasting
        lat = latency_summary(self.latency_ms)
        m.answer_count = lat["count"]
        m.answer_latency_median_ms, m.answer_latency_p99_ms, m.answer_latency_max_ms = (
            float(lat.get(k, math.nan)) for k in ("median", "p99", "max"))
        m.hold_sim_time_s = [float(t) for t, _, _ in self.holds]
        m.hold_wall_s = [float(w) for _, w, _ in self.holds]
        m.hold_released = [bool(r) for _, _, r in self.holds]
        m.recorder_waits, m.recorder_wait_s, m.recorder_waits_late = (
            int(self.recorder_waits[0]), float(self.recorder_waits[1]), int(self.recorder_waits[2]))
        self.get_logger().info(
            f"{'EI reached' if pl.done else 'stopped before EI'} at t={st.t_s:.3f} s: "
            f"h={rep['altitude_m']:.1f} m V={rep['speed_mps']:.3f} m/s "
            f"fpa={rep['fpa_deg']:.4f} deg, burn {m.burn_time_s:.3f} s, "
            f"{m.propellant_used_kg:.3f} kg, command timeouts {self.command_timeouts} "
            f"({self.holder.timeouts_burning} during a burn, {self.holder.timeouts_coasting} coasting; "
            f"engine {self.holder.safe_action}), rejected commands {self.holder.rejected}")
        if lat["count"]:
            self.get_logger().info(
                f"answer latency: {lat['count']} answers, median {lat['median']:.4f} ms, "
                f"p99 {lat['p99']:.4f} ms, max {lat['max']:.4f} ms")
        if self.recorder_window_s > 0.0:
            n, wall, late = self.recorder_waits
            self.get_logger().info(f"recorder: the plant waited for it {n} times, {wall:.3f} s in all "
                                   f"({late} without an acknowledgement in time)")
        self.ei_pub.publish(m)

    @property
    def command_timeouts(self) -> int:
        """Steps without a fresh valid command (sim_node.engine: cut to the safe action)."""
        return self.holder.command_timeouts

    def _advance(self):
        before = self.holder.timeouts_burning
        step_plant(self.plant, self.holder, self.step_s)
        if self.holder.timeouts_burning > before:
            self.get_logger().warn(
                f"no fresh command at t={self.plant.t_s:.3f} s during a burn: engine "
                f"{self.holder.safe_action} (burn timeouts {self.holder.timeouts_burning})")
        self._firing = self.holder.firing

    def _finished(self):
        return self.plant.done or self.plant.t_s >= self.t_end

    # --- running -----------------------------------------------------------------------
    def wait_for_peers(self, executor):
        """Wait (bounded by startup_timeout_s) until the guidance (and recorder) matched."""
        need = self.get_parameter("min_state_subscribers").value
        timeout = self.get_parameter("startup_timeout_s").value
        t0 = time.monotonic()
        while rclpy.ok(context=self.context):
            subs = self.state_pub.get_subscription_count()
            pubs = self.cmd_sub.get_publisher_count()
            if subs >= need and (pubs >= 1 or need == 0):
                self.get_logger().info(f"peers matched after {time.monotonic() - t0:.2f} s "
                                       f"({subs} state subscriber(s), {pubs} command publisher(s))")
                return True
            if time.monotonic() - t0 > timeout:
                self.get_logger().warn(f"startup: only {subs} state subscriber(s), {pubs} "
                                       f"command publisher(s) after {timeout:.1f} s; starting")
                return False
            executor.spin_once(timeout_sec=0.02)
        return False

    def run_lockstep(self, executor):
        while not self._finished() and rclpy.ok(context=self.context):
            if self._hold is not None:
                self._hold_for_recorder(executor)
            if self.recorder_window_s > 0.0:
                self._wait_for_recorder(executor)
            self._answer = None
            self._awaited = self._publish_state()
            timeout = self.get_parameter("command_timeout_s").value
            deadline = time.monotonic() + timeout
            peers, again = self._peers(), []
            while self._answer is None and rclpy.ok(context=self.context):
                now = time.monotonic()
                remaining = deadline - now
                if remaining <= 0.0:
                    break
                seen = self._peers()
                if seen != peers:
                    if seen[0] > peers[0] or seen[1] > peers[1]:
                        # a new peer: the state now and once more when discovery has settled
                        again = [now + REPUBLISH_DELAYS_S[0], now + REPUBLISH_DELAYS_S[1]]
                    peers = seen
                if again and now >= again[0]:
                    again.pop(0)
                    self.republished += 1
                    self._republish_state()
                    self.get_logger().info(f"state t={self.plant.t_s:.3f} s sent again for a new peer "
                                           f"({seen[0]} state subscriber(s), {seen[1]} command publisher(s))")
                executor.spin_once(timeout_sec=min(remaining, 0.05 if again else 0.2))
            if self._answer is None:
                if not rclpy.ok(context=self.context):
                    return
                self.get_logger().warn(
                    f"no ThrustCommand for t={self.plant.t_s:.3f} s within {timeout:.3f} s "
                    f"(command timeouts {self.command_timeouts + 1}); the held command has expired")
            else:
                self._offer(self._to_command(self._answer))
            self._awaited = None
            self._advance()
        self._end()

    def _realtime_tick(self):
        if self._finished():
            return
        self._advance()
        if self._finished():
            self._end()
        else:
            self._publish_state()

    def run_realtime(self, executor):
        period = self.step_s / self.get_parameter("speed_factor").value
        self._publish_state()
        self._timer = self.create_timer(period, self._realtime_tick)
        while not self.finished and rclpy.ok(context=self.context):
            executor.spin_once(timeout_sec=0.5)
            want = self.step_s / self.get_parameter("speed_factor").value
            if self._timer is not None and abs(want - period) > 1e-12 and not self.finished:
                period = want
                self._timer.cancel()
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(period, self._realtime_tick)

    def _end(self):
        if self.finished:
            return
        self.finished = True
        if self._timer is not None:
            self._timer.cancel()
        self._publish_ei()

    def run(self, executor):
        self.wait_for_peers(executor)
        if self.pacing == "lockstep":
            self.run_lockstep(executor)
        else:
            self.run_realtime(executor)
        # stop stepping; keep serving the (transient-local) EI report until shut down
        while rclpy.ok(context=self.context):
            executor.spin_once(timeout_sec=0.5)


def main(args=None):
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = SimNode()
        except ParameterError as exc:
            rclpy.logging.get_logger("sim_node").fatal(f"bad parameters: {exc}")
            return 2
        executor = make_executor()
        executor.add_node(node)
        node.run(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
