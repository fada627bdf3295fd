"""Replay a recorded run against the current guidance code: `deorbit replay BAG`.

Two replays, both ROS-free (the bag is read with `reader.read_bag`; nothing goes over DDS):

open loop     The bag's run configuration (`deorbit_run_config` -> `guidance_params`) rebuilds
              the GuidanceConfig; each recorded VehicleState, in stamp order, is fed to a fresh
              `Guidance` exactly as the guidance node does it (`closed_loop.check_state`,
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
(or with --separate) the open loop runs on its own.

Tolerances (absolute; YAML file `--tolerances FILE` with a flat mapping of the names below,
and/or `--tol NAME=VALUE`, flags win):

    command.direction_deg      1e-4   deg   angle between recorded and replayed direction
    command.switch_after_s     0.01   s     switch time within the hold interval
    command.engine_on          0      -     engine on/off mismatches allowed
    command.valid              0      -     valid-flag mismatches allowed
    ei.time_s                  0.1    s
    ei.altitude_m              1.0    m
    ei.speed_mps               0.01   m/s
    ei.fpa_deg                 1e-4   deg
    ei.range_angle_rad         1.745e-6 rad (1e-4 deg)
    ei.crossrange_km           0.001  km (1 m)
    ei.burn_time_s             0.1    s
    ei.propellant_kg           0.01   kg
    ei.mass_kg                 0.01   kg

`--set key=value` (repeatable) overrides guidance parameters (flat GuidanceConfig names, e.g.
`targets.gamma_offset_deg=-4.50`) on top of the recorded ones, to test a patched configuration.

Exit codes: 0 all within tolerance, 1 regression (a diff table on stdout, or the JSON with
"ok": false), 2 bad input: missing/unfinished bag (run `deorbit bag repair`), wrong message
types, no run configuration, bad --set / tolerances.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

STATE_TOPIC = "/deorbit/vehicle_state"
COMMAND_TOPIC = "/deorbit/thrust_command"
EI_TOPIC = "/deorbit/entry_interface_report"
STATUS_TOPIC = "/deorbit/guidance_status"
EXPECTED_TYPES = {STATE_TOPIC: "VehicleState", COMMAND_TOPIC: "ThrustCommand",
                  EI_TOPIC: "EntryInterfaceReport", STATUS_TOPIC: "GuidanceStatus"}

DEFAULT_TOLERANCES: Dict[str, float] = {
    "command.direction_deg": 1e-4,
    "command.switch_after_s": 0.01,
    "command.engine_on": 0.0,
    "command.valid": 0.0,
    "ei.time_s": 0.1,
    "ei.altitude_m": 1.0,
    "ei.speed_mps": 0.01,
    "ei.fpa_deg": 1e-4,
    "ei.range_angle_rad": math.radians(1e-4),
    "ei.crossrange_km": 0.001,
    "ei.burn_time_s": 0.1,
    "ei.propellant_kg": 0.01,
    "ei.mass_kg": 0.01,
}
UNITS = {"command.direction_deg": "deg", "command.switch_after_s": "s", "command.engine_on": "",
         "command.valid": "", "command.count": "", "ei.reached": "", "ei.time_s": "s",
         "ei.altitude_m": "m", "ei.speed_mps": "m/s", "ei.fpa_deg": "deg",
         "ei.range_angle_rad": "rad", "ei.crossrange_km": "km", "ei.burn_time_s": "s",
         "ei.propellant_kg": "kg", "ei.mass_kg": "kg"}
# closed-loop quantities: (check name, key in the fly() report)
EI_QUANTITIES = (("ei.time_s", "time_s"), ("ei.altitude_m", "altitude_m"),
                 ("ei.speed_mps", "speed_mps"), ("ei.fpa_deg", "fpa_deg"),
                 ("ei.range_angle_rad", "range_angle_rad"), ("ei.crossrange_km", "crossrange_km"),
                 ("ei.burn_time_s", "burn_time_s"), ("ei.propellant_kg", "propellant_kg"),
                 ("ei.mass_kg", "mass_kg"))
MODES = ("both", "open", "closed")


class ReplayError(Exception):
    """The bag (or the replay input) cannot be used: exit 2, one line."""


# --------------------------------------------------------------------------------------------
# the recording

@dataclass
class State:
    t_s: float
    stamp: tuple
    frame_id: str
    r: tuple
    v: tuple
    mass_kg: float
    engine_on: bool


@dataclass
class Recording:
    bag_dir: Path
    run_config: Dict[str, object]          # decoded (JSON values parsed)
    guidance_params: Dict[str, object]
    states: List[State]
    commands: Dict[tuple, list]            # state_stamp (sec, nanosec) -> [ThrustCommand]
    ei: Optional[object]                   # EntryInterfaceReport or None
    statuses: List[object] = field(default_factory=list)

    @property
    def case(self) -> str:
        return str(self.run_config.get("case", ""))

    @property
    def plant_gravity(self) -> str:
        return str(self.run_config.get("plant_gravity", "kepler"))

    def missing_states(self) -> int:
        """States the recorder did not get: lockstep states come every step_s from t = 0
        until EI (the last one is the state before the EI crossing)."""
        step = float(self.run_config.get("step_s", 1.0) or 1.0)
        end = self.ei.time_s if self.ei is not None else self.states[-1].t_s
        expected = int(math.floor(end / step + 1e-9)) + 1
        return max(0, expected - len(self.states))

    def unanswered_states(self) -> int:
        return sum(1 for s in self.states if not self.commands.get(s.stamp))


def _decode(value: str):
    try:
        return json.loads(value)
    except (TypeError, ValueError):
        return value


def load_recording(bag_dir, need_ei: bool = True) -> Recording:
    """Reads a bag; ReplayError for a missing/unfinished/garbage bag, wrong types, no config."""
    from .bagfile import BagError, RUN_CONFIG_RECORD
    from .reader import read_bag, read_metadata
    from deorbit_guidance.interfaces import stamp_to_s

    bag = Path(bag_dir)
    if not bag.exists():
        raise ReplayError(f"{bag}: no such bag directory")
    try:
        meta = read_metadata(bag)
        messages = list(read_bag(bag, topics=list(EXPECTED_TYPES)))
    except BagError as exc:
        raise ReplayError(str(exc)) from None
    except Exception as exc:  # noqa: BLE001 - garbage inside a file that starts like MCAP
        raise ReplayError(f"{bag}: cannot read the bag ({type(exc).__name__}: {exc}); if the "
                          f"recorder was killed, run 'deorbit bag repair {bag}'") from None
    if RUN_CONFIG_RECORD not in meta:
        raise ReplayError(f"{bag}: no '{RUN_CONFIG_RECORD}' metadata record (not recorded by "
                          f"'deorbit sim --bag'?): cannot rebuild the guidance configuration")
    run_config = {k: _decode(v) for k, v in meta[RUN_CONFIG_RECORD].items()}
    params = run_config.get("guidance_params")
    if not isinstance(params, dict):
        raise ReplayError(f"{bag}: run configuration has no 'guidance_params' object")

    states, commands, ei, statuses = [], {}, None, []
    for topic, _log_ns, msg in messages:
        want = EXPECTED_TYPES[topic]
        got = type(msg).__name__
        if got != want or not type(msg).__module__.startswith("deorbit_msgs"):
            raise ReplayError(f"{bag}: topic {topic} holds {type(msg).__module__}.{got}, "
                              f"expected deorbit_msgs/msg/{want}")
        if topic == STATE_TOPIC:
            st = msg.header.stamp
            states.append(State(stamp_to_s(st.sec, st.nanosec), (st.sec, st.nanosec),
                                msg.header.frame_id,
                                (msg.position_m.x, msg.position_m.y, msg.position_m.z),
                                (msg.velocity_mps.x, msg.velocity_mps.y, msg.velocity_mps.z),
                                float(msg.mass_kg), bool(msg.engine_on)))
        elif topic == COMMAND_TOPIC:
            key = (msg.state_stamp.sec, msg.state_stamp.nanosec)
            commands.setdefault(key, []).append(msg)
        elif topic == EI_TOPIC:
            if ei is None:
                ei = msg
        else:
            statuses.append(msg)
    if not states:
        raise ReplayError(f"{bag}: no {STATE_TOPIC} messages")
    states.sort(key=lambda s: s.stamp)
    if need_ei and ei is None:
        raise ReplayError(f"{bag}: no {EI_TOPIC} message (the run did not finish?)")
    return Recording(bag, run_config, params, states, commands, ei, statuses)


# --------------------------------------------------------------------------------------------
# configuration and tolerances

def parse_overrides(items) -> Dict[str, object]:
    """['key=value', ...] -> typed flat parameters (types of the GuidanceConfig defaults)."""
    from deorbit_guidance.config import GuidanceConfig
    defaults = GuidanceConfig().to_params()
    out: Dict[str, object] = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key:
            raise ReplayError(f"--set needs key=value, got {item!r}")
        if key not in defaults:
            raise ReplayError(f"--set: unknown guidance parameter {key!r}; known: "
                              f"{', '.join(sorted(defaults))}")
        kind = type(defaults[key])
        if kind is float:
            try:
                val = float(text)
            except ValueError:
                raise ReplayError(f"--set {key}: not a number: {text!r}") from None
            if not math.isfinite(val):
                raise ReplayError(f"--set {key}: must be finite, got {text!r}")
            out[key] = val
        else:
            out[key] = text
    return out


def build_config(guidance_params: dict, overrides: Optional[dict] = None):
    """GuidanceConfig of the recorded parameters with `overrides` applied on top.

    Built like the guidance node builds it: from the parameters that differ from the
    defaults (so named presets apply the same way)."""
    from deorbit_guidance.config import ConfigError, GuidanceConfig
    defaults = GuidanceConfig().to_params()
    params = {k: v for k, v in guidance_params.items() if k not in defaults or v != defaults[k]}
    params.update(overrides or {})
    try:
        return GuidanceConfig.from_params(params)
    except ConfigError as exc:
        raise ReplayError(f"guidance configuration: {exc}") from None


def load_tolerances(path=None, items=None) -> Dict[str, float]:
    """Defaults, then a YAML file (flat mapping name: value), then NAME=VALUE items."""
    tol = dict(DEFAULT_TOLERANCES)

    def put(name, value, where):
        name = str(name).strip()
        if name not in DEFAULT_TOLERANCES:
            raise ReplayError(f"{where}: unknown tolerance {name!r}; known: "
                              f"{', '.join(DEFAULT_TOLERANCES)}")
        try:
            val = float(value)
        except (TypeError, ValueError):
            raise ReplayError(f"{where}: tolerance {name} must be a number, got {value!r}") \
                from None
        if not (math.isfinite(val) and val >= 0.0):
            raise ReplayError(f"{where}: tolerance {name} must be finite and >= 0, got {val}")
        tol[name] = val

    if path:
        import yaml
        p = Path(path)
        if not p.is_file():
            raise ReplayError(f"--tolerances {path}: no such file")
        try:
            data = yaml.safe_load(p.read_text(encoding="utf-8"))
        except yaml.YAMLError as exc:
            raise ReplayError(f"--tolerances {path}: invalid YAML ({exc})".splitlines()[0]) \
                from None
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ReplayError(f"--tolerances {path}: must be a mapping of name: value")
        for k, v in data.items():
            put(k, v, f"--tolerances {path}")
    for item in items or ():
        k, sep, v = str(item).partition("=")
        if not sep:
            raise ReplayError(f"--tol needs NAME=VALUE, got {item!r}")
        put(k, v.strip(), "--tol")
    return tol


# --------------------------------------------------------------------------------------------
# checks

@dataclass
class Check:
    quantity: str
    recorded: object
    replayed: object
    error: float
    tolerance: float
    ok: bool
    t_s: Optional[float] = None          # open loop: stamp of the worst state
    mismatches: Optional[int] = None     # open loop: states out of tolerance
    compared: Optional[int] = None
    note: str = ""

    @property
    def unit(self) -> str:
        return UNITS.get(self.quantity, "")

    def as_dict(self) -> dict:
        return {"quantity": self.quantity, "unit": self.unit, "recorded": _json_val(self.recorded),
                "replayed": _json_val(self.replayed), "error": _json_val(self.error),
                "tolerance": self.tolerance, "verdict": "ok" if self.ok else "REGRESSION",
                "ok": self.ok, "t_s": self.t_s, "mismatches": self.mismatches,
                "compared": self.compared, "note": self.note}


def _json_val(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, (np.floating,)):
        return _json_val(float(x))
    if isinstance(x, (list, tuple)):
        return [_json_val(c) for c in x]
    return x


def _angle_deg(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if not (na > 0 and nb > 0 and math.isfinite(na) and math.isfinite(nb)):
        return math.inf
    # atan2 form: accurate for tiny angles (acos is not)
    return math.degrees(math.atan2(float(np.linalg.norm(np.cross(a, b))), float(a @ b)))


def _switch_error(rec: float, new: float) -> float:
    if rec < 0.0 and new < 0.0:
        return 0.0
    if (rec < 0.0) != (new < 0.0):
        return math.inf
    return abs(rec - new)


class _Worst:
    """Tracks the largest error of one per-command quantity."""

    def __init__(self, name, tol):
        self.name, self.tol = name, tol
        self.err, self.t, self.rec, self.new = -1.0, None, None, None
        self.mismatches = 0
        self.count = 0
        self.first_t = None

    def add(self, err, t, rec, new, counted=False):
        self.count += 1
        bad = (err > 0.0) if counted else not (err <= self.tol)
        if bad:
            self.mismatches += 1
            if self.first_t is None:
                self.first_t = t
        if err > self.err:
            self.err, self.t, self.rec, self.new = err, t, rec, new

    def check(self, counted=False) -> Check:
        err = max(self.err, 0.0)
        if counted:
            ok = self.mismatches <= self.tol
            err = float(self.mismatches)
        else:
            ok = self.mismatches == 0
        note = (f"{self.mismatches}/{self.count} states out of tolerance, first at "
                f"t={self.first_t:.3f} s" if self.mismatches else "")
        return Check(self.name, self.rec, self.new, err, self.tol, ok, self.t, self.mismatches,
                     self.count, note)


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


def _compare_commands(rec: Recording, produced, tol) -> List[Check]:
    """produced: list (one per recorded state, same order) of closed_loop.Command."""
    w_on = _Worst("command.engine_on", tol["command.engine_on"])
    w_valid = _Worst("command.valid", tol["command.valid"])
    w_dir = _Worst("command.direction_deg", tol["command.direction_deg"])
    w_sw = _Worst("command.switch_after_s", tol["command.switch_after_s"])
    missing, duplicated, first_missing = 0, 0, None
    for st, cmd in zip(rec.states, produced):
        got = rec.commands.get(st.stamp)
        if not got:
            missing += 1
            first_missing = st.t_s if first_missing is None else first_missing
            continue
        if len(got) > 1:
            duplicated += 1
        r = got[0]
        t = st.t_s
        w_on.add(float(bool(r.engine_on) != bool(cmd.engine_on)), t, bool(r.engine_on),
                 bool(cmd.engine_on), counted=True)
        w_valid.add(float(bool(r.valid) != bool(cmd.valid)), t, bool(r.valid), bool(cmd.valid),
                    counted=True)
        rd = (r.direction_eci.x, r.direction_eci.y, r.direction_eci.z)
        w_dir.add(_angle_deg(rd, cmd.direction), t, [float(c) for c in rd],
                  [float(c) for c in cmd.direction])
        w_sw.add(_switch_error(float(r.switch_after_s), float(cmd.switch_after_s)), t,
                 float(r.switch_after_s), float(cmd.switch_after_s))
    n = len(rec.states)
    answered = n - missing
    count = Check("command.count", n, answered, float(missing), 0.0, True, first_missing,
                  missing, n, "")
    notes = []
    if missing:
        notes.append(f"{missing} recorded state(s) have no recorded command (first at "
                     f"t={first_missing:.3f} s): not compared")
    if duplicated:
        notes.append(f"{duplicated} state(s) answered more than once: first answer compared")
    count.note = "; ".join(notes)
    return [count, w_on.check(True), w_valid.check(True), w_dir.check(), w_sw.check()]


def replay_open_loop(rec: Recording, config, tol) -> List[Check]:
    """Feeds the recorded states to a fresh Guidance(config), compares the commands."""
    from deorbit_guidance.closed_loop import guidance_step
    from deorbit_guidance.interfaces import check_state, command_from_output
    from deorbit_guidance.guidance import make_guidance
    g = make_guidance(config)
    produced = []
    for st in rec.states:
        reason = check_state(st.frame_id, st.r, st.v, st.mass_kg)
        out = None
        if reason is None:
            out, _ = guidance_step(g, st.t_s, st.r, st.v, st.mass_kg)
        produced.append(command_from_output(out, st.t_s))
    return _compare_commands(rec, produced, tol)


def _shared_commands(rec: Recording, tap: _Tap):
    """The open-loop commands from the closed-loop pass, if its inputs were the recorded ones."""
    from deorbit_guidance.interfaces import FRAME_ID, command_from_output
    if len(tap.calls) != len(rec.states):
        return None
    out = []
    for st, (t, r, v, m, res) in zip(rec.states, tap.calls):
        if (st.frame_id != FRAME_ID or t != st.t_s or r != tuple(st.r) or v != tuple(st.v)
                or m != st.mass_kg):
            return None
        out.append(command_from_output(res, t))
    return out


def _target_point(config, st: State):
    from deorbit_guidance.closed_loop import guidance_step
    from deorbit_guidance.guidance import make_guidance
    g = make_guidance(config)
    guidance_step(g, st.t_s, st.r, st.v, st.mass_kg)
    tp = getattr(g, "target_point", None)
    return None if tp is None else np.array(tp, dtype=float)


def recorded_ei(rec: Recording, config, target_point) -> dict:
    """The recorded EI report in fly()'s keys; NaN range angle / crossrange recomputed."""
    from deorbit_guidance.closed_loop import achieved_ei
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


