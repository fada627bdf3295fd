"""Replay a recorded run against the current guidance code: `deorbit replay BAG`.

Two replays, both ROS-free (the bag is read by `loading.load_recording`; nothing goes over DDS):

open loop     The bag's run configuration (`deorbit_run_config` -> `guidance_params`) rebuilds
              the GuidanceConfig; each recorded VehicleState, in stamp order, is fed to a fresh
              `Guidance` exactly as the guidance node does it (`interfaces.check_state`,
              `guidance_step`, `command_from_output`), and the command produced is compared
              with the recorded ThrustCommand answering that state (same `state_stamp`):
              engine on/off, valid flag, direction (angle between the two unit vectors) and
              switch_after_s (both "no switch" or within tolerance).
closed loop   `closed_loop.fly` re-flies the case from the bag's first VehicleState (t = 0,
              its position, velocity and mass) with the recorded plant gravity, and the new EI
              report is compared with the recorded EntryInterfaceReport: time, altitude,
              speed, flight-path angle, range angle, crossrange, burn time, propellant, mass
              and whether EI was reached. The sim node records NaN for range angle and
              crossrange (it does not know the target); they are then computed from the
              recorded EI position/velocity with the recorded configuration and the target
              point the guidance picks at its first update -- as `deorbit sim` reports them.

Shared pass: with both replays asked for, the closed loop runs first with the guidance
tapped; if every state it fed the guidance is bit-for-bit the recorded one (the normal case:
lockstep DDS and in-process give the same trajectory), the open-loop commands ARE the tapped
outputs (Guidance is deterministic given its inputs) and no second pass is needed. Otherwise
(or with separate=True) the open loop runs on its own. The comparisons are in `checks`,
the text in `formatting`.

Tolerances: `tolerances.DEFAULT_TOLERANCES` (absolute, per quantity), a YAML file and
NAME=VALUE items (`tolerances.load_tolerances`). Guidance parameter overrides
(`loading.parse_overrides`, flat GuidanceConfig names, e.g. `targets.gamma_offset_deg=-4.50`)
are applied on top of the recorded ones, to test a patched configuration.

Bad input (missing/unfinished bag, wrong message types, no run configuration, bad
overrides or tolerances) raises ReplayError; `deorbit replay` maps it to exit 2.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from deorbit_guidance.closed_loop import DEFAULT_MAX_TIME_S, achieved_ei, fly, guidance_step
from deorbit_guidance.guidance import make_guidance
from deorbit_guidance.interfaces import FRAME_ID, check_state, command_from_output
from sim_node.gravity import GRAVITY_MODELS

from .checks import Check, compare_commands, ei_checks
from .errors import ReplayError
from .loading import Recording, State, build_config, load_recording
from .tolerances import DEFAULT_TOLERANCES

MODES = ("both", "open", "closed")


class _Tap:
    """Wraps a Guidance: records each update's inputs and output (for the shared pass)."""

    def __init__(self, guidance):
        self.guidance = guidance
        self.calls = []

    @property
    def target_point(self):
        return getattr(self.guidance, "target_point", None)

    def update(self, t_s, r_m, v_mps, mass_kg):
        entry = [float(t_s), tuple(float(c) for c in r_m), tuple(float(c) for c in v_mps),
                 float(mass_kg), None]
        self.calls.append(entry)
        out = self.guidance.update(t_s, r_m, v_mps, mass_kg)
        entry[4] = out
        return out


def replay_open_loop(rec: Recording, config, tol) -> List[Check]:
    """Feeds the recorded states to a fresh Guidance(config), compares the commands."""
    g = make_guidance(config)
    produced = []
    for st in rec.states:
        reason = check_state(st.frame_id, st.r, st.v, st.mass_kg)
        out = None
        if reason is None:
            out, _ = guidance_step(g, st.t_s, st.r, st.v, st.mass_kg)
        produced.append(command_from_output(out, st.t_s))
    return compare_commands(rec, produced, tol)


def shared_commands(rec: Recording, tap: _Tap):
    """The open-loop commands from the closed-loop pass, if its inputs were the recorded ones."""
    if len(tap.calls) != len(rec.states):
        return None
    out = []
    for st, (t, r, v, m, res) in zip(rec.states, tap.calls, strict=False):
        if (st.frame_id != FRAME_ID or t != st.t_s or r != tuple(st.r) or v != tuple(st.v)
                or m != st.mass_kg):
            return None
        out.append(command_from_output(res, t))
    return out


