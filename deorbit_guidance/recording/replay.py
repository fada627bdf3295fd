"""Replay a recorded run against the current guidance code: `deorbit replay BAG`.

Two replays, both ROS-free (the bag is read by `loading.load_recording`; nothing goes over DDS):

open loop     The bag's run configuration (`deorbit_run_config` -> `guidance_params`) rebuilds
              the GuidanceConfig; each recorded VehicleState, in stamp order, is fed to a fresh
              `Guidance` exactly as the guidance node does it (`interfaces.check_state`,
              `GuidanceBase.step`, `command_from_output`), and the command produced is compared
              with the recorded ThrustCommand answering that state (same `state_stamp`):
              engine on/off, valid flag, direction (angle between the two unit vectors) and
              switch_after_s (both "no switch" or within tolerance).
closed loop   `closed_loop.fly` re-flies the case from the bag's first VehicleState (t = 0,
              its position, velocity and mass) with the recorded plant gravity, and the new EI
              report is compared with the recorded EntryInterfaceReport: time, altitude,
              speed, flight-path angle, range angle, crossrange, burn time, propellant, mass
              and whether EI was reached. Where the recorded report has NaN range angle or
              crossrange (a plant that did not get the target) they are computed from the
              recorded EI state with the recorded target point in force at EI and the
              geometry it carries (GuidanceTarget); a bag without GuidanceTarget falls back
              to the target the guidance picks at its first update (said in a note).
target        What was recorded is read, and recomputed only to check it: the recorded
              GuidanceTarget's geometry against the recorded configuration
              (`target.config`: differing fields), its first target point against the one the
              replayed guidance fixes at its first update (`target.first_rad`) and, after the
              closed loop, the one in force at EI against the re-flown guidance's last
              (`target.at_ei_rad`). A mismatch is a REGRESSION row like any other.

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

from deorbit_guidance.closed_loop import DEFAULT_MAX_TIME_S, fly
from deorbit_guidance.ei import achieved_ei
from deorbit_guidance.guidance import make_guidance
from deorbit_guidance.guidance_protocol import GuidanceWrapper
from deorbit_guidance.interfaces import FRAME_ID, check_state, command_from_output
from sim_node.gravity import GRAVITY_MODELS

from .checks import Check, compare_commands, ei_checks
from .errors import ReplayError
from .loading import Recording, State, build_config, load_recording
from .tolerances import DEFAULT_TOLERANCES

MODES = ("both", "open", "closed")


class _Tap(GuidanceWrapper):
    """Wraps a guidance: records each update's inputs and output (for the shared pass)."""

    def __init__(self, guidance):
        super().__init__(guidance)
        self.calls = []
        self.first_target = None           # the target point after the first update that had one

    def update(self, t_s, r_m, v_mps, mass_kg):
        entry = [float(t_s), tuple(float(c) for c in r_m), tuple(float(c) for c in v_mps),
                 float(mass_kg), None]
        self.calls.append(entry)
        out = self.inner.update(t_s, r_m, v_mps, mass_kg)
        entry[4] = out
        if self.first_target is None and self.target_point is not None:
            self.first_target = tuple(float(c) for c in self.target_point)
        return out


def replay_open_loop(rec: Recording, config, tol, tap: Optional[_Tap] = None) -> List[Check]:
    """Feeds the recorded states to a fresh Guidance(config) (or `tap`), compares the commands."""
    g = tap if tap is not None else make_guidance(config)
    produced = []
    for st in rec.states:
        reason = check_state(st.frame_id, st.r, st.v, st.mass_kg)
        out = None
        if reason is None:
            out, _ = g.step(st.t_s, st.r, st.v, st.mass_kg)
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
    g.step(st.t_s, st.r, st.v, st.mass_kg)
    tp = g.target_point
    return None if tp is None else np.array(tp, dtype=float)


def angle_rad(a, b) -> float:
    """Angle between two vectors (nan if either is missing or zero)."""
    if a is None or b is None:
        return float("nan")
    a, b = np.asarray(a, float), np.asarray(b, float)
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na == 0.0 or nb == 0.0:
        return float("nan")
    return float(math.atan2(np.linalg.norm(np.cross(a, b)), float(a @ b)))