def _ei_checks(recd: dict, new: dict, tol) -> List[Check]:
    checks = [Check("ei.reached", recd["reached"], bool(new["reached"]),
                    float(recd["reached"] != bool(new["reached"])), 0.0,
                    recd["reached"] == bool(new["reached"]))]
    for name, key in EI_QUANTITIES:
        a, b = float(recd[key]), float(new[key])
        if math.isnan(a) and math.isnan(b):
            err = 0.0
        else:
            err = abs(a - b) if math.isfinite(a) and math.isfinite(b) else math.inf
        checks.append(Check(name, a, b, err, tol[name], err <= tol[name]))
    return checks


# --------------------------------------------------------------------------------------------
# the replay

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
    from deorbit_guidance.closed_loop import DEFAULT_MAX_TIME_S, fly
    from deorbit_guidance.guidance import make_guidance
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
    from sim_node.gravity import GRAVITY_MODELS as PLANT_GRAVITIES
    if rec.plant_gravity not in PLANT_GRAVITIES:
        raise ReplayError(f"{bag_dir}: recorded plant_gravity {rec.plant_gravity!r} is not one "
                          f"of {', '.join(PLANT_GRAVITIES)}")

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
        new = fly(config, list(first.r), list(first.v), first.mass_kg, rec.plant_gravity,
                  max_time_s=max_t, case_name=rec.case, guidance=tap)
        res.wall_s["closed_loop"] = time.perf_counter() - w0
        res.replayed_report = new
        if config == base_config:
            tp = tap.target_point
            tp = None if tp is None else np.array(tp, dtype=float)
        else:
            tp = _target_point(base_config, first)
        recd = recorded_ei(rec, base_config, tp)
        res.closed_loop = _ei_checks(recd, new, tol)
        if recd["command_timeouts"]:
            res.notes.append(f"the recorded run had {recd['command_timeouts']} command "
                             f"timeout(s): the plant held commands, so the re-flown run may "
                             f"differ for that reason")
        if not recd["reached"]:
            res.notes.append("the recorded run did not reach EI")

    if mode in ("both", "open"):
        produced = None
        if tap is not None and not separate:
            produced = _shared_commands(rec, tap)
        if produced is not None:
            res.open_loop = _compare_commands(rec, produced, tol)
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


