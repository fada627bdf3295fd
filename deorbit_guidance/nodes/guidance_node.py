"""ROS 2 guidance node: a managed (lifecycle) rclpy wrapper around deorbit_guidance.guidance.

The contract (topics, QoS, timing, phases, parameters) is docs/interfaces.md. Parameters: the
flat GuidanceConfig keys (declared once in config.PARAMETERS, descriptors by nodes.descriptors),
validated by GuidanceConfig.from_params from the parameters given explicitly (a given value
equal to a default still beats a preset);
runtime changes are validated by an on-set-parameters callback and take effect at the next
state (the guidance is rebuilt and replans from there). `autostart` (default true) configures
and activates the node by itself; otherwise a lifecycle manager (`deorbit sim`) does.

On each deorbit/vehicle_state (or nav_msgs/Odometry with `adapters.odometry_in`): a bad state
gets a GuidanceStatus with PHASE_FAULT and the reason plus an invalid ThrustCommand (so a
lockstep plant does not wait for a timeout); otherwise Guidance.update runs and a ThrustCommand
(state_stamp = the state's stamp, hold_s = 1) and a GuidanceStatus are published, the latched
GuidanceTarget once the target is fixed, and the enabled standard-message views
(nodes.adapters). Deactivated, the node answers with engine-off commands.

Restart: with `checkpoint_path` set, every new plan is kept there (deorbit_guidance.restart,
written atomically), and a node configured with a checkpoint present resumes that plan
(Guidance.resume) instead of planning from scratch: a node killed mid-burn and respawned
finishes the burn it was flying. (A latched topic would not do: TRANSIENT_LOCAL samples are
served by their publisher and die with it.)

    python -m deorbit_guidance.nodes.guidance_node --ros-args --params-file config/guidance.yaml

Length: one node class whose lifecycle callbacks, threaded answering and parameter handling
share its state; message building and the standard-message views are in nodes/messages.py and
nodes/adapters.py.
"""
from __future__ import annotations

import math
import sys
import threading
import time

import rclpy
from deorbit_msgs.msg import GuidanceStatus, GuidanceTarget, PlannedArc, ThrustCommand, VehicleState
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter

from deorbit_guidance.config import (
    PARAMETERS,
    SPECS,
    ConfigError,
    GuidanceConfig,
    merge_params,
)
from deorbit_guidance.guidance_protocol import GuidanceBase
from deorbit_guidance.interfaces import (
    COMMAND_TOPIC,
    FRAME_ID,
    HOLD_S,
    LOOP_PUBLISHED_QOS,
    STATE_QOS,
    STATE_TOPIC,
    STATUS_TOPIC,
    TARGET_QOS,
    TARGET_TOPIC,
    Phase,
    StampCheck,
    check_state,
    command_from_output,
    stamp_to_s,
)
from deorbit_guidance.nodes.descriptors import descriptor, type_problem
from deorbit_guidance.nodes.executor import spin_until_shutdown
from deorbit_guidance.nodes.lifecycle import ManagedNode
from deorbit_guidance.nodes.messages import blank_status, target_message
from deorbit_guidance.nodes.params import ADAPTER_SWITCHES, NODE_PARAMETERS
from deorbit_guidance.nodes.qos import qos_profile

QOS = qos_profile(STATE_QOS)  # states in (and the adapters' topics)
PUBLISHED_QOS = qos_profile(LOOP_PUBLISHED_QOS)  # commands and statuses out
LATCHED_QOS = qos_profile(TARGET_QOS)  # the target: reliable, transient-local
MATCH_WAIT_S = 10.0          # first command: wait this long for the plant's subscription


def _vec(v):
    return [float(v.x), float(v.y), float(v.z)]