def recorded_target(rec: Recording, config, first: State):
    """(target point, measuring config, note) for the recorded EI geometry: the recorded
    GuidanceTarget in force at EI, or (none recorded) the first-update target recomputed."""
    t = rec.target_at_ei
    if t is not None:
        return np.array(t.unit, dtype=float), t.measuring_config(config), ""
    return (target_point(config, first), config,
            "the bag has no GuidanceTarget: the target point is recomputed from the first state")


def target_checks(rec: Recording, config, tol, first_tp=None, last_tp=None) -> List[Check]:
    """The recorded GuidanceTarget against the configuration and the replayed guidance."""
    t0, tei = rec.first_target, rec.target_at_ei
    if t0 is None:
        return []
    diffs = t0.config_differences(config)
    out = [Check("target.config", "recorded", "run config", float(len(diffs)),
                 tol["target.config"], len(diffs) <= tol["target.config"],
                 t_s=t0.t_s, note="; ".join(diffs))]
    for name, rec_t, new in (("target.first_rad", t0, first_tp), ("target.at_ei_rad", tei, last_tp)):
        if rec_t is None or (new is None and name == "target.at_ei_rad"):
            continue
        err = angle_rad(rec_t.unit, new)
        ok = math.isfinite(err) and err <= tol[name]
        note = "" if new is not None else "the replayed guidance fixed no target"
        out.append(Check(name, list(rec_t.unit), None if new is None else list(new), err,
                         tol[name], ok, t_s=rec_t.t_s, note=note))
    return out


def recorded_ei(rec: Recording, config, target_point) -> dict:
    """The recorded EI report in fly()'s keys; NaN range angle / crossrange computed with
    `config` and `target_point` (see recorded_target)."""
    m = rec.ei
    pos = [m.position_m.x, m.position_m.y, m.position_m.z]
    vel = [m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z]
    out = {"time_s": m.time_s, "altitude_m": m.altitude_m, "speed_mps": m.speed_mps,
           "fpa_deg": m.fpa_deg, "range_angle_rad": m.range_angle_rad,
           "crossrange_km": m.crossrange_km, "burn_time_s": m.burn_time_s,
           "propellant_kg": m.propellant_used_kg, "mass_kg": m.mass_kg,
           "reached": bool(m.reached), "command_timeouts": int(m.command_timeouts)}
    if not (math.isfinite(out["range_angle_rad"]) and math.isfinite(out["crossrange_km"])):
        geo = achieved_ei(pos, vel, m.time_s, config.site, config.profile, target_point)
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
    target: List[Check] = field(default_factory=list)
    open_loop_source: str = ""
    notes: List[str] = field(default_factory=list)
    wall_s: Dict[str, float] = field(default_factory=dict)
    replayed_report: Optional[dict] = None

    @property
    def checks(self) -> List[Check]:
        return self.open_loop + self.closed_loop + self.target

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
                "target": [c.as_dict() for c in self.target],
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
        tp, measuring, why = recorded_target(rec, base_config, first)
        if why:
            res.notes.append(why)
        recd = recorded_ei(rec, measuring, tp)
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
        open_tap = None
        if produced is not None:
            res.open_loop = compare_commands(rec, produced, tol)
            res.open_loop_source = ("shared pass: the re-flown states equal the recorded ones "
                                    "bit for bit, so the closed-loop guidance outputs are the "
                                    "open-loop commands")
        else:
            w0 = time.perf_counter()
            open_tap = _Tap(make_guidance(config))
            res.open_loop = replay_open_loop(rec, config, tol, open_tap)
            res.wall_s["open_loop"] = time.perf_counter() - w0
            res.open_loop_source = "separate pass: recorded states fed to a fresh Guidance"
    # the recorded target, recomputed only to check it (the replays above fixed their own)
    if config == base_config:
        src = tap if tap is not None else open_tap
        first_tp = None if src is None else src.first_target
        last_tp = None if tap is None or tap.target_point is None else \
            tuple(float(c) for c in tap.target_point)
        res.target = target_checks(rec, base_config, tol, first_tp, last_tp)
    elif rec.first_target is not None:
        res.notes.append("with overrides the recorded target is not compared with the "
                         "replayed guidance's")
    if rec.first_target is None:
        res.notes.append("no GuidanceTarget recorded: nothing to compare the target with")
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
