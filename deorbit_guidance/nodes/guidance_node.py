"""ROS 2 guidance node: a thin rclpy wrapper around deorbit_guidance.guidance.Guidance.

Parameters: the flat GuidanceConfig keys (GuidanceConfig().to_params(), e.g. `targets.set`,
`guidance.sequence`, `site.lat_deg`), declared with descriptors and ranges, loaded with
`--ros-args --params-file config/guidance.yaml` and validated by GuidanceConfig.from_params.
Runtime changes are validated by an on-set-parameters callback (refused with a reason) and
take effect at the next state (the guidance is rebuilt and replans from there).

On each deorbit/vehicle_state: the state is checked (frame 'eci', finite, mass > 0); a bad
state gets a GuidanceStatus with PHASE_FAULT and the reason plus an invalid ThrustCommand
(so a lockstep plant does not wait for a timeout). Otherwise Guidance.update runs and a
ThrustCommand (state_stamp = the state's stamp, hold_s = 1) and a GuidanceStatus are
published. The step logic is shared with the in-process loop (deorbit_guidance.closed_loop).

    python -m deorbit_guidance.nodes.guidance_node --ros-args --params-file config/guidance.yaml
"""
from __future__ import annotations

import math
import sys
import time

import rclpy
from deorbit_msgs.msg import GuidanceStatus, PlannedArc, ThrustCommand, VehicleState
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from deorbit_guidance.closed_loop import guidance_step
from deorbit_guidance.config import (
    GRAVITY_CHOICES,
    MODE_CHOICES,
    SEQUENCE_CHOICES,
    ConfigError,
    GuidanceConfig,
)
from deorbit_guidance.interfaces import (
    COMMAND_TOPIC,
    FRAME_ID,
    STATE_QOS,
    STATE_TOPIC,
    STATUS_TOPIC,
    Phase,
    check_state,
    command_from_output,
    stamp_to_s,
)
from deorbit_guidance.nodes.qos import qos_profile
from deorbit_guidance.targets import SET_NAMES

QOS = qos_profile(STATE_QOS)  # states in, commands and statuses out
MATCH_WAIT_S = 10.0          # first command: wait this long for the plant's subscription
CROSSRANGE_CHOICES = ("plane", "target")   # profile.crossrange (checked by GuidanceConfig)

_BIG = 1e9
# name -> (low, high, description); ranges are inclusive (rclpy), finer checks in from_params
_RANGES = {
    "vehicle.thrust_n": (1e-6, _BIG, "engine thrust [N]"),
    "vehicle.mass_flow_kgps": (1e-9, 1e6, "engine mass flow [kg/s]"),
    "vehicle.mass_kg": (1e-6, _BIG, "nominal initial mass [kg]"),
    "vehicle.isp_s": (1e-6, 1e5, "specific impulse [s] (reported delta-V only)"),
    "vehicle.dry_mass_kg": (0.0, _BIG, "dry mass [kg]: burning stops there"),
    "site.lat_deg": (-90.0, 90.0, "landing site geodetic latitude [deg]"),
    "site.lon_deg": (-180.0, 360.0, "landing site east longitude [deg]"),
    "profile.mu_m3ps2": (1e13, 1e15, "gravitational parameter [m^3/s^2]"),
    "profile.earth_angle_deg": (-360.0, 360.0, "Greenwich sidereal angle at t=0 [deg]"),
    "targets.ei_altitude_m": (1.0, 1e6, "EI altitude above R_ref [m]"),
    "targets.speed_mps": (1000.0, 12000.0, "set5: EI inertial speed [m/s]"),
    "targets.fpa_deg": (-90.0, 90.0, "set5: EI flight-path angle [deg]"),
    "targets.range_angle_rad": (0.0, 2 * math.pi, "set2/set4: EI range angle [rad]"),
    "limits.crossrange_tol_m": (1e-3, 1e8, "acceptable crossrange at EI [m]"),
    "limits.burn_time_min_s": (1e-6, 1e5, "shortest admissible burn [s]"),
    "limits.burn_time_max_s": (1e-6, 1e5, "longest admissible burn [s]"),
    "limits.search_step_s": (1e-3, 1e5, "manual-coast search step [s]"),
    # operational EI constraints (docs/usable_ei.md; the profile presets them)
    "ei_constraints.ei_range_min_rad": (0.0, math.pi, "EI range window, lower bound [rad]"),
    "ei_constraints.ei_range_max_rad": (0.0, math.pi, "EI range window, upper bound [rad]"),
    "ei_constraints.min_final_coast_s": (0.0, 1e5, "engine off at least this long before EI [s]"),
    "ei_constraints.floor_altitude_m": (0.0, 1e6, "no arc below this altitude before EI [m]"),
}
_CHOICES = {
    "guidance.sequence": SEQUENCE_CHOICES,
    "guidance.gravity": GRAVITY_CHOICES,
    "guidance.mode": MODE_CHOICES,
    "targets.set": SET_NAMES,
    "profile.crossrange": CROSSRANGE_CHOICES,
}


