"""Case catalogue: thesis Table 4.1 (circular-1..28) and Table 5.1 (elliptic-1..30).

States are generated from the orbital elements (the printed velocities are truncated to
1 m/s), in ECI, SI units, at t = 0 of each case.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .constants import MU_WGS84_M3PS2, R_REF_M, Profile
from .kepler import coast_si

CIRCULAR_ALTITUDES_KM = [200 + 10 * k for k in range(21)] + [500 + 100 * k for k in range(7)]
ELLIPTIC_PERIGEES_KM = [200, 250, 300, 350, 400, 500]
ELLIPTIC_ECCENTRICITIES = [0.02, 0.04, 0.06, 0.08, 0.10]
INCLINATION_DEG = 50.0
RAAN_DEG = 240.0


@dataclass(frozen=True)
class Case:
    name: str
    perigee_altitude_m: float
    eccentricity: float
    inclination_deg: float
    raan_deg: float
    arg_perigee_deg: float
    true_anomaly_deg: float

    def state(self, mu_m3ps2: float = MU_WGS84_M3PS2):
        """ECI (r m, v m/s) at t = 0."""
        return elements_to_state(R_REF_M + self.perigee_altitude_m, self.eccentricity,
                                 self.inclination_deg, self.raan_deg, self.arg_perigee_deg,
                                 self.true_anomaly_deg, mu_m3ps2)


MAX_START_S = 7 * 86400.0          # `--start-s` / a campaign's start_s: at most a week into a case


def later_start(r, v, start_s: float, profile: Profile):
    """A case S s into its own two-body trajectory, on a clock that starts at 0 there:
    (r m, v m/s, the Greenwich angle at the new t = 0, deg in [0, 360)). The state is coasted
    with the profile's mu (what the Kepler plant flies) and the Earth turned by omega*S, so the
    site, the passes and the EI geometry are the case's own (`deorbit sim --start-s`, a Monte
    Carlo campaign's `start_s`). ValueError outside 0..MAX_START_S s."""
    start_s = float(start_s)
    if not (math.isfinite(start_s) and 0.0 <= start_s <= MAX_START_S):
        raise ValueError(f"start_s must be in 0..{MAX_START_S:.0f} s, got {start_s}")
    rr, vv = coast_si(np.asarray(r, float), np.asarray(v, float), start_s, profile.mu_m3ps2)
    return np.asarray(rr, float), np.asarray(vv, float), earth_angle_after(profile, start_s)


def earth_angle_after(profile: Profile, start_s: float) -> float:
    """The Greenwich angle S s after the profile's t = 0, deg in [0, 360)."""
    return float((profile.earth_angle_deg + math.degrees(profile.omega_earth_radps * float(start_s))) % 360.0)


def elements_to_state(rp_m, e, i_deg, raan_deg, argp_deg, nu_deg, mu):
    p = rp_m * (1.0 + e)
    i, raan, argp, nu = map(math.radians, (i_deg, raan_deg, argp_deg, nu_deg))
    r = p / (1.0 + e * math.cos(nu))
    r_pf = np.array([r * math.cos(nu), r * math.sin(nu), 0.0])
    v_pf = math.sqrt(mu / p) * np.array([-math.sin(nu), e + math.cos(nu), 0.0])
    cO, sO, ci, si, cw, sw = (math.cos(raan), math.sin(raan), math.cos(i), math.sin(i),
                              math.cos(argp), math.sin(argp))
    rot = np.array([
        [cO * cw - sO * sw * ci, -cO * sw - sO * cw * ci, sO * si],
        [sO * cw + cO * sw * ci, -sO * sw + cO * cw * ci, -cO * si],
        [sw * si, cw * si, ci],
    ])
    return rot @ r_pf, rot @ v_pf


def _build():
    cat = {}
    for k, h in enumerate(CIRCULAR_ALTITUDES_KM, start=1):
        # circular: argument of latitude 60 deg (argp 0, nu 60)
        cat[f"circular-{k}"] = Case(f"circular-{k}", h * 1e3, 0.0, INCLINATION_DEG, RAAN_DEG, 0.0, 60.0)
    k = 0
    for hp in ELLIPTIC_PERIGEES_KM:
        for e in ELLIPTIC_ECCENTRICITIES:
            k += 1
            cat[f"elliptic-{k}"] = Case(f"elliptic-{k}", hp * 1e3, e, INCLINATION_DEG, RAAN_DEG, 0.0, 60.0)
    return cat


CASES = _build()


def get_case(name: str) -> Case:
    try:
        return CASES[name]
    except KeyError:
        raise ValueError(f"unknown case {name!r}; known: circular-1..28, elliptic-1..30") from None


class UnknownCaseError(ValueError):
    """A case name in a list that is not in the catalogue (`name` says which)."""

    def __init__(self, name: str):
        super().__init__(f"--cases: unknown case {name!r}; known: circular-1..28, elliptic-1..30")
        self.name = name


_RANGE = re.compile(r"(circular|elliptic)-(\d+)(?:\.\.(?:(circular|elliptic)-)?(\d+))?")


def parse_case_list(text: str) -> list:
    """Case names from 'circular-1..28,elliptic-3,elliptic-5..elliptic-7', 'circular',
    'elliptic' or 'all', in the given order without repeats; ValueError says what is wrong."""
    text = str(text or "").strip()
    if not text:
        raise ValueError("--cases is empty; give e.g. circular-1..28,elliptic-1..30 or all")
    out = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            raise ValueError(f"--cases has an empty item in {text!r}")
        if item == "all":
            names = list(CASES)
        elif item in ("circular", "elliptic"):
            names = [n for n in CASES if n.startswith(item + "-")]
        else:
            m = _RANGE.fullmatch(item)
            if not m:
                raise ValueError(f"bad case {item!r}: use circular-N, elliptic-N, NAME-A..B, circular, "
                                 "elliptic or all (circular-1..28, elliptic-1..30)")
            kind, a = m.group(1), int(m.group(2))
            if m.group(3) and m.group(3) != kind:
                raise ValueError(f"bad case range {item!r}: both ends must be {kind} cases")
            b = int(m.group(4)) if m.group(4) else a
            if a > b:
                raise ValueError(f"bad case range {item!r}: start above end")
            names = [f"{kind}-{i}" for i in range(a, b + 1)]
            bad = [n for n in names if n not in CASES]
            if bad:
                raise UnknownCaseError(bad[0])
        out += [n for n in names if n not in out]
    return out
