"""EI geometry and usability: formulas the plant and the guidance both use (no configuration).

The conditions at entry interface (altitude, speed, flight-path angle, range angle to the
targeted point, crossrange of the site) and whether an EI is one an entry vehicle can fly
(docs/usable_ei.md). Everything here takes plain SI numbers, a Site, a Profile and the
EIConstraints: the plant measures the EI it reached with these formulas and its own
parameters (sim_node/node.py), the guidance predicts the EI of a plan with the same ones
(solution.ei_conditions with its GuidanceConfig), so the two can never define EI differently.
"""
from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields

import numpy as np

from .constants import PROFILES, Profile, Site
from .site import crossrange_rad, range_angle_rad

ACHIEVED_RANGE_TOL_RAD = 1e-3   # achieved Θ_EI judged against the window to 6.4 km (a plan on a bound)
DEFAULT_PROFILE = PROFILES["standard"]


@dataclass(frozen=True)
class EIConditions(Mapping):
    """The state at entry interface in SI, the fields every interface reports (CLI, ROS, bags).

    time_s is from the plan's state (a plan) or absolute (an achieved EI). Read-only mapping
    access (`ei["fpa_deg"]`, `dict(ei)`) is kept for the JSON and message adapters.
    """
    time_s: float
    altitude_m: float
    speed_mps: float
    fpa_deg: float
    range_angle_rad: float = float("nan")
    crossrange_km: float = float("nan")

    def __getitem__(self, key: str) -> float:
        if key not in EI_KEYS:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(EI_KEYS)

    def __len__(self) -> int:
        return len(EI_KEYS)

    def as_dict(self) -> dict:
        return {k: float(getattr(self, k)) for k in EI_KEYS}

    def shifted(self, dt_s: float) -> "EIConditions":
        """The same EI with its time taken dt_s later as origin."""
        return EIConditions(self.time_s - dt_s, self.altitude_m, self.speed_mps, self.fpa_deg,
                            self.range_angle_rad, self.crossrange_km)


EI_KEYS = tuple(f.name for f in fields(EIConditions))


def ei_conditions(r_m, v_mps, time_s, t_abs_s, site: Site | None, profile: Profile, target_unit) -> EIConditions:
    """EI conditions of the state (r, v) reached at t_abs_s; time_s is what the report carries.
    Range angle and crossrange need the targeted point (target_unit) and the site; without a
    target point they are NaN (and the site may be None)."""
    r = np.asarray(np.real(r_m), float)
    v = np.asarray(np.real(v_mps), float)
    rn, vn = np.linalg.norm(r), np.linalg.norm(v)
    theta = cr = float("nan")
    if target_unit is not None:
        if site is None:
            raise ValueError("the crossrange at EI needs the site of the target point, got site None")
        theta = range_angle_rad(r, target_unit)
        cr = crossrange_rad(r, v, t_abs_s, site, profile, target_unit) * profile.r_ref_m / 1e3
    return EIConditions(float(time_s), float(rn - profile.r_ref_m), float(vn),
                        float(math.degrees(math.asin(r @ v / (rn * vn)))), float(theta), float(cr))


def achieved_ei(r_m, v_mps, t_s, site: Site | None, profile: Profile, target_point) -> dict:
    """The EI report of a state reached at absolute time t_s (same keys as a plan's `ei`, time
    absolute), as plain floats; target_point None leaves range angle and crossrange NaN."""
    tp = None if target_point is None else np.asarray(target_point, float)
    ei = ei_conditions(np.asarray(r_m, float), np.asarray(v_mps, float), float(t_s), float(t_s), site, profile, tp)
    return ei.as_dict()


def target_is_ahead(r_ei, v_ei, target_unit) -> bool:
    """The target point is downrange of the EI state (ahead along its flight), not behind it."""
    r, v = np.asarray(np.real(r_ei), float), np.asarray(np.real(v_ei), float)
    return float(np.cross(r, np.asarray(target_unit, float)) @ np.cross(r, v)) > 0.0