class GuidanceNode(ManagedNode):
    """Answers every VehicleState with a ThrustCommand and a GuidanceStatus.

    A managed (lifecycle) node, as ros2/demos lifecycle_py, on rclpy's public API
    (nodes.lifecycle.ManagedNode: a transition the current state lacks is refused, success
    false): parameters are validated at construction (bad ones stop the node, exit code 2);
    configure builds the guidance and its topics; activate answers states; deactivate answers
    them with engine-off commands; cleanup drops the guidance and the topics. With `autostart`
    (default true) the node configures and activates itself, so `guidance_node` alone answers
    states.
    """

    def __init__(self, guidance_factory=None, **kwargs):
        super().__init__("guidance_node", **kwargs)
        self._defaults = GuidanceConfig().to_params()
        # explicit = given in a parameter file, on the command line or by a set-parameters call,
        # whatever the value (a value equal to the default still beats a preset)
        self._explicit = self._declare_config()
        self.config = GuidanceConfig.from_params(self._explicit_values(self._current()))
        if guidance_factory is None:
            # imported here: a node run with a test double does not load the planner
            from deorbit_guidance.guidance import make_guidance  # by guidance.mode
            guidance_factory = make_guidance
        self._factory = guidance_factory
        self.guidance = None
        self._active = False
        self.cmd_pub = self.status_pub = self.target_pub = self.state_sub = None
        self._pending_config = None
        self._pending_explicit = None
        self._published_target = None     # (id of the guidance object, target) sent
        self._last_state_s = None
        self._matched = False
        self.faults = 0
        self.stamps = StampCheck()
        self._last_answer = None          # (ThrustCommand, GuidanceStatus) of the last new state
        self._solving = threading.Event()  # a solve runs off the executor thread
        self.answered_from_plan = 0        # states answered from the current plan meanwhile
        self.add_on_set_parameters_callback(self._on_set_parameters)
        for spec in NODE_PARAMETERS:           # autostart, checkpoint_path, adapters.* (read-only)
            self.declare_parameter(spec.name, spec.default, descriptor(spec))
        self._checkpoint = str(self.get_parameter("checkpoint_path").value)
        self._saved_plan_id = None
        self._checkpoint_lock = threading.Lock()   # two solve threads can reach the save at once
        if self.get_parameter("autostart").value:
            self.trigger_configure()
            self.trigger_activate()

    # --- lifecycle -----------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        """Parameters (pending changes applied), the guidance (target fixed at the first
        state) and the topics."""
        self._apply_pending()
        self.guidance = self._new_guidance()
        self._resume_from_checkpoint()
        self._published_target = None
        self._last_state_s = None
        self.status_pub = self.create_publisher(GuidanceStatus, STATUS_TOPIC, PUBLISHED_QOS)
        self.target_pub = self.create_publisher(GuidanceTarget, TARGET_TOPIC, LATCHED_QOS)
        self.state_sub = self.create_subscription(VehicleState, STATE_TOPIC, self._on_state, QOS)
        self._create_adapters()
        self.get_logger().info(
            f"configured: targets {self.config.targets.name}, sequence {self.config.sequence}, "
            f"guidance gravity {self.config.gravity}, profile {self.config.profile.name}, "
            f"site {self.config.site.name} ({self.config.site.lat_deg}, {self.config.site.lon_deg})")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        # the command publisher appears at the first activation: a plant that waits for a
        # command publisher (the sim node does) starts only when its states will be answered
        if self.cmd_pub is None:
            self.cmd_pub = self.create_publisher(ThrustCommand, COMMAND_TOPIC, PUBLISHED_QOS)
        self._active = True
        self.get_logger().info("active: answering states")
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._active = False
        self.get_logger().info("inactive: answering states with engine-off commands")
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._destroy_topics()
        self.guidance = None
        self.get_logger().info("cleaned up")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self._active = False
        self._destroy_topics()
        return TransitionCallbackReturn.SUCCESS

    def _resume_from_checkpoint(self):
        """A kept plan in checkpoint_path (a restart): the guidance resumes it."""
        if not self._checkpoint or not self.guidance.can_resume:
            return
        from deorbit_guidance.restart import CheckpointError, load_checkpoint
        try:
            kept = load_checkpoint(self._checkpoint, self.config)
        except CheckpointError as exc:
            self.get_logger().warn(f"not resuming: {exc}; planning from scratch")
            return
        if kept is not None:
            self.guidance.resume(kept)
            self._saved_plan_id = kept.plan_id
            self.get_logger().info(f"resuming plan {kept.plan_id} ({kept.sequence}) from {self._checkpoint}")

    def _save_checkpoint(self):
        """Keep the current plan in checkpoint_path when it changed (on the solve thread)."""
        if not self._checkpoint or not self.guidance.can_resume:
            return
        from deorbit_guidance.restart import save_checkpoint
        with self._checkpoint_lock:
            # every answer comes here: the kept plan (a copy of the plan and the config's
            # fingerprint) is built only when the plan changed
            if self._saved_plan_id is not None and int(self.guidance.plan_id) == self._saved_plan_id:
                return
            kept = self.guidance.kept()
            if kept is None or kept.plan_id == self._saved_plan_id:
                return
            try:
                save_checkpoint(self._checkpoint, kept)
                self._saved_plan_id = kept.plan_id
            except OSError as exc:
                self.get_logger().warn(f"checkpoint {self._checkpoint} not written: {exc}",
                                       throttle_duration_sec=30.0)

    def _new_guidance(self) -> GuidanceBase:
        """A guidance for the current config from the factory: one that implements the
        contract (guidance_protocol.GuidanceBase), which is all the node calls."""
        g = self._factory(self.config)
        if not isinstance(g, GuidanceBase):
            raise TypeError(f"the guidance factory gave a {type(g).__name__}, not a "
                            "deorbit_guidance.guidance_protocol.GuidanceBase")
        return g

    def _destroy_topics(self):
        for name in ("state_sub", "odom_sub"):
            sub = getattr(self, name, None)
            if sub is not None:
                self.destroy_subscription(sub)
                setattr(self, name, None)
        for name in ("cmd_pub", "status_pub", "target_pub", "vector_pub", "path_pub", "diag_pub"):
            pub = getattr(self, name, None)
            if pub is not None:
                self.destroy_publisher(pub)
                setattr(self, name, None)

    def _apply_pending(self):
        if self._pending_explicit is not None:
            self._explicit, self._pending_explicit = self._pending_explicit, None
        if self._pending_config is not None:
            self.config, self._pending_config = self._pending_config, None
            return True
        return False

    # --- standard-message views (nodes.adapters) --------------------------------------------
    def _create_adapters(self):
        from deorbit_guidance.nodes import adapters as ad
        self._ad = ad
        on = {n: bool(self.get_parameter(n).value) for n in ADAPTER_SWITCHES}
        self.odom_sub = self.vector_pub = self.path_pub = self.diag_pub = None
        self._mass_estimate = None
        self._odom_count = 0
        self._path_due_s = -math.inf
        if on["adapters.odometry_in"]:
            from nav_msgs.msg import Odometry
            v = self.config.vehicle
            self._mass_estimate = ad.MassEstimate(v.mass_kg, v.mass_flow_kgps, v.dry_mass_kg)
            self.odom_sub = self.create_subscription(Odometry, ad.ODOMETRY_TOPIC,
                                                     self._on_odometry, QOS)
        if on["adapters.thrust_vector_out"]:
            from geometry_msgs.msg import Vector3Stamped
            self.vector_pub = self.create_publisher(Vector3Stamped, ad.THRUST_VECTOR_TOPIC, QOS)
        if on["adapters.plan_path"]:
            from nav_msgs.msg import Path
            self.path_pub = self.create_publisher(Path, ad.PLAN_PATH_TOPIC, LATCHED_QOS)
        if on["adapters.diagnostics"]:
            from diagnostic_msgs.msg import DiagnosticArray
            self.diag_pub = self.create_publisher(DiagnosticArray, ad.DIAGNOSTICS_TOPIC, QOS)

    def _on_odometry(self, msg):
        """nav_msgs/Odometry in ECI: answered like a VehicleState with the estimated mass."""
        self._odom_count += 1
        self._on_state(self._ad.state_from_odometry(msg, self._mass_estimate.mass_kg,
                                                    self._odom_count))

    def _publish_views(self, cmd, stamp, t_s, msg, status):
        ad = self._ad
        r, v, m = _vec(msg.position_m), _vec(msg.velocity_mps), float(msg.mass_kg)
        if self._mass_estimate is not None:
            self._mass_estimate.commanded(cmd.engine_on, cmd.switch_after_s, cmd.valid)
        if self.vector_pub is not None:
            self.vector_pub.publish(ad.thrust_vector(cmd.engine_on, cmd.valid, cmd.direction,
                                                     self.config.vehicle.thrust_n, stamp))
        if self.diag_pub is not None:
            self.diag_pub.publish(ad.diagnostics(status, f"{self.get_fully_qualified_name()}: "
                                                 "deorbit guidance",
                                                 self.get_fully_qualified_name(), self.faults))
        plan = self.guidance.plan
        if (self.path_pub is not None and plan is not None and plan.converged
                and t_s >= self._path_due_s and status.phase != int(Phase.FAULT)):
            self._path_due_s = t_s + float(self.get_parameter("adapters.plan_path_period_s").value)
            try:
                self.path_pub.publish(ad.plan_path(plan, t_s, r, v, m, self.config))
            except (ValueError, ArithmeticError) as exc:
                self.get_logger().warn(f"no plan path: {exc}", throttle_duration_sec=30.0)

    # --- parameters ----------------------------------------------------------------------
    def _current(self) -> dict:
        return {n: self.get_parameter(n).value for n in self._defaults}

    def _declare_config(self) -> set:
        """Declare the GuidanceConfig parameters (config.PARAMETERS); the names given explicitly.

        Each is declared without a value and with dynamic typing (public rclpy API), so that a
        value given (parameter file, command line, parameter_overrides) is told from one not
        given: those not given (PARAMETER_NOT_SET) are then set to their default. The node
        checks the types itself: a value of the wrong type is refused (ConfigError: exit
        code 2 at start, a reason at run time), and an integer given for a float parameter
        (site.lat_deg:=35) is taken as that float.
        """
        explicit, fix = set(), []
        for spec in PARAMETERS:
            value = self.declare_parameter(spec.name, None, descriptor(spec, dynamic_typing=True)).value
            if value is None:
                fix.append(Parameter(spec.name, value=spec.default))
                continue
            problem = type_problem(spec, value) or spec.problem(value)
            if problem:
                raise ConfigError(problem)
            explicit.add(spec.name)
            if spec.kind is float and isinstance(value, int):
                fix.append(Parameter(spec.name, Parameter.Type.DOUBLE, float(value)))
        if fix:
            self.set_parameters(fix)           # before the on-set callback exists
        return explicit

    def _explicit_values(self, values: dict, names=None) -> dict:
        """The explicitly given parameters (from_params applies named presets to the rest)."""
        names = self._explicit if names is None else names
        return {k: v for k, v in values.items() if k in names}

    def _on_set_parameters(self, params):
        values = self._current()
        changes = {}
        for prm in params:
            if prm.name not in values:
                continue            # e.g. use_sim_time
            spec = SPECS[prm.name]
            problem = type_problem(spec, prm.value)
            if problem or (spec.kind is float and not isinstance(prm.value, float)):
                # at run time as rclpy's static typing would: a float parameter needs 35.0
                return SetParametersResult(successful=False, reason=problem or f"{prm.name} must be a float, "
                                           f"got {prm.value!r} (write {prm.value}.0)")
            if isinstance(prm.value, float) and not math.isfinite(prm.value):
                return SetParametersResult(successful=False, reason=f"{prm.name} must be finite")
            changes[prm.name] = prm.value
        if not changes:
            return SetParametersResult(successful=True)
        explicit = merge_params(self._explicit_values(values, self._pending_explicit), changes)
        try:
            cfg = GuidanceConfig.from_params(explicit)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=f"invalid configuration: {exc}")
        self._pending_explicit = set(explicit)
        if cfg != (self._pending_config or self.config):
            self._pending_config = cfg
            self.get_logger().info("configuration changed; replanning at the next state")
        return SetParametersResult(successful=True)

    # --- states ---------------------------------------------------------------------------
    def _wait_for_plant(self):
        """Before the first command, wait (bounded) until the plant's subscription matched."""
        if self._matched:
            return
        deadline = time.monotonic() + MATCH_WAIT_S
        while self.cmd_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.002)
        self._matched = self.cmd_pub.get_subscription_count() > 0

    def _on_state(self, msg: VehicleState):
        """Answer a state. A state that needs a solve is solved off the executor thread (the
        executor stays free for signals and states; a held-plan answer is given at once); while
        that solve runs, states are answered at once from the current plan (flagged in the status). Duplicated stamps get the last answer again,
        stamps going backwards an invalid command with the reason (interfaces.StampCheck)."""
        stamp = msg.header.stamp
        t = stamp_to_s(stamp.sec, stamp.nanosec)
        if self._gate(msg, t):
            return
        kind, note = self.stamps.check(t, int(msg.sequence))
        if kind == "refuse":
            self._publish(None, note, stamp, t, kind, msg)
        elif kind == "repeat" and self._last_answer is not None and not self._solving.is_set():
            c, st = self._last_answer
            st.reason = note
            self.cmd_pub.publish(c)
            self.status_pub.publish(st)
        elif self._solving.is_set() or kind == "repeat":
            out = self.guidance.hold_answer(t)
            reason = out.reason
            if note:
                reason = out.reason = f"{reason}; {note}"
            if not out.valid:
                # no valid plan yet (the first plan is being solved): no command, so a lockstep
                # plant keeps waiting its command timeout instead of racing ahead engine-off
                self.status_pub.publish(self._status(out, reason, stamp))
                return
            self.answered_from_plan += 1
            self._publish(out, reason, stamp, t, "hold", msg)
        else:
            self._solving.set()
            if not self.guidance.will_solve(t):
                self._solve_and_answer(msg, stamp, t, note)       # a held-plan answer: no solve
            else:
                threading.Thread(target=self._solve_and_answer, args=(msg, stamp, t, note),
                                 name="guidance-solve", daemon=True).start()

    def _solve_and_answer(self, msg, stamp, t, note):
        """Plan for one state and publish its answer (on the solve thread)."""
        try:
            r, v, m = _vec(msg.position_m), _vec(msg.velocity_mps), float(msg.mass_kg)
            reason = check_state(msg.header.frame_id, r, v, m)
            out = None
            if reason is None:
                out, reason = self.guidance.step(t, r, v, m)
            if note:
                if out is not None:
                    out.reason = f"{out.reason}; {note}" if out.reason else note
                reason = f"{reason}; {note}" if reason else note
            # done before the answer goes out: a lockstep plant's next state can arrive (on the
            # executor thread) as soon as it is published, and must not see this solve running
            self._solving.clear()
            self._publish(out, reason, stamp, t, "new", msg)
            self._save_checkpoint()
        finally:
            self._solving.clear()

    def _gate(self, msg, t_s) -> bool:
        """Lifecycle and parameter changes before a state is answered; True: handled here
        (never activated: not answered; deactivated: an engine-off answer)."""
        if self.cmd_pub is None:
            return True
        if not self._solving.is_set() and self._apply_pending():      # never under a running solve
            self.guidance = self._new_guidance()
            self._published_target = None
        if not self._active:
            self._answer_inactive(msg, t_s)
            return True
        return False

    def _publish(self, out, reason, stamp, t, kind, msg):
        """The answer to one state: command, target (once fixed), status, views."""
        warning = self._contract_warning(msg, t)
        self._last_state_s = t
        cmd = command_from_output(out, t)
        self._wait_for_plant()
        c = ThrustCommand()
        c.header.stamp = self._issue_stamp(stamp)
        c.header.frame_id = FRAME_ID
        c.engine_on = cmd.engine_on
        c.direction_eci.x, c.direction_eci.y, c.direction_eci.z = cmd.direction
        c.switch_after_s = cmd.switch_after_s
        c.hold_s = cmd.hold_s
        c.plan_id = cmd.plan_id
        c.state_stamp = stamp
        c.valid = cmd.valid
        self.cmd_pub.publish(c)           # first: the plant waits for it, not for the status
        st = self._status(out, reason, stamp)
        self._publish_target(stamp)
        if warning:
            st.reason = f"{st.reason}; {warning}" if st.reason else warning
        self.status_pub.publish(st)
        if kind == "new":
            self._last_answer = (c, st)
        self._publish_views(cmd, stamp, t, msg, st)

    def _answer_inactive(self, msg, t_s):
        """Deactivated: a valid engine-off command (the plant stops firing) and an IDLE status."""
        stamp = msg.header.stamp
        c = ThrustCommand()
        c.header.stamp = self._issue_stamp(stamp)
        c.header.frame_id = FRAME_ID
        c.engine_on = False
        c.direction_eci.x, c.direction_eci.y, c.direction_eci.z = 1.0, 0.0, 0.0
        c.switch_after_s = -1.0
        c.hold_s = HOLD_S
        c.state_stamp = stamp
        c.valid = True
        self.cmd_pub.publish(c)
        s = blank_status(c.header.stamp, stamp, self.flown_sequence(), self.config.targets.name)
        s.phase = int(Phase.IDLE)
        s.reason = "inactive (lifecycle): engine off"
        self.status_pub.publish(s)

    def _issue_stamp(self, state_stamp):
        """header.stamp of an answer: the node's clock, never earlier than the state answered
        (with use_sim_time the /clock message of a step can arrive after its state)."""
        now = self.get_clock().now().to_msg()
        if (now.sec, now.nanosec) < (state_stamp.sec, state_stamp.nanosec):
            return state_stamp
        return now

    def _contract_warning(self, msg: VehicleState, t_s: float) -> str:
        """What the state says that the guidance's model does not match (status reason, logged):
        a plant whose engine is not the node's vehicle.* model, or states further apart than
        the hold interval HOLD_S that every command covers (docs/interfaces.md)."""
        notes = []
        thrust = float(self.config.vehicle.thrust_n)
        if msg.engine_on and abs(float(msg.thrust_n) - thrust) > 1e-6 * thrust:
            notes.append(f"plant thrust {float(msg.thrust_n):.6g} N is not vehicle.thrust_n "
                         f"{thrust:.6g} N: the guidance flies the wrong engine model")
        if self._last_state_s is not None and t_s - self._last_state_s > HOLD_S + 1e-6:
            notes.append(f"states {t_s - self._last_state_s:.6g} s apart: a command covers "
                         f"{HOLD_S:g} s (hold_s); use a plant step of at most {HOLD_S:g} s")
        text = "; ".join(notes)
        if text:
            self.get_logger().warn(text, throttle_duration_sec=10.0)
        return text

    # --- the target (latched) -------------------------------------------------------------
    def flown_sequence(self) -> str:
        """The sequence the guidance flies (the outer loop's choice for 'auto'), else the
        configured one."""
        return self.guidance.sequence_flown or self.config.sequence

    def _publish_target(self, stamp):
        """Publish GuidanceTarget once per guidance object as soon as it has a target point."""
        tp = self.guidance.target_point
        if tp is None:
            return
        key = (id(self.guidance), tuple(float(c) for c in tp))
        if key == self._published_target:
            return
        self._published_target = key
        m = target_message(self.config, key[1], self.flown_sequence(), stamp,
                           int(self.guidance.plan_id))
        self.target_pub.publish(m)
        self.get_logger().info(
            f"target fixed: sequence {m.sequence}, point ({m.target_unit_eci.x:.6f}, "
            f"{m.target_unit_eci.y:.6f}, {m.target_unit_eci.z:.6f})")

    def _status(self, out, reason, stamp) -> GuidanceStatus:
        s = blank_status(self._issue_stamp(stamp), stamp, self.flown_sequence(), self.config.targets.name)
        nan = float("nan")
        if out is None:
            self.faults += 1
            self.get_logger().warn(f"FAULT at t={stamp_to_s(stamp.sec, stamp.nanosec):.3f} s: "
                                   f"{reason}", throttle_duration_sec=5.0)
            s.phase = int(Phase.FAULT)
            s.converged = False
            s.reason = str(reason)
            return s
        s.phase = int(out.phase)
        s.converged = bool(out.converged)
        s.reason = str(out.reason)
        s.iterations = max(0, int(out.iterations)) & 0xFFFFFFFF
        s.solve_time_ms = float(out.solve_time_ms)
        for kind, start, dur in out.arcs or ():
            a = PlannedArc()
            a.kind = PlannedArc.KIND_BURN if kind == "burn" else PlannedArc.KIND_COAST
            a.start_s, a.duration_s = float(start), float(dur)
            s.arcs.append(a)
        ei = out.ei or {}
        s.ei_time_s = float(ei.get("time_s", nan))
        s.ei_altitude_m = float(ei.get("altitude_m", nan))
        s.ei_speed_mps = float(ei.get("speed_mps", nan))
        s.ei_fpa_deg = float(ei.get("fpa_deg", nan))
        s.ei_range_angle_rad = float(ei.get("range_angle_rad", nan))
        s.ei_crossrange_km = float(ei.get("crossrange_km", nan))
        s.propellant_to_go_kg = float(out.propellant_to_go_kg)
        s.burn_time_to_go_s = float(out.burn_time_to_go_s)
        s.plan_id = int(out.plan_id) & 0xFFFFFFFF
        return s


def main(args=None, guidance_factory=None):
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = GuidanceNode(guidance_factory=guidance_factory)
        except (ConfigError, InvalidParameterValueException, InvalidParameterTypeException,
                ParameterException) as exc:
            msg = " ".join(str(exc).split())
            rclpy.logging.get_logger("guidance_node").fatal(f"bad parameters: {msg}")
            return 2
        spin_until_shutdown(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def exit_now(rc: int):
    """Leave the process at once after a clean ROS shutdown: collect the rclpy handles (the
    DDS participant leaves the graph), flush the streams, then skip the interpreter's module
    teardown, which takes about 0.6 s with numba and the ROS wheels loaded and would make the
    node miss its 1 s answer to SIGINT / SIGTERM (docs/faults.md). A solve still running on its
    daemon thread is abandoned with the process. A further SIGINT / SIGTERM is ignored from
    here: raised inside a handle's destructor during the collection it ended the process in
    std::terminate (a respawned guidance_node, seen in a campaign run's log)."""
    import gc
    import os
    import signal
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    gc.collect()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(rc)


if __name__ == "__main__":
    exit_now(main())
