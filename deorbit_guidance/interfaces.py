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
HOLD_S = 1.0                       # a command holds for one plant step (and never longer)
MAX_HOLD_S = 60.0                  # the longest hold the plant accepts (its longest step)

# --- topics (relative names: a node's namespace is prepended) ------------------------------
STATE_TOPIC = "deorbit/vehicle_state"
COMMAND_TOPIC = "deorbit/thrust_command"
STATUS_TOPIC = "deorbit/guidance_status"
EI_TOPIC = "deorbit/entry_interface_report"
TARGET_TOPIC = "deorbit/guidance_target"      # latched: the target point and flown sequence
TOPIC_TYPES = {
    STATE_TOPIC: "deorbit_msgs/msg/VehicleState",
    COMMAND_TOPIC: "deorbit_msgs/msg/ThrustCommand",
    STATUS_TOPIC: "deorbit_msgs/msg/GuidanceStatus",
    EI_TOPIC: "deorbit_msgs/msg/EntryInterfaceReport",
    TARGET_TOPIC: "deorbit_msgs/msg/GuidanceTarget",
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


STATE_QOS = QosSpec(depth=10)                        # states, commands, statuses (subscribed)
EI_QOS = QosSpec(depth=1, transient_local=True)      # latched: a late subscriber still sees it
TARGET_QOS = QosSpec(depth=1, transient_local=True)   # latched, like the EI report

# lockstep with a recorder (`deorbit sim --bag`): the recorder acknowledges the states it has
# written (rosgraph_msgs/Clock: the newest one's stamp, when RECORDED_EVERY_S of sim time past
# the last) and the plant does not run more than its parameter recorder_window_s ahead of that,
# so a recorder slower than the loop, or stopped a while, slows the loop instead of losing
# messages. The loop's publishers (state, /clock, command, status) keep LOOP_PUBLISHED_QOS's
# depth, more than that window of 1-s steps: a reliable reader that falls behind still gets each.
RECORDED_TOPIC = "deorbit/recorded_state"
RECORDED_QOS = QosSpec(depth=1)
RECORDED_EVERY_S = 20.0
RECORDER_WINDOW_S = 200.0
LOOP_PUBLISHED_QOS = QosSpec(depth=256)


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
    stale_s: float = -1.0        # >= 0: the re-solve failed, the plan flown open loop is this old
    # the first plan is infeasible for a reason no retry can change (reason says which):
    # the guidance will not plan again, a loop flying it may stop
    infeasible: bool = False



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


class StampCheck:
    """The guidance side's check of incoming state stamps and sequence numbers.

    `check(t_s, sequence)` returns (answer, note): answer is "new" (plan and answer), "repeat"
    (a duplicated stamp: send the last answer again) or "refuse" (backwards or older than the
    last answered state: answer invalid); note says why, or what else is odd (a gap far from
    the expected cadence, states missed by sequence number: a queue overflow or a loss)."""

    def __init__(self, period_s: float = HOLD_S, cadence_tol: float = 0.5):
        self.period_s, self.cadence_tol = float(period_s), float(cadence_tol)
        self.last_s: float | None = None
        self.last_seq: int | None = None
        self.missed = 0          # states skipped in the sequence numbers
        self.refused = 0         # stamps backwards / older than the last answered
        self.repeated = 0        # duplicated stamps

    def check(self, t_s: float, sequence: int | None = None) -> tuple[str, str]:
        if not math.isfinite(t_s) or t_s < 0.0:
            self.refused += 1
            return "refuse", f"state stamp {t_s!r} is not a finite time >= 0"
        notes = []
        if sequence is not None and self.last_seq is not None and sequence > self.last_seq + 1:
            self.missed += sequence - self.last_seq - 1
            notes.append(f"{sequence - self.last_seq - 1} state(s) missed before this one "
                         f"({self.missed} in all: queue overflow or loss)")
        if sequence is not None:
            self.last_seq = max(sequence, self.last_seq if self.last_seq is not None else sequence)
        last = self.last_s
        if last is not None and t_s == last:
            self.repeated += 1
            return "repeat", "; ".join([f"duplicated state stamp t = {t_s:.3f} s (answered again)"] + notes)
        if last is not None and t_s < last:
            self.refused += 1
            return "refuse", "; ".join([f"state stamp t = {t_s:.3f} s is older than the last answered "
                                        f"t = {last:.3f} s (not planned for)"] + notes)
        if last is not None and abs((t_s - last) - self.period_s) > self.cadence_tol * self.period_s:
            notes.append(f"state {t_s - last:.3f} s after the last one, expected {self.period_s:g} s")
        self.last_s = t_s
        return "new", "; ".join(notes)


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
    """Reason why the plant must reject `cmd`, or None if it is usable. Never raises."""
    if not cmd.valid:
        return "command flagged invalid by the guidance"
    if cmd.frame_id != FRAME_ID:
        return f"frame_id {cmd.frame_id!r} is not {FRAME_ID!r}"
    try:
        if len(cmd.direction) != 3:
            return "direction must have 3 components"
        d = [float(c) for c in cmd.direction]
        vals = (*d, float(cmd.switch_after_s), float(cmd.stamp_s), float(cmd.hold_s))
    except (TypeError, ValueError, OverflowError):
        return "direction, switch_after_s, stamp and hold_s must be numbers"
    if not all(math.isfinite(c) for c in vals):
        return "non-finite direction, switch_after_s, stamp or hold_s"
    if not 0.0 < float(cmd.hold_s) <= MAX_HOLD_S:
        return f"hold_s must be in (0, {MAX_HOLD_S:g}] s, got {float(cmd.hold_s)!r}"
    n = math.sqrt(sum(c * c for c in d))
    if abs(n - 1.0) > DIRECTION_UNIT_TOL:
        return f"direction is not a unit vector (|d| = {n:.9g})"
    return None


def command_from_output(out, stamp_s: float, hold_s: float = HOLD_S) -> Command:
    """The ThrustCommand the guidance publishes for a GuidanceOutput (None: invalid)."""
    if out is None:
        return Command(False, (1.0, 0.0, 0.0), -1.0, stamp_s, valid=False, hold_s=hold_s)
    d = [float(x) for x in out.direction_eci]
    return Command(bool(out.engine_on), (d[0], d[1], d[2]), float(out.switch_after_s), stamp_s,
                   valid=bool(out.valid), plan_id=int(out.plan_id) & 0xFFFFFFFF, hold_s=hold_s)


# --- the vehicle state ------------------------------------------------------------------------
def check_state(frame_id: str, r_m, v_mps, mass_kg, config=None) -> str | None:
    """Reason why a vehicle state cannot be used, or None: the one state check of the project.

    Always: the frame, 3 + 3 finite components, mass > 0, a non-zero position. With a
    GuidanceConfig also what the vehicle can be and the planner needs: mass above the dry
    mass and at most the vehicle's full mass (vehicle.mass_kg), above EI, a bound orbit
    whose apoapsis altitude is within limits.max_apoapsis_altitude_m. Never raises.
    """
    if frame_id != FRAME_ID:
        return f"state frame_id {frame_id!r} is not {FRAME_ID!r}"
    try:
        if len(r_m) != 3 or len(v_mps) != 3:
            return "state must have 3 position and 3 velocity components"
        r = [float(c) for c in r_m]
        v = [float(c) for c in v_mps]
        mass_kg = float(mass_kg)
    except (TypeError, ValueError, OverflowError):
        return "state position, velocity and mass must be numbers"
    if not all(math.isfinite(c) for c in (*r, *v, mass_kg)):
        return "state has non-finite position, velocity or mass"
    if not mass_kg > 0.0:
        return f"state mass_kg must be > 0, got {mass_kg!r}"
    rn = math.sqrt(sum(c * c for c in r))
    if not rn > 0.0:
        return "state position is the zero vector"
    if config is None:
        return None
    veh, lim = config.vehicle, config.limits
    if mass_kg <= veh.dry_mass_kg:
        return f"mass {mass_kg} kg is at or below the dry mass {veh.dry_mass_kg} kg"
    if mass_kg > veh.mass_kg * (1.0 + 1e-12):
        return (f"mass {mass_kg:.6g} kg is above the vehicle's full mass {veh.mass_kg:.6g} kg "
                f"(vehicle.mass_kg)")
    r_ref = config.profile.r_ref_m
    if rn <= r_ref + config.targets.ei_altitude_m:
        return f"state is at or below EI (altitude {(rn - r_ref) / 1e3:.1f} km)"
    mu = config.profile.mu_m3ps2
    v2 = sum(c * c for c in v)
    energy = 0.5 * v2 - mu / rn
    if not energy < 0:
        return "state is on an escape trajectory (energy >= 0)"
    h2 = ((r[1] * v[2] - r[2] * v[1]) ** 2 + (r[2] * v[0] - r[0] * v[2]) ** 2
          + (r[0] * v[1] - r[1] * v[0]) ** 2)
    if not h2 > 0.0:
        return "state has no angular momentum (radial fall)"
    a = -mu / (2.0 * energy)
    ecc = math.sqrt(max(0.0, 1.0 + 2.0 * energy * h2 / (mu * mu)))
    apo_m = a * (1.0 + ecc) - r_ref
    if apo_m > lim.max_apoapsis_altitude_m:
        return (f"apoapsis altitude {apo_m / 1e3:.0f} km is above the limit "
                f"{lim.max_apoapsis_altitude_m / 1e3:.0f} km (limits.max_apoapsis_altitude_m)")
    return None


def require_state(r_m, v_mps, mass_kg, config):
    """(r, v) as float arrays for a guidance core, or PlanError with check_state's reason."""
    reason = check_state(FRAME_ID, r_m, v_mps, mass_kg, config)
    if reason is not None:
        raise PlanError(reason)
    r = np.asarray(r_m, float)
    v = np.asarray(v_mps, float)
    if r.shape != (3,) or v.shape != (3,):
        raise PlanError("state must have 3 position and 3 velocity components")
    return r, v