def _start_of(rec: Recording, first: State):
    """(r0, v0, mass) the closed loop starts from: the first recorded state, or for a
    Monte Carlo run (run config 'dispersions') the plant's true initial state it records."""
    d = rec.run_config.get("dispersions")
    if isinstance(d, dict):
        x = list(d["initial_state"])
        return x[:3], x[3:], float(d["mass_kg"])
    return list(first.r), list(first.v), first.mass_kg


def _dispersions_of(rec: Recording) -> dict:
    """fly()'s navigation / engine_errors of a recorded Monte Carlo run ({} for a nominal run):
    the same draws from the recorded dispersion YAML and run seed."""
    d = rec.run_config.get("dispersions")
    if not isinstance(d, dict):
        return {}
    from sim_node.dispersions import DispersionError, draw, parse_spec
    from sim_node.engine_errors import EngineErrors
    from sim_node.navigation import Navigation
    try:
        spec = parse_spec(str(d["yaml"]), "recorded dispersions")
        seed = int(d["seed"])
    except (DispersionError, KeyError, ValueError) as exc:
        raise ReplayError(f"{rec.bag_dir}: unusable recorded dispersions: {exc}") from None
    draws = draw(spec, seed)
    return {"navigation": Navigation.from_draws(spec.nav_process, draws, seed),
            "engine_errors": EngineErrors.from_draws(draws)}


def target_point(config, st: State):
    """The target point a fresh guidance picks at its first update from `st` (None: none)."""
    g = make_guidance(config)
    guidance_step(g, st.t_s, st.r, st.v, st.mass_kg)
    tp = getattr(g, "target_point", None)
    return None if tp is None else np.array(tp, dtype=float)


def recorded_ei(rec: Recording, config, target_point) -> dict:
    """The recorded EI report in fly()'s keys; NaN range angle / crossrange recomputed."""
    m = rec.ei
    pos = [m.position_m.x, m.position_m.y, m.position_m.z]
    vel = [m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z]
    out = {"time_s": m.time_s, "altitude_m": m.altitude_m, "speed_mps": m.speed_mps,
           "fpa_deg": m.fpa_deg, "range_angle_rad": m.range_angle_rad,
           "crossrange_km": m.crossrange_km, "burn_time_s": m.burn_time_s,
           "propellant_kg": m.propellant_used_kg, "mass_kg": m.mass_kg,
           "reached": bool(m.reached), "command_timeouts": int(m.command_timeouts)}
    if not (math.isfinite(out["range_angle_rad"]) and math.isfinite(out["crossrange_km"])):
        geo = achieved_ei(pos, vel, m.time_s, config, target_point)
        for k in ("range_angle_rad", "crossrange_km"):
            if not math.isfinite(out[k]):
                out[k] = geo[k]
    return {k: (float(v) if isinstance(v, float) else v) for k, v in out.items()}


@dataclass
class ReplayResult:
    bag: str
    case: str
    plant_gravity: str
    overrides: dict
    tolerances: dict
    mode: str
    states: int
    open_loop: List[Check] = field(default_factory=list)
    closed_loop: List[Check] = field(default_factory=list)
    open_loop_source: str = ""
    notes: List[str] = field(default_factory=list)
    wall_s: Dict[str, float] = field(default_factory=dict)
    replayed_report: Optional[dict] = None

    @property
    def checks(self) -> List[Check]:
        return self.open_loop + self.closed_loop

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def failed(self) -> List[str]:
        return [c.quantity for c in self.checks if not c.ok]

    def as_dict(self) -> dict:
        return {"bag": self.bag, "case": self.case, "plant_gravity": self.plant_gravity,
                "mode": self.mode, "overrides": self.overrides, "tolerances": self.tolerances,
                "states": self.states, "ok": self.ok, "verdict": "ok" if self.ok else "REGRESSION",
                "failed": self.failed, "open_loop_source": self.open_loop_source,
                "open_loop": [c.as_dict() for c in self.open_loop],
                "closed_loop": [c.as_dict() for c in self.closed_loop],
                "notes": self.notes, "wall_s": self.wall_s}


