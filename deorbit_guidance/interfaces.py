"""The guidance <-> plant contract, without ROS: topics, QoS, frame, phases, stamps, the
thrust command and the checks both sides apply (docs/interfaces.md is the prose version).

Every node, the in-process loop, the recorder and the replay take these from here, so a
topic name, a phase number or a validity rule is defined once.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from .errors import PlanError

FRAME_ID = "eci"
DIRECTION_UNIT_TOL = 1e-6          # |direction| - 1 accepted in a command
HOLD_S = 1.0                       # a command holds for one plant step

# --- topics (relative names: a node's namespace is prepended) ------------------------------
STATE_TOPIC = "deorbit/vehicle_state"
COMMAND_TOPIC = "deorbit/thrust_command"
STATUS_TOPIC = "deorbit/guidance_status"
EI_TOPIC = "deorbit/entry_interface_report"
TOPIC_TYPES = {
    STATE_TOPIC: "deorbit_msgs/msg/VehicleState",
    COMMAND_TOPIC: "deorbit_msgs/msg/ThrustCommand",
    STATUS_TOPIC: "deorbit_msgs/msg/GuidanceStatus",
    EI_TOPIC: "deorbit_msgs/msg/EntryInterfaceReport",
}


def qualified(topic: str, namespace: str = "/") -> str:
    """Fully qualified name of a relative topic in `namespace` ('/deorbit/vehicle_state')."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{topic.lstrip('/')}"


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain data (nodes turn it into rclpy's QoSProfile)."""
    depth: int
    reliable: bool = True
    transient_local: bool = False


STATE_QOS = QosSpec(depth=10)                        # states, commands, statuses
EI_QOS = QosSpec(depth=1, transient_local=True)      # latched: a late subscriber still sees it
CLOCK_QOS = QosSpec(depth=10)


# --- phases (same numbers as deorbit_msgs/GuidanceStatus PHASE_*) ---------------------------
class Phase(IntEnum):
    IDLE = 0
    MANUAL_COAST = 1
    COAST = 2
    BURN = 3
    FINAL_COAST = 4
    DONE = 5
    FAULT = 6


PHASE_NAMES = {int(p): p.name for p in Phase}


# --- what one guidance cycle outputs ------------------------------------------------------
@dataclass
class GuidanceOutput:
    """One cycle's answer to a state (the ROS-free ThrustCommand + GuidanceStatus)."""
    engine_on: bool = False
    direction_eci: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    switch_after_s: float = -1.0
    valid: bool = False
    phase: Phase = Phase.IDLE
    converged: bool = False
    reason: str = ""
    iterations: int = 0
    solve_time_ms: float = 0.0
    plan_id: int = 0
    arcs: list = field(default_factory=list)          # (kind, start_s from t_s, duration_s)
    ei: Mapping[str, float] | None = None        # solution.EIConditions, time from the state
    propellant_to_go_kg: float = 0.0
    burn_time_to_go_s: float = 0.0



# --- time stamps ----------------------------------------------------------------------------
def s_to_stamp(t_s: float) -> tuple[int, int]:
    """Simulation seconds -> (sec, nanosec) as in builtin_interfaces/Time (t_s >= 0)."""
    sec = math.floor(t_s)
    nsec = int(round((t_s - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return int(sec), nsec


def stamp_to_s(sec: int, nanosec: int) -> float:
    return float(sec) + float(nanosec) * 1e-9


def roundtrip_s(t_s: float) -> float:
    """The time the receiving node sees for a state stamped at t_s."""
    return stamp_to_s(*s_to_stamp(t_s))


# --- the thrust command -----------------------------------------------------------------------
@dataclass(frozen=True)
class Command:
    """A ThrustCommand without ROS: answers the state stamped stamp_s."""
    engine_on: bool
    direction: tuple
    switch_after_s: float
    stamp_s: float
    valid: bool = True
    plan_id: int = 0
    hold_s: float = HOLD_S
    frame_id: str = FRAME_ID


def check_command(cmd: Command) -> str | None:
    """Reason why the plant must reject `cmd`, or None if it is usable."""
    if not cmd.valid:
        return "command flagged invalid by the guidance"
    if cmd.frame_id != FRAME_ID:
        return f"frame_id {cmd.frame_id!r} is not {FRAME_ID!r}"
    vals = (*cmd.direction, cmd.switch_after_s, cmd.stamp_s)
    if len(cmd.direction) != 3 or not all(math.isfinite(float(c)) for c in vals):
        return "non-finite direction, switch_after_s or stamp"
    n = math.sqrt(sum(float(c) * float(c) for c in cmd.direction))
    if abs(n - 1.0) > DIRECTION_UNIT_TOL:
        return f"direction is not a unit vector (|d| = {n:.9g})"
    return None


def command_from_output(out, stamp_s: float) -> Command:
    """The ThrustCommand the guidance publishes for a GuidanceOutput (None: invalid)."""
    if out is None:
        return Command(False, (1.0, 0.0, 0.0), -1.0, stamp_s, valid=False)
    d = [float(x) for x in out.direction_eci]
    return Command(bool(out.engine_on), (d[0], d[1], d[2]), float(out.switch_after_s), stamp_s,
                   valid=bool(out.valid), plan_id=int(out.plan_id) & 0xFFFFFFFF, hold_s=HOLD_S)


# --- the vehicle state ------------------------------------------------------------------------
def check_state(frame_id: str, r_m, v_mps, mass_kg, config=None) -> str | None:
    """Reason why a vehicle state cannot be used, or None: the one state check of the project.

    Always: the frame, 3 + 3 finite components, mass > 0, a non-zero position. With a
    GuidanceConfig also what the planner needs: mass above the dry mass, above EI, bound orbit.
    """
    if frame_id != FRAME_ID:
        return f"state frame_id {frame_id!r} is not {FRAME_ID!r}"
    if len(r_m) != 3 or len(v_mps) != 3:
        return "state must have 3 position and 3 velocity components"
    vals = (*r_m, *v_mps, mass_kg)
    if not all(math.isfinite(float(c)) for c in vals):
        return "state has non-finite position, velocity or mass"
    mass_kg = float(mass_kg)
    if not mass_kg > 0.0:
        return f"state mass_kg must be > 0, got {mass_kg!r}"
    rn = math.sqrt(sum(float(c) ** 2 for c in r_m))
    if not rn > 0.0:
        return "state position is the zero vector"
    if config is None:
        return None
    if mass_kg <= config.vehicle.dry_mass_kg:
        return f"mass {mass_kg} kg is at or below the dry mass {config.vehicle.dry_mass_kg} kg"
    if rn <= config.profile.r_ref_m + config.targets.ei_altitude_m:
        return f"state is at or below EI (altitude {(rn - config.profile.r_ref_m) / 1e3:.1f} km)"
    if 0.5 * sum(float(c) ** 2 for c in v_mps) - config.profile.mu_m3ps2 / rn >= 0:
        return "state is on an escape trajectory (energy >= 0)"
    return None


def require_state(r_m, v_mps, mass_kg, config):
    """(r, v) as float arrays for a guidance core, or PlanError with check_state's reason."""
    r = np.asarray(r_m, float)
    v = np.asarray(v_mps, float)
    if r.shape != (3,) or v.shape != (3,):
        raise PlanError("state must have 3 position and 3 velocity components")
    reason = check_state(FRAME_ID, r, v, mass_kg, config)
    if reason is not None:
        raise PlanError(reason)
    return r, v