# --------------------------------------------------------------------------------------------
# output

def _fmt(x) -> str:
    if isinstance(x, bool):
        return "on" if x else "off"
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        if x != 0.0 and (abs(x) >= 1e7 or abs(x) < 1e-3):
            return f"{x:.6e}"
        return f"{x:.6f}"
    if isinstance(x, (list, tuple)):
        return "(" + ", ".join(f"{float(c):+.6f}" for c in x) + ")"
    if x is None:
        return "-"
    return str(x)


def _bool_fmt(q, x):
    if isinstance(x, bool) and q in ("command.valid", "ei.reached"):
        return "yes" if x else "no"
    return _fmt(x)


def format_table(res: ReplayResult) -> str:
    lines = []
    ov = ", ".join(f"{k}={v}" for k, v in res.overrides.items())
    lines.append(f"replay {res.bag}: case {res.case or '?'}, plant gravity {res.plant_gravity}, "
                 f"{res.states} recorded states" + (f"; overrides: {ov}" if ov else ""))
    head = (f"  {'quantity':<24} {'recorded':>22} {'replayed':>22} {'|error|':>14} "
            f"{'tolerance':>11}  {'unit':<4} verdict")

    def rows(checks):
        out = [head]
        for c in checks:
            verdict = "ok" if c.ok else "REGRESSION"
            where = f"  at t={c.t_s:.3f} s" if c.t_s is not None and c.quantity != "command.count" \
                and (c.mismatches or not c.ok) else ""
            rec, new = _bool_fmt(c.quantity, c.recorded), _bool_fmt(c.quantity, c.replayed)
            if c.quantity == "command.direction_deg" and isinstance(c.recorded, list):
                rec, new = "(worst state)", "(worst state)"
            err = _fmt(c.error) if not c.quantity.startswith(("command.engine_on",
                                                              "command.valid", "command.count",
                                                              "ei.reached")) \
                else f"{int(c.error) if math.isfinite(c.error) else c.error}"
            out.append(f"  {c.quantity:<24} {rec:>22} {new:>22} {err:>14} {c.tolerance:>11.4g}  "
                       f"{c.unit:<4} {verdict}{where}")
            if c.note and c.quantity != "command.count":
                out.append(f"  {'':<24} {c.note}")
            if (c.quantity == "command.direction_deg" and not c.ok
                    and isinstance(c.recorded, list)):
                out.append(f"  {'':<24} recorded {_fmt(c.recorded)}  replayed {_fmt(c.replayed)}")
        return out

    if res.open_loop:
        lines.append(f"open loop (commands; {res.open_loop_source}):")
        lines += rows(res.open_loop)
    if res.closed_loop:
        lines.append("closed loop (EI report, re-flown from the first recorded state):")
        lines += rows(res.closed_loop)
    for n in res.notes:
        lines.append(f"note: {n}")
    timing = ", ".join(f"{k} {v:.1f} s" for k, v in res.wall_s.items())
    if res.ok:
        lines.append(f"RESULT: ok -- all {len(res.checks)} quantities within tolerance"
                     + (f" ({timing})" if timing else ""))
    else:
        lines.append(f"RESULT: REGRESSION -- out of tolerance: {', '.join(res.failed)}"
                     + (f" ({timing})" if timing else ""))
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# CLI

