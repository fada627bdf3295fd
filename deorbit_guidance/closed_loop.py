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

import math
import time

import numpy as np

from sim_node.engine import CommandHolder

from .config import GuidanceConfig
from .constants import R_REF_M
from .interfaces import FRAME_ID, check_state, command_from_output, roundtrip_s
from .solution import EI_KEYS

DEFAULT_MAX_TIME_S = 24.0 * 3600.0


def guidance_step(guidance, t_s, r_m, v_mps, mass_kg):
    """Guidance.update, with an exception turned into (None, reason)."""
    try:
        out = guidance.update(float(t_s), np.array(r_m, dtype=float),
                              np.array(v_mps, dtype=float), float(mass_kg))
    except Exception as exc:  # the loop must survive a guidance failure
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
def make_plant(config: GuidanceConfig, r_m, v_mps, mass_kg=None, plant_gravity="kepler", t_s=0.0,
               engine_errors=None):
    """The plant; with `engine_errors` (sim_node.engine_errors.EngineErrors) a DispersedPlant."""
    kw = dict(t_s=t_s, mass_kg=mass_kg, vehicle=config.vehicle, gravity_model=plant_gravity,
              mu_m3ps2=config.profile.mu_m3ps2)
    if engine_errors is not None:
        from sim_node.engine_errors import DispersedPlant
        return DispersedPlant(r_m, v_mps, errors=engine_errors, **kw)
    from sim_node.plant import Plant
    return Plant(r_m, v_mps, **kw)


def fly(config: GuidanceConfig, r_m, v_mps, mass_kg=None, plant_gravity="kepler", step_s=1.0,
        max_time_s=DEFAULT_MAX_TIME_S, progress=None, case_name="", guidance=None,
        navigation=None, engine_errors=None) -> dict:
    """Fly the closed loop in-process until EI (or max_time_s); returns the run report.

    progress(t_s, out) is called after each guidance update (out None on a failed update).
    `guidance` may be given (an object with update()/target_point); default make_guidance(config).
    `navigation` (sim_node.navigation.Navigation): the guidance sees navigation.measure() of the
    true state instead of the true state; `engine_errors`: the plant's engine is dispersed.
    """
    if guidance is None:
        from .guidance import make_guidance  # Guidance, or ShuttleGuidance for mode 'shuttle'
        guidance = make_guidance(config)
    plant = make_plant(config, r_m, v_mps, mass_kg, plant_gravity, engine_errors=engine_errors)
    holder = CommandHolder()
    wall0 = time.perf_counter()
    t_end = plant.t_s + max_time_s
    target_point = None
    first = True
    while not plant.done and plant.t_s < t_end:
        t = roundtrip_s(plant.t_s)
        r, v, m = plant.r_m, plant.v_mps, plant.mass_kg
        if navigation is not None:
            r, v, m = navigation.measure(t, r, v, m)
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
