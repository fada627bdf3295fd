"""The comparisons of a replay: recorded vs replayed commands and EI report, as Checks.

Open loop, per state answered in the bag (same ``state_stamp``): engine on/off and the valid
flag (mismatches counted), direction (angle between the two unit vectors, the worst state
kept) and switch_after_s (both "no switch" or within tolerance). Closed loop: each EI
quantity of the re-flown run against the recorded EntryInterfaceReport.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from .tolerances import UNITS

# closed-loop quantities: (check name, key in the fly() report)
EI_QUANTITIES = (("ei.time_s", "time_s"), ("ei.altitude_m", "altitude_m"),
                 ("ei.speed_mps", "speed_mps"), ("ei.fpa_deg", "fpa_deg"),
                 ("ei.range_angle_rad", "range_angle_rad"), ("ei.crossrange_km", "crossrange_km"),
                 ("ei.burn_time_s", "burn_time_s"), ("ei.propellant_kg", "propellant_kg"),
                 ("ei.mass_kg", "mass_kg"))


@dataclass
class Check:
    """One compared quantity: recorded and replayed value, error, tolerance, verdict."""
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


def compare_commands(rec, produced, tol) -> List[Check]:
    """Checks of `produced` (one interfaces.Command per recorded state of the loading.Recording
    `rec`, same order) against the recorded commands."""
    w_on = _Worst("command.engine_on", tol["command.engine_on"])
    w_valid = _Worst("command.valid", tol["command.valid"])
    w_dir = _Worst("command.direction_deg", tol["command.direction_deg"])
    w_sw = _Worst("command.switch_after_s", tol["command.switch_after_s"])
    missing, duplicated, first_missing = 0, 0, None
    for st, cmd in zip(rec.states, produced, strict=True):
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


def ei_checks(recd: dict, new: dict, tol) -> List[Check]:
    """Checks of the re-flown EI report `new` against the recorded one `recd` (fly() keys)."""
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
