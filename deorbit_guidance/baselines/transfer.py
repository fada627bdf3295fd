"""Shared pieces of the impulsive baselines: input checks, conic times of flight, and the
descent (transfer) orbit fixed by the EI conditions (thesis eqs. 4.1-4.5, Table 4.3)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..constants import EI_ALTITUDE_M, MU_WGS84_M3PS2, R_REF_M
from ..kepler import mean_anomaly

TWO_PI = 2.0 * math.pi
GRAZE_TOL = 1e-12          # relative tolerance on the acos argument / ζ² at the apogee limit



# ---------------------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------------------

def check_finite(name, x):
    try:
        x = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {x!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def check_env(mu, r_ref_m):
    mu = check_finite("mu", mu)
    r_ref_m = check_finite("r_ref_m", r_ref_m)
    if mu <= 0:
        raise ValueError(f"mu must be > 0 m^3/s^2, got {mu}")
    if r_ref_m <= 0:
        raise ValueError(f"r_ref_m must be > 0 m, got {r_ref_m}")
    return mu, r_ref_m


def check_ei(ei_speed_mps, ei_fpa_deg, ei_altitude_m):
    v = check_finite("EI speed", ei_speed_mps)
    g = check_finite("EI flight-path angle", ei_fpa_deg)
    h = check_finite("EI altitude", ei_altitude_m)
    if v <= 0:
        raise ValueError(f"EI speed must be > 0 m/s, got {v}")
    if not -90.0 < g < 0.0:
        raise ValueError(f"EI flight-path angle must be in (-90, 0) deg (descending), got {g}")
    if h < 0:
        raise ValueError(f"EI altitude must be >= 0 m, got {h}")
    return v, g, h


def check_fpa(ei_fpa_deg):
    g = check_finite("EI flight-path angle", ei_fpa_deg)
    if not -90.0 < g < 0.0:
        raise ValueError(f"EI flight-path angle must be in (-90, 0) deg (descending), got {g}")
    return g


# ---------------------------------------------------------------------------------------
# conic helpers
# ---------------------------------------------------------------------------------------

def time_to_descending_radius(r1, vr1, vt1, r2, mu):
    """Flight time and range angle from (r1, radial vr1, transverse vt1 > 0) to the first
    crossing of radius r2 < r1 from above (descending).  (nan, nan) if never reached."""
    h = r1 * vt1
    if h <= 0:
        return math.nan, math.nan
    p = h * h / mu
    ecos1 = p / r1 - 1.0
    esin1 = vr1 * h / mu
    e = math.hypot(ecos1, esin1)
    if e < 1e-14:
        return math.nan, math.nan                   # circular: never descends
    c2 = (p / r2 - 1.0) / e
    if c2 > 1.0 + 1e-12:
        return math.nan, math.nan                   # perigee above r2
    nu1 = math.atan2(esin1, ecos1)
    nu2 = -math.acos(min(1.0, max(-1.0, c2)))      # descending crossing: ν in (-π, 0)
    rng = (nu2 - nu1) % TWO_PI
    energy = 0.5 * (vr1 * vr1 + vt1 * vt1) - mu / r1
    if e < 1.0 - 1e-9:
        a = -mu / (2.0 * energy)
        n = math.sqrt(mu / a ** 3)
        return float((mean_anomaly(nu2, e) - mean_anomaly(nu1, e)) % TWO_PI) / n, rng
    # open orbit: reached only if still inbound, i.e. ν1 < ν2 < 0
    if not nu1 < nu2:
        return math.nan, math.nan
    if e <= 1.0 + 1e-9:                             # parabola (Barker)
        def t_of(nu):
            D = math.tan(nu / 2.0)
            return 0.5 * math.sqrt(p ** 3 / mu) * (D + D ** 3 / 3.0)
        return t_of(nu2) - t_of(nu1), nu2 - nu1
    a = -mu / (2.0 * energy)                        # < 0
    n = math.sqrt(mu / (-a) ** 3)
    k = math.sqrt((e - 1.0) / (e + 1.0))

    def mean_h(nu):
        F = 2.0 * math.atanh(k * math.tan(nu / 2.0))
        return e * math.sinh(F) - F
    return (mean_h(nu2) - mean_h(nu1)) / n, nu2 - nu1


def time_between_true_anomalies(nu_from, nu_to, p, e, mu):
    """Forward coast time on a closed orbit (p, e) from ν_from to ν_to (radians)."""
    a = p / (1.0 - e * e)
    n = math.sqrt(mu / a ** 3)
    return float((mean_anomaly(nu_to, e) - mean_anomaly(nu_from, e)) % TWO_PI) / n


# ---------------------------------------------------------------------------------------
# transfer orbit (eqs. 4.1-4.5)
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TransferOrbit:
    """Descent orbit through EI with the given speed and flight-path angle."""
    ei_speed_mps: float
    ei_fpa_deg: float
    ei_radius_m: float
    h_m2ps: float                 # angular momentum H_D (4.1)
    a_m: float                    # semi-major axis a_D (4.2); < 0 hyperbola, inf parabola
    p_m: float                    # semi-latus rectum p_D (4.4)
    e: float                      # eccentricity e_D (4.3)
    apogee_radius_m: float        # a_D (1 + e_D) (4.5 corrected); inf if open
    perigee_radius_m: float
    r_ref_m: float

    @property
    def apogee_altitude_m(self) -> float:
        return self.apogee_radius_m - self.r_ref_m

    @property
    def perigee_altitude_m(self) -> float:
        return self.perigee_radius_m - self.r_ref_m


def transfer_orbit(ei_speed_mps, ei_fpa_deg, ei_altitude_m=EI_ALTITUDE_M,
                   mu=MU_WGS84_M3PS2, r_ref_m=R_REF_M) -> TransferOrbit:
    """Transfer (descent) orbit fixed by the EI conditions (thesis 4.1-4.5)."""
    v, g, h = check_ei(ei_speed_mps, ei_fpa_deg, ei_altitude_m)
    mu, r_ref_m = check_env(mu, r_ref_m)
    re = r_ref_m + h
    H = re * v * math.cos(math.radians(g))
    p = H * H / mu
    energy = 0.5 * v * v - mu / re
    if energy < 0:
        a = -mu / (2.0 * energy)                  # = μ r_e / (2μ − r_e V_e²)   (4.2)
        e = math.sqrt(max(0.0, 1.0 - p / a))
        ra = a * (1.0 + e)
    elif energy == 0:
        a, e, ra = math.inf, 1.0, math.inf
    else:
        a = -mu / (2.0 * energy)
        e = math.sqrt(1.0 - p / a)
        ra = math.inf
    rp = p / (1.0 + e)
    return TransferOrbit(v, g, re, H, a, p, e, ra, rp, r_ref_m)


def transfer_apogee_altitude_m(ei_speed_mps, ei_fpa_deg, ei_altitude_m=EI_ALTITUDE_M,
                               mu=MU_WGS84_M3PS2, r_ref_m=R_REF_M) -> float:
    """Apogee altitude of the transfer orbit (Table 4.3); inf if the EI speed is at or above
    escape speed.  No impulsive solution exists from a circular orbit above it."""
    return transfer_orbit(ei_speed_mps, ei_fpa_deg, ei_altitude_m, mu, r_ref_m).apogee_altitude_m


