"""ROS-free closed loop: the same Plant, Guidance and command logic as the ROS 2 nodes.

The sim node (sim_node/node.py) and the guidance node (deorbit_guidance/nodes/guidance_node.py)
are thin wrappers around the helpers here, so that `fly()` - run in one process without DDS -
takes exactly the same steps in the same order as the lockstep DDS run:

    state at t  ->  guidance.step() -> command_from_output()  ->  CommandHolder.offer()
                ->  step_plant(): the command while fresh (hold_s), else the safe action

Every number that crosses DDS is a float64 (positions, velocities, mass, direction,
switch_after_s) or a stamp that represents the lockstep times exactly (whole seconds for
step_s = 1), so the two runs give the same EI report to round-off.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from sim_node.engine import CommandHolder, step_plant

from .config import GuidanceConfig
from .ei import achieved_ei, achieved_usability
from .interfaces import FRAME_ID, HOLD_S, Command, check_state, command_from_output, roundtrip_s

DEFAULT_MAX_TIME_S = 24.0 * 3600.0




# --- the verdict -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Tolerances:
    """How close the achieved EI must be to the targets for a run to be ok (the defaults are
    the validation's, for the functional sets: γ*(Θ), V*(Θ) at the achieved range angle)."""
    fpa_deg: float = 0.02
    speed_mps: float = 2.0

    def __post_init__(self):
        for name in ("fpa_deg", "speed_mps"):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ValueError(f"tolerance {name} must be a finite number > 0, got {val!r}")


DEFAULT_TOLERANCES = Tolerances()


def verdict(rep: dict, config: GuidanceConfig, tolerances: Tolerances = DEFAULT_TOLERANCES) -> dict:
    """{"ok", "reasons", "fpa_err_deg", "speed_err_mps"} of a run report: ok when EI was
    reached within the tolerances of the targets (targets.TargetSpec.ei_errors) and the
    crossrange limit, with no command timeout during a burn, the guidance answering to the
    end and, for a recorded run, every state in its bags (`recording`: a gap names its sim
    seconds). `reasons` lists the failed checks, or what was met when ok."""
    failed: list[str] = []
    met: list[str] = []
    fe = se = None
    if rep.get("infeasible"):
        failed.append(f"stopped: {rep['infeasible']}")
    if not rep.get("reached"):
        failed.append(f"EI not reached (stopped at t = {rep.get('sim_time_s', float('nan')):.0f} s)")
    else:
        fe, se = config.targets.ei_errors(rep["fpa_deg"], rep["speed_mps"], rep.get("range_angle_rad", math.nan))
        for name, err, tol, unit in (("flight-path angle", fe, tolerances.fpa_deg, "deg"),
                                     ("speed", se, tolerances.speed_mps, "m/s")):
            if err is None:
                continue
            text = f"EI {name} error {err:+.4g} {unit} (tolerance {tol:g} {unit})"
            (met if abs(err) <= tol else failed).append(text)
        cr = rep.get("crossrange_km", math.nan)
        if cr is not None and math.isfinite(cr):
            lim = config.limits.crossrange_tol_m / 1e3
            (met if cr <= lim else failed).append(f"EI crossrange {cr:.1f} km (limit {lim:.0f} km)")
    burning = int(rep.get("timeouts_burning", 0) or 0)
    if burning:
        failed.append(f"{burning} command timeout(s) during a burn (safe action: {rep.get('safe_action', 'engine_off')})")
    else:
        met.append("no command timeout during a burn")
    if rep.get("usable") is False:
        failed.append("EI not usable: " + "; ".join(rep.get("usable_reasons") or ()))
    rec = rep.get("recording")          # the bags' coverage of the states (recording.coverage)
    if rec:
        (failed if rec.get("states_missing") else met).append(rec["reason"])
    alive = rep.get("guidance_alive")
    if alive is False:
        failed.append("guidance not answering at the end of the run" +
                      (f" ({rep['guidance_reason']})" if rep.get("guidance_reason") else ""))
    elif alive:
        met.append("guidance alive to the end")
    return {"ok": not failed, "reasons": failed if failed else met,
            "fpa_err_deg": fe, "speed_err_mps": se}


def report(plant, config, target_point, command_timeouts, wall_time_s, case_name="", counts=None,
           guidance_alive=None, guidance_reason="", tolerances: Tolerances | None = None, infeasible=""):
    """The run report of a finished or stopped plant: EI keys, burn/propellant/time totals and
    the usable-EI verdict (`usable`, `usable_reasons`, `final_coast_s`,
    `min_altitude_before_ei_m`, the window). With `counts` (CommandHolder.counts()) it also
    carries the timeouts by phase and the run's verdict (`ok`, `verdict`). `infeasible`: why
    the run was ended at a first plan no retry can make (GuidanceOutput.infeasible)."""
    st = plant.ei_state if plant.ei_state is not None else plant.state
    out = achieved_ei(st.r_m, st.v_mps, st.t_s, config.site, config.profile, target_point)
    u, final_coast = achieved_usability(out, plant.last_cutoff_s, plant.min_radius_m, config.profile.r_ref_m,
                                        config.ei_constraints, config.limits.crossrange_tol_m)
    out.update(burn_time_s=float(plant.total_burn_time_s),
               propellant_kg=float(plant.propellant_used_kg),
               sim_time_s=float(st.t_s), wall_time_s=float(wall_time_s),
               command_timeouts=int(command_timeouts), reached=bool(plant.done),
               mass_kg=float(st.mass_kg), case=case_name,
               usable=bool(u.usable and plant.done), usable_reasons=list(u.reasons),
               final_coast_s=float(final_coast), min_altitude_before_ei_m=float(u.min_altitude_before_ei_m),
               ei_range_min_rad=float(u.ei_range_min_rad), ei_range_max_rad=float(u.ei_range_max_rad))
    if infeasible:
        out["infeasible"] = infeasible
    if counts is not None:
        out.update(counts)
        out["guidance_alive"] = guidance_alive
        out["guidance_reason"] = guidance_reason
        v = verdict(out, config, tolerances or DEFAULT_TOLERANCES)
        out["ok"] = v["ok"]
        out["verdict"] = v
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
        safe_action="engine_off", tolerances: Tolerances | None = None, answer=None,
        navigation=None, engine_errors=None) -> dict:
    """Fly the closed loop in-process until EI (or max_time_s); returns the run report
    with the command timeouts by phase and the verdict (`ok`, `verdict`).

    progress(t_s, out) is called after each guidance update (out None on a failed update).
    `guidance` may be given (an object with update()/target_point); default make_guidance(config).
    The plant obeys a command for its hold_s and never longer (sim_node.engine), so step_s
    may not exceed the hold (interfaces.HOLD_S). `answer(t_s, command)` may replace, drop (None) or add to (a list,
    offered in order) the command answering the state at t_s: a fault injector.
    `navigation` (sim_node.navigation.Navigation): the guidance sees navigation.measure() of the
    true state instead of the true state; `engine_errors`: the plant's engine is dispersed.
    """
    if not (step_s > 0.0 and step_s <= HOLD_S + 1e-12):
        raise ValueError(f"step_s must be in (0, {HOLD_S:g}] s (a command holds for {HOLD_S:g} s), got {step_s!r}")
    if guidance is None:
        from .guidance import make_guidance  # Guidance, or ShuttleGuidance for mode 'shuttle'
        guidance = make_guidance(config)
    plant = make_plant(config, r_m, v_mps, mass_kg, plant_gravity, engine_errors=engine_errors)
    holder = CommandHolder(safe_action)
    wall0 = time.perf_counter()
    t_end = plant.t_s + max_time_s
    target_point = None
    first = True
    reason: str | None = ""
    infeasible = ""
    while not plant.done and plant.t_s < t_end:
        t = roundtrip_s(plant.t_s)
        r, v, m = plant.r_m, plant.v_mps, plant.mass_kg
        if navigation is not None:
            r, v, m = navigation.measure(t, r, v, m)
        reason = check_state(FRAME_ID, r, v, m)
        out = None
        if reason is None:
            out, reason = guidance.step(t, r, v, m)
            if first:
                # the achieved EI is measured against the point targeted at the first update
                tp = guidance.target_point
                target_point = None if tp is None else np.array(tp, dtype=float)
                first = False
        if progress is not None:
            progress(t, out)
        if out is not None and out.infeasible:    # no retry can change it: end the run
            infeasible = out.reason
            break
        cmd = command_from_output(out, t)
        cmds = [cmd] if answer is None else answer(t, cmd)
        for c in ([] if cmds is None else [cmds] if isinstance(cmds, Command) else cmds):
            holder.offer(c)
        step_plant(plant, holder, step_s)
    if target_point is None:
        tp = guidance.target_point
        target_point = None if tp is None else np.array(tp, dtype=float)
    alive = None if infeasible else bool(holder.last_step_fresh)     # ended by the guidance itself
    out = report(plant, config, target_point, holder.command_timeouts,
                 time.perf_counter() - wall0, case_name, counts=holder.counts(),
                 guidance_alive=alive, guidance_reason="" if alive is not False else (reason or holder.last_reason),
                 tolerances=tolerances, infeasible=infeasible)
    out.update(guidance.plan_summary())
    return out