# --- usability: the operational EI constraints ----------------------------------------------
@dataclass(frozen=True)
class Usability:
    """Whether an EI (planned or achieved) is one an entry vehicle can fly, and why not
    (docs/usable_ei.md): Θ_EI inside the range window, the engine off at least
    min_final_coast_s before EI, no pass below the floor before EI, crossrange within tolerance."""
    usable: bool
    reasons: tuple
    ei_range_rad: float
    ei_range_min_rad: float
    ei_range_max_rad: float
    final_coast_s: float
    min_final_coast_s: float
    min_altitude_before_ei_m: float
    floor_altitude_m: float
    crossrange_km: float
    crossrange_tol_km: float
    target_ahead: bool = True

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["reasons"] = list(self.reasons)
        return d


def assess_usability(ei: EIConditions, final_coast_s: float, min_altitude_before_ei_m: float, constraints,
                     crossrange_tol_m: float, range_tol_rad: float = 1e-6, target_ahead: bool = True) -> Usability:
    """The Usability of an EI against the EIConstraints (constants.EIConstraints) and the
    crossrange tolerance. final_coast_s: from the last engine cutoff to EI (0 when a burn
    ends at EI); min_altitude_before_ei_m: lowest altitude before the final descent to EI.
    target_ahead: the target point lies ahead of the EI along the flight (Θ_EI is unsigned,
    so an EI past the point has a range in the window too; target_is_ahead)."""
    c = constraints
    reasons = []
    th = float(ei.range_angle_rad)
    if c.window_active and math.isfinite(th) and not c.in_window(th, range_tol_rad):
        reasons.append(f"EI range {th:.3f} rad outside the window [{c.ei_range_min_rad:.3f}, "
                       f"{c.ei_range_max_rad:.3f}] rad")
    elif c.window_active and not target_ahead:
        reasons.append(f"EI past the target point: it lies {th:.3f} rad behind the EI, not ahead")
    if c.min_final_coast_s > 0 and not final_coast_s >= c.min_final_coast_s:
        what = "the last burn ends at EI" if final_coast_s <= 0 else f"final coast {final_coast_s:.0f} s"
        reasons.append(f"{what}: engine off less than {c.min_final_coast_s:.0f} s before EI")
    if math.isfinite(min_altitude_before_ei_m) and min_altitude_before_ei_m < c.floor_altitude_m - 1.0:
        reasons.append(f"passes {min_altitude_before_ei_m / 1e3:.1f} km before EI, below the "
                       f"{c.floor_altitude_m / 1e3:.1f} km floor")
    cr = float(ei.crossrange_km)
    if math.isfinite(cr) and cr * 1e3 > crossrange_tol_m:
        reasons.append(f"crossrange {cr:.0f} km above the {crossrange_tol_m / 1e3:.0f} km tolerance")
    return Usability(not reasons, tuple(reasons), th, c.ei_range_min_rad, c.ei_range_max_rad, float(final_coast_s),
                     c.min_final_coast_s, float(min_altitude_before_ei_m), c.floor_altitude_m, cr,
                     crossrange_tol_m / 1e3, bool(target_ahead))


def achieved_usability(ei: Mapping, last_cutoff_s: float | None, min_radius_m: float, r_ref_m: float,
                       constraints, crossrange_tol_m: float) -> tuple[Usability, float]:
    """(Usability, final coast s) of an EI a plant reached: the final coast from its last engine
    cutoff (None: it never burned, an endless coast), the lowest altitude at its segment ends
    (a plant stops at the first descending EI crossing, so a dip below EI ends the run there),
    the window judged with ACHIEVED_RANGE_TOL_RAD."""
    t_ei = float(ei["time_s"])
    final_coast = float("nan") if last_cutoff_s is None else t_ei - float(last_cutoff_s)
    e = EIConditions(*(float(ei[k]) for k in EI_KEYS))
    u = assess_usability(e, final_coast if last_cutoff_s is not None else float("inf"),
                         float(min_radius_m) - float(r_ref_m), constraints, crossrange_tol_m,
                         ACHIEVED_RANGE_TOL_RAD)
    return u, final_coast
