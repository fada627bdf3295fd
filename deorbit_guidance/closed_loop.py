"""ROS-free closed loop: the same Plant, Guidance and command logic as the ROS 2 nodes.

The sim node (sim_node/node.py) and the guidance node (deorbit_guidance/nodes/guidance_node.py)
are thin wrappers around the helpers here, so that `fly()` - run in one process without DDS -
takes exactly the same steps in the same order as the lockstep DDS run:

    state at t  ->  guidance_step() -> command_from_output()  ->  CommandHolder.offer()
                ->  CommandHolder.controls(t)  ->  Plant.advance(step_s)

Every number that crosses DDS is a float64 (positions, velocities, mass, direction,
switch_after_s) or a stamp that represents the lockstep times exactly (whole seconds for
step_s = 1), so the two runs give the same EI report to round-off.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import time

import numpy as np

from .config import GuidanceConfig
from .constants import R_REF_M

FRAME_ID = "eci"
DIRECTION_UNIT_TOL = 1e-6          # same tolerance as sim_node.plant
EI_KEYS = ("time_s", "altitude_m", "speed_mps", "fpa_deg", "range_angle_rad", "crossrange_km")
DEFAULT_MAX_TIME_S = 24.0 * 3600.0


# --- time stamps --------------------------------------------------------------------------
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


# --- commands ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Command:
    """A ThrustCommand without ROS: answers the state stamped stamp_s."""
    engine_on: bool
    direction: tuple
    switch_after_s: float
    stamp_s: float
    valid: bool = True
    plan_id: int = 0
    hold_s: float = 1.0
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


class CommandHolder:
    """The plant's command logic: accept valid commands, hold the last valid one."""

    def __init__(self):
        self.current: Command | None = None
        self.rejected = 0
        self.last_reason = ""

    def offer(self, cmd: Command) -> str | None:
        reason = check_command(cmd)
        if reason is None:
            self.current = cmd
        else:
            self.rejected += 1
            self.last_reason = reason
        return reason

    def controls(self, t_s: float):
        """(engine_on, direction or None, switch_after_s) for a step starting at t_s.

        A command answers the state at its stamp; held past it, a switch that has already
        happened is applied and the remaining time to a later switch is shortened.
        """
        c = self.current
        if c is None:
            return False, None, -1.0
        on, sw = bool(c.engine_on), float(c.switch_after_s)
        elapsed = t_s - c.stamp_s
        if elapsed > 0.0 and sw >= 0.0:
            if sw <= elapsed:
                on, sw = not on, -1.0
            else:
                sw -= elapsed
        return on, tuple(float(x) for x in c.direction), sw


def command_from_output(out, stamp_s: float) -> Command:
    """The ThrustCommand the guidance node publishes for a GuidanceOutput (None: invalid)."""
    if out is None:
        return Command(False, (1.0, 0.0, 0.0), -1.0, stamp_s, valid=False)
    d = np.asarray(out.direction_eci, dtype=float).reshape(3)
    return Command(bool(out.engine_on), (float(d[0]), float(d[1]), float(d[2])),
                   float(out.switch_after_s), stamp_s, valid=bool(out.valid),
                   plan_id=int(out.plan_id) & 0xFFFFFFFF, hold_s=1.0)


# --- guidance side -------------------------------------------------------------------------
def check_state(frame_id: str, r_m, v_mps, mass_kg) -> str | None:
    """Reason why the guidance must not use a VehicleState, or None if it is usable."""
    if frame_id != FRAME_ID:
        return f"state frame_id {frame_id!r} is not {FRAME_ID!r}"
    vals = (*r_m, *v_mps, mass_kg)
    if not all(math.isfinite(float(c)) for c in vals):
        return "state has non-finite position, velocity or mass"
    if not float(mass_kg) > 0.0:
        return f"state mass_kg must be > 0, got {float(mass_kg)!r}"
    if not math.sqrt(sum(float(c) ** 2 for c in r_m)) > 0.0:
        return "state position is the zero vector"
    return None


def guidance_step(guidance, t_s, r_m, v_mps, mass_kg):
    """Guidance.update, with an exception turned into (None, reason)."""
    try:
        out = guidance.update(float(t_s), np.array(r_m, dtype=float),
                              np.array(v_mps, dtype=float), float(mass_kg))
    except Exception as exc:  # noqa: BLE001 - the loop must survive a guidance failure
        return None, f"guidance update failed: {type(exc).__name__}: {exc}"
    return out, (out.reason if out is not None else "no output")