def _cmd_replay(args):
    from deorbit_guidance.cli import UsageError
    try:
        tol = load_tolerances(args.tolerances, args.tol)
        overrides = parse_overrides(args.set)
        res = replay(args.bag, overrides, tol, mode=args.mode, separate=args.separate,
                     until_s=args.until_s)
    except ReplayError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(res.as_dict(), indent=2, allow_nan=False))
    else:
        print(format_table(res))
    return 0 if res.ok else 1


def register(subparsers):
    p = subparsers.add_parser(
        "replay", help="replay a recorded bag against the current guidance (regression check)",
        description="Replay a bag recorded by 'deorbit sim --bag': open loop (recorded states "
        "-> fresh Guidance, commands compared) and closed loop (re-fly from the first state, "
        "EI report compared). Exit 0 ok, 1 regression, 2 bad bag or input.")
    p.add_argument("bag", help="bag directory")
    p.add_argument("--mode", choices=MODES, default="both",
                   help="open (commands), closed (EI report) or both (default)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                   help="override a guidance parameter (repeatable), e.g. "
                   "targets.gamma_offset_deg=-4.50")
    p.add_argument("--tolerances", metavar="FILE.yaml",
                   help="tolerances: a YAML mapping of name: value (see --help of the module)")
    p.add_argument("--tol", action="append", metavar="NAME=VALUE", default=[],
                   help="one tolerance, e.g. ei.fpa_deg=1e-3 (repeatable; wins over the file)")
    p.add_argument("--until-s", type=float, metavar="T",
                   help="with --mode open: compare only the commands for states at t <= T")
    p.add_argument("--separate", action="store_true",
                   help="always run the open loop as its own pass (no shared pass)")
    p.add_argument("--json", action="store_true",
                   help="print every quantity with recorded and replayed values and the verdict")
    p.set_defaults(func=_cmd_replay)