def descriptor(name: str, value) -> ParameterDescriptor:
    d = ParameterDescriptor(description=name)
    if name in _RANGES:
        lo, hi, text = _RANGES[name]
        d.description = text
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif name in _CHOICES:
        d.description = f"one of {', '.join(_CHOICES[name])}"
    return d


def _vec(v):
    return [float(v.x), float(v.y), float(v.z)]


class GuidanceNode(Node):
    """Answers every VehicleState with a ThrustCommand and a GuidanceStatus."""

    def __init__(self, guidance_factory=None, **kwargs):
        super().__init__("guidance_node", **kwargs)
        self._defaults = GuidanceConfig().to_params()
        for name, value in self._defaults.items():
            self.declare_parameter(name, value, descriptor(name, value))
        self.config = GuidanceConfig.from_params(self._overrides(self._current()))
        if guidance_factory is None:
            # imported here: a node run with a test double does not load the planner
            from deorbit_guidance.guidance import make_guidance  # by guidance.mode
            guidance_factory = make_guidance
        self._factory = guidance_factory
        self.guidance = self._factory(self.config)
        self._pending_config = None
        self._matched = False
        self.faults = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.cmd_pub = self.create_publisher(ThrustCommand, COMMAND_TOPIC, QOS)
        self.status_pub = self.create_publisher(GuidanceStatus, STATUS_TOPIC, QOS)
        self.state_sub = self.create_subscription(VehicleState, STATE_TOPIC, self._on_state, QOS)
        self.get_logger().info(
            f"targets {self.config.targets.name}, sequence {self.config.sequence}, "
            f"guidance gravity {self.config.gravity}, profile {self.config.profile.name}, "
            f"site {self.config.site.name} ({self.config.site.lat_deg}, {self.config.site.lon_deg})")

    # --- parameters ----------------------------------------------------------------------
    def _current(self) -> dict:
        return {n: self.get_parameter(n).value for n in self._defaults}

    def _overrides(self, values: dict) -> dict:
        """Parameters that differ from the defaults (from_params applies named presets)."""
        return {k: v for k, v in values.items() if v != self._defaults[k]}

    def _on_set_parameters(self, params):
        values = self._current()
        for prm in params:
            if prm.name not in values:
                continue            # e.g. use_sim_time
            if isinstance(prm.value, float) and not math.isfinite(prm.value):
                return SetParametersResult(successful=False, reason=f"{prm.name} must be finite")
            values[prm.name] = prm.value
        try:
            cfg = GuidanceConfig.from_params(self._overrides(values))
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=f"invalid configuration: {exc}")
        if cfg != self.config:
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
        stamp = msg.header.stamp
        t = stamp_to_s(stamp.sec, stamp.nanosec)
        r, v, m = _vec(msg.position_m), _vec(msg.velocity_mps), float(msg.mass_kg)
        if self._pending_config is not None:
            self.config, self._pending_config = self._pending_config, None
            self.guidance = self._factory(self.config)
        reason = check_state(msg.header.frame_id, r, v, m)
        out = None
        if reason is None:
            out, reason = guidance_step(self.guidance, t, r, v, m)
        cmd = command_from_output(out, t)
        self._wait_for_plant()
        c = ThrustCommand()
        c.header.stamp = self.get_clock().now().to_msg()
        c.header.frame_id = FRAME_ID
        c.engine_on = cmd.engine_on
        c.direction_eci.x, c.direction_eci.y, c.direction_eci.z = cmd.direction
        c.switch_after_s = cmd.switch_after_s
        c.hold_s = cmd.hold_s
        c.plan_id = cmd.plan_id
        c.state_stamp = stamp
        c.valid = cmd.valid
        self.cmd_pub.publish(c)
        self.status_pub.publish(self._status(out, reason, stamp))

    def _status(self, out, reason, stamp) -> GuidanceStatus:
        s = GuidanceStatus()
        s.header.stamp = self.get_clock().now().to_msg()
        s.header.frame_id = FRAME_ID
        s.state_stamp = stamp
        s.targets = self.config.targets.name
        s.sequence = self.config.sequence
        nan = float("nan")
        if out is None:
            self.faults += 1
            self.get_logger().warn(f"FAULT at t={stamp_to_s(stamp.sec, stamp.nanosec):.3f} s: "
                                   f"{reason}", throttle_duration_sec=5.0)
            s.phase = int(Phase.FAULT)
            s.converged = False
            s.reason = str(reason)
            s.ei_time_s = s.ei_altitude_m = s.ei_speed_mps = s.ei_fpa_deg = nan
            s.ei_range_angle_rad = s.ei_crossrange_km = nan
            s.propellant_to_go_kg = s.burn_time_to_go_s = nan
            return s
        s.phase = int(out.phase)
        s.converged = bool(out.converged)
        s.reason = str(out.reason)
        s.iterations = max(0, int(out.iterations)) & 0xFFFFFFFF
        s.solve_time_ms = float(out.solve_time_ms)
        seq = getattr(out, "sequence", None)
        if isinstance(seq, str) and seq:
            s.sequence = seq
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
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