# --- achieved EI ---------------------------------------------------------------------------
def _geometric_ei(r, v, t_s, r_ref_m=R_REF_M):
    r, v = np.asarray(r, float), np.asarray(v, float)
    rn, vn = float(np.linalg.norm(r)), float(np.linalg.norm(v))
    fpa = math.degrees(math.asin(max(-1.0, min(1.0, float(r @ v) / (rn * vn)))))
    return {"time_s": float(t_s), "altitude_m": rn - r_ref_m, "speed_mps": vn, "fpa_deg": fpa,
            "range_angle_rad": float("nan"), "crossrange_km": float("nan")}


def achieved_ei(r_m, v_mps, t_s, config: GuidanceConfig, target_point) -> dict:
    """EI report for the state reached: the guidance core's ei_report (same keys as solve)."""
    try:
        from .guidance import ei_report
    except ModuleNotFoundError:      # guidance core not installed: geometry only
        return _geometric_ei(r_m, v_mps, t_s, config.profile.r_ref_m)
    tp = None if target_point is None else np.asarray(target_point, float)
    ei = ei_report(np.asarray(r_m, float), np.asarray(v_mps, float), float(t_s), config, tp)
    return {k: float(ei[k]) for k in EI_KEYS}


def report(plant, config, target_point, command_timeouts, wall_time_s, case_name=""):
    """The run report (EI keys + burn/propellant/time totals) of a finished or stopped plant."""
    st = plant.ei_state if plant.ei_state is not None else plant.state
    out = achieved_ei(st.r_m, st.v_mps, st.t_s, config, target_point)
    out.update(burn_time_s=float(plant.total_burn_time_s),
               propellant_kg=float(plant.propellant_used_kg),
               sim_time_s=float(st.t_s), wall_time_s=float(wall_time_s),
               command_timeouts=int(command_timeouts), reached=bool(plant.done),
               mass_kg=float(st.mass_kg), case=case_name)
    return out


# --- the loop --------------------------------------------------------------------------------
def make_plant(config: GuidanceConfig, r_m, v_mps, mass_kg=None, plant_gravity="kepler", t_s=0.0):
    from sim_node.plant import Plant
    return Plant(r_m, v_mps, t_s=t_s, mass_kg=mass_kg, vehicle=config.vehicle,
                 gravity_model=plant_gravity, mu_m3ps2=config.profile.mu_m3ps2)


def fly(config: GuidanceConfig, r_m, v_mps, mass_kg=None, plant_gravity="kepler", step_s=1.0,
        max_time_s=DEFAULT_MAX_TIME_S, progress=None, case_name="", guidance=None) -> dict:
    """Fly the closed loop in-process until EI (or max_time_s); returns the run report.

    progress(t_s, out) is called after each guidance update (out None on a failed update).
    `guidance` may be given (an object with update()/target_point); default make_guidance(config).
    """
    if guidance is None:
        from .shuttle import make_guidance          # Guidance, or ShuttleGuidance for mode 'shuttle'
        guidance = make_guidance(config)
    plant = make_plant(config, r_m, v_mps, mass_kg, plant_gravity)
    holder = CommandHolder()
    wall0 = time.perf_counter()
    t_end = plant.t_s + max_time_s
    target_point = None
    first = True
    while not plant.done and plant.t_s < t_end:
        t = roundtrip_s(plant.t_s)
        r, v, m = plant.r_m, plant.v_mps, plant.mass_kg
        reason = check_state(FRAME_ID, r, v, m)
        out = None
        if reason is None:
            out, reason = guidance_step(guidance, t, r, v, m)
            if first:
                # the achieved EI is measured against the point targeted at the first update
                tp = getattr(guidance, "target_point", None)
                target_point = None if tp is None else np.array(tp, dtype=float)
                first = False
        if progress is not None:
            progress(t, out)
        holder.offer(command_from_output(out, t))
        on, d, sw = holder.controls(plant.t_s)
        plant.advance(step_s, on, d, sw)
    return report(plant, config, target_point, 0,
                  time.perf_counter() - wall0, case_name)