def replay(bag_dir, overrides: Optional[dict] = None, tolerances: Optional[dict] = None,
           mode: str = "both", separate: bool = False,
           until_s: Optional[float] = None) -> ReplayResult:
    """Replays a bag (see the module doc). Raises ReplayError for a bad bag or input.

    until_s: open loop only, compare the commands for the states with t <= until_s (a prefix
    of the run: the guidance is stateful, so the replay always starts at the first state)."""
    if mode not in MODES:
        raise ReplayError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    tol = dict(DEFAULT_TOLERANCES)
    tol.update(tolerances or {})
    overrides = dict(overrides or {})
    if until_s is not None:
        if mode != "open":
            raise ReplayError("--until-s needs --mode open (the closed loop flies to EI)")
        if not (math.isfinite(until_s) and until_s >= 0.0):
            raise ReplayError(f"--until-s must be finite and >= 0, got {until_s}")
    rec = load_recording(bag_dir, need_ei=mode != "open")
    if until_s is not None:
        rec.states = [s for s in rec.states if s.t_s <= until_s + 1e-9]
        if not rec.states:
            raise ReplayError(f"no recorded state at or before t={until_s:g} s")
    base_config = build_config(rec.guidance_params)
    config = build_config(rec.guidance_params, overrides) if overrides else base_config
    res = ReplayResult(str(bag_dir), rec.case, rec.plant_gravity, overrides, tol, mode,
                       len(rec.states))
    if rec.plant_gravity not in GRAVITY_MODELS:
        raise ReplayError(f"{bag_dir}: recorded plant_gravity {rec.plant_gravity!r} is not one "
                          f"of {', '.join(GRAVITY_MODELS)}")

    tap = None
    if mode in ("both", "closed"):
        first = rec.states[0]
        if first.t_s != 0.0:
            raise ReplayError(f"{bag_dir}: the first recorded state is at t={first.t_s:.3f} s, "
                              f"not 0: the recording missed the start of the run")
        recd_t = float(rec.ei.time_s)
        max_t = (recd_t + max(600.0, 0.25 * recd_t)) if math.isfinite(recd_t) and recd_t > 0 \
            else DEFAULT_MAX_TIME_S
        tap = _Tap(make_guidance(config))
        w0 = time.perf_counter()
        new = fly(config, *_start_of(rec, first), rec.plant_gravity,
                  max_time_s=max_t, case_name=rec.case, guidance=tap, **_dispersions_of(rec))
        res.wall_s["closed_loop"] = time.perf_counter() - w0
        if isinstance(rec.run_config.get("dispersions"), dict):
            res.notes.append("Monte Carlo run: the closed loop starts from the recorded true initial "
                             "state with the recorded dispersions (navigation and engine errors of "
                             f"run seed {rec.run_config['dispersions'].get('seed')})")
        res.replayed_report = new
        if config == base_config:
            tp = tap.target_point
            tp = None if tp is None else np.array(tp, dtype=float)
        else:
            tp = target_point(base_config, first)
        recd = recorded_ei(rec, base_config, tp)
        res.closed_loop = ei_checks(recd, new, tol)
        # the re-flown EI against the operational constraints (ei_constraints, docs/usable_ei.md):
        # an EI the entry vehicle cannot fly is a failed replay whatever the bag recorded
        if "usable" in new:
            why = "; ".join(new.get("usable_reasons") or [])
            res.closed_loop.append(Check("ei.usable", None, bool(new["usable"]), float(not new["usable"]), 0.0,
                                         bool(new["usable"]), note=why))
        if recd["command_timeouts"]:
            res.notes.append(f"the recorded run had {recd['command_timeouts']} command "
                             f"timeout(s): the plant held commands, so the re-flown run may "
                             f"differ for that reason")
        if not recd["reached"]:
            res.notes.append("the recorded run did not reach EI")

    if mode in ("both", "open"):
        produced = None
        if tap is not None and not separate:
            produced = shared_commands(rec, tap)
        if produced is not None:
            res.open_loop = compare_commands(rec, produced, tol)
            res.open_loop_source = ("shared pass: the re-flown states equal the recorded ones "
                                    "bit for bit, so the closed-loop guidance outputs are the "
                                    "open-loop commands")
        else:
            w0 = time.perf_counter()
            res.open_loop = replay_open_loop(rec, config, tol)
            res.wall_s["open_loop"] = time.perf_counter() - w0
            res.open_loop_source = "separate pass: recorded states fed to a fresh Guidance"
    for c in res.open_loop:
        if c.quantity == "command.count" and c.note:
            res.notes.append(c.note)
    missing = rec.missing_states() if until_s is None else 0
    if until_s is not None:
        res.notes.append(f"open loop limited to the {len(rec.states)} states with "
                         f"t <= {until_s:g} s")
    if missing:
        res.notes.append(f"the bag lacks {missing} of the run's vehicle states (the recorder "
                         f"dropped them): the open loop compares the states it has")
    return res
