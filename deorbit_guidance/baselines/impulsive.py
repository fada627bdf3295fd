"""Impulsive deorbit solutions (Baldwin 2010, Ch. 2, Sec. 4.1, Sec. 5.2).

Everything is Keplerian (inverse-square, no J2), planar, with one impulse; SI units at the
boundary (m, m/s, s, m^3/s^2; angles in degrees where a name ends in _deg).

* `transfer_orbit` / `transfer_apogee_altitude_m`: the descent orbit fixed by the EI speed,
  flight-path angle and altitude (thesis eqs. 4.1-4.5, with the erratum: the apogee is
  r_a = a_D (1 + e_D), printed as a_D (1 - e_D)).  Thesis Table 4.3.
* `circular_impulse`: Robertson's procedure for a circular initial orbit (eqs. 2.1-2.21),
  Table 4.2.  Differences from the thesis (see docs in the function and `thesis_tables`):
    - the time of flight is the true one on the descending branch.  The thesis ΔT_E for
      h >= 210 km is too long by about half a transfer period because the eccentric anomaly
      (eq. 2.18) was taken as the principal value of atan(sin E / cos E) instead of atan2;
      `circular_impulse_thesis_model` reproduces the printed column that way;
    - above the transfer-orbit apogee there is no solution (`exists` False).  The thesis
      rows 350-390 km (δ = 0, ΔT_E = 4511 s) come from clipping the acos argument of
      eq. 2.4 to 1; they are not solutions.
* `optimal_impulse_elliptic`: Stern's optimal impulsive deorbit point on an elliptic orbit
  with the EI altitude and flight-path angle fixed and the EI speed (a) free (Stern,
  eqs. 2.30-2.39 = 5.1-5.10), (b) fixed (constraint 5.11), or (c) related to the flight-path
  angle by a function (Green & Stern style, `EIRelation`, e.g. the Shuttle targeting
  line).  Solved numerically instead of with the quartics (2.40), (2.47) or the sextics
  (2.52)-(2.53): for each burn true anomaly ν the remaining 1-D problem is solved in
  closed form (fixed speed) or by grid + Brent (free speed: in ζ = radial speed after the
  burn; relation: in the relation's parameter), and the minimum over ν is bracketed on a
  grid and refined with Brent.  `stern_quartic_min_dv` evaluates the quartic (2.40) as a
  cross-check.  The problem is symmetric under ν -> -ν (Stern); both points are reported,
  the one with the shorter flight to EI first.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math
from typing import Callable, Optional

import numpy as np
from scipy.optimize import minimize_scalar

from ..kepler import mean_anomaly
from ..constants import EI_ALTITUDE_M, MU_WGS84_M3PS2, R_REF_M, SHUTTLE_TARGETING, TargetingFunctions

TWO_PI = 2.0 * math.pi
_GRAZE_TOL = 1e-12          # relative tolerance on the acos argument / ζ² at the apogee limit


# ---------------------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------------------

def _finite(name, x):
    try:
        x = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {x!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def _check_env(mu, r_ref_m):
    mu = _finite("mu", mu)
    r_ref_m = _finite("r_ref_m", r_ref_m)
    if mu <= 0:
        raise ValueError(f"mu must be > 0 m^3/s^2, got {mu}")
    if r_ref_m <= 0:
        raise ValueError(f"r_ref_m must be > 0 m, got {r_ref_m}")
    return mu, r_ref_m


def _check_ei(ei_speed_mps, ei_fpa_deg, ei_altitude_m):
    v = _finite("EI speed", ei_speed_mps)
    g = _finite("EI flight-path angle", ei_fpa_deg)
    h = _finite("EI altitude", ei_altitude_m)
    if v <= 0:
        raise ValueError(f"EI speed must be > 0 m/s, got {v}")
    if not -90.0 < g < 0.0:
        raise ValueError(f"EI flight-path angle must be in (-90, 0) deg (descending), got {g}")
    if h < 0:
        raise ValueError(f"EI altitude must be >= 0 m, got {h}")
    return v, g, h


def _check_fpa(ei_fpa_deg):
    g = _finite("EI flight-path angle", ei_fpa_deg)
    if not -90.0 < g < 0.0:
        raise ValueError(f"EI flight-path angle must be in (-90, 0) deg (descending), got {g}")
    return g


# ---------------------------------------------------------------------------------------
# conic helpers
# ---------------------------------------------------------------------------------------

def _time_to_descending_radius(r1, vr1, vt1, r2, mu):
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


def _time_between_true_anomalies(nu_from, nu_to, p, e, mu):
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
    v, g, h = _check_ei(ei_speed_mps, ei_fpa_deg, ei_altitude_m)
    mu, r_ref_m = _check_env(mu, r_ref_m)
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


# ---------------------------------------------------------------------------------------
# circular initial orbit: Robertson (eqs. 2.1-2.21)
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CircularImpulse:
    exists: bool
    reason: str
    altitude_m: float
    orbit_speed_mps: float            # V0
    ei_speed_mps: float
    ei_fpa_deg: float
    ei_altitude_m: float
    mu: float
    r_ref_m: float
    transfer_apogee_altitude_m: float
    transfer_perigee_altitude_m: float
    delta_v_mps: float = math.nan             # (2.5)
    delta_deg: float = math.nan               # δ (2.6): impulse elevation above local horizontal
    impulse_radial_mps: float = math.nan      # + up
    impulse_along_mps: float = math.nan       # + along the orbital motion
    post_burn_speed_mps: float = math.nan     # V_D (2.3)
    post_burn_fpa_deg: float = math.nan       # γ_D (2.4), descending branch (< 0)
    burn_true_anomaly_deg: float = math.nan   # Θ_D on the transfer orbit (2.9-2.11)
    ei_true_anomaly_deg: float = math.nan     # Θ_E (2.12-2.14)
    range_angle_deg: float = math.nan         # ρ (2.15), in [0, 360)
    time_to_ei_s: float = math.nan            # ΔT_E (2.19), true descending-branch value

    def as_dict(self):
        return asdict(self)


def circular_impulse(altitude_m, ei_speed_mps=7879.5, ei_fpa_deg=-1.0,
                     ei_altitude_m=EI_ALTITUDE_M, mu=MU_WGS84_M3PS2,
                     r_ref_m=R_REF_M) -> CircularImpulse:
    """Single impulse from a circular orbit at `altitude_m` onto the descent orbit that meets
    EI with the given speed and flight-path angle (Robertson, thesis 2.1-2.21).

    The burn point lies on the descending branch of the transfer orbit (γ_D <= 0, as the
    thesis' negative δ shows); the mirror point on the ascending branch needs the same ΔV
    but coasts through the transfer apogee first.  `exists` is False when the circular
    orbit is above the transfer-orbit apogee (eq. 2.4 has no solution).  Time of flight is
    computed with quadrant-correct anomalies (2.16-2.21 with atan2, ΔM taken in [0, 2π)).
    """
    h0 = _finite("altitude", altitude_m)
    v, g, he = _check_ei(ei_speed_mps, ei_fpa_deg, ei_altitude_m)
    mu, r_ref_m = _check_env(mu, r_ref_m)
    if h0 < 0:
        raise ValueError(f"altitude must be >= 0 m, got {h0}")
    if h0 <= he:
        raise ValueError(f"altitude {h0 / 1e3:g} km must be above the EI altitude {he / 1e3:g} km")
    T = transfer_orbit(v, g, he, mu, r_ref_m)
    r0 = r_ref_m + h0
    V0 = math.sqrt(mu / r0)
    base = dict(altitude_m=h0, orbit_speed_mps=V0, ei_speed_mps=v, ei_fpa_deg=g,
                ei_altitude_m=he, mu=mu, r_ref_m=r_ref_m,
                transfer_apogee_altitude_m=T.apogee_altitude_m,
                transfer_perigee_altitude_m=T.perigee_altitude_m)
    vd2 = v * v + 2.0 * mu * (1.0 / r0 - 1.0 / T.ei_radius_m)      # (2.3)
    c = T.h_m2ps / (r0 * math.sqrt(vd2)) if vd2 > 0 else math.inf
    if c > 1.0 + _GRAZE_TOL:
        return CircularImpulse(False, f"circular orbit at {h0 / 1e3:g} km is above the transfer-orbit "
                               f"apogee {T.apogee_altitude_m / 1e3:.3f} km: no impulsive solution",
                               **base)
    vd = math.sqrt(vd2)
    gd = -math.acos(min(1.0, c))                                  # (2.4), descending
    dv_r = vd * math.sin(gd)
    dv_a = vd * math.cos(gd) - V0
    dv = math.hypot(dv_r, dv_a)                                   # (2.5)
    delta = math.degrees(math.asin(max(-1.0, min(1.0, dv_r / dv)))) if dv > 0 else 0.0   # (2.6)
    tof, rng = _time_to_descending_radius(r0, vd * math.sin(gd), vd * math.cos(gd), T.ei_radius_m, mu)
    th_d = th_e = math.nan
    if T.e > 0:
        th_d = math.atan2(T.p_m * math.tan(gd) / (T.e * r0), (T.p_m - r0) / (T.e * r0))     # (2.9-2.11)
        gr = math.radians(g)
        th_e = math.atan2(T.p_m * math.tan(gr) / (T.e * T.ei_radius_m),
                          (T.p_m - T.ei_radius_m) / (T.e * T.ei_radius_m))                    # (2.12-2.14)
    return CircularImpulse(True, "", **base, delta_v_mps=dv, delta_deg=delta,
                           impulse_radial_mps=dv_r, impulse_along_mps=dv_a,
                           post_burn_speed_mps=vd, post_burn_fpa_deg=math.degrees(gd),
                           burn_true_anomaly_deg=math.degrees(th_d), ei_true_anomaly_deg=math.degrees(th_e),
                           range_angle_deg=math.degrees(rng), time_to_ei_s=tof)


def circular_impulse_thesis_model(altitude_m, ei_speed_mps=7879.5, ei_fpa_deg=-1.0,
                                  ei_altitude_m=EI_ALTITUDE_M, mu=MU_WGS84_M3PS2,
                                  r_ref_m=R_REF_M) -> dict:
    """Robertson's procedure evaluated the way the printed Table 4.2 evidently was.

    NOT a correct solution -- it exists to explain the printed numbers:
      * the acos argument of (2.4) is clipped to 1 above the transfer apogee (γ_D = 0),
        which yields the spurious rows 350-390 km (δ = 0, constant ΔT_E);
      * the eccentric anomaly (2.18) is the principal value atan(sin E / cos E), so E is off
        by π whenever cos E < 0, and ΔM (2.19) is then wrapped into [0, 2π): ΔT_E grows by
        about half a transfer period for every burn point with cos E_D < 0.
    With ei_altitude_m ≈ 120.137 km (i.e. an EI radius of 6378.137 + 120 km while the orbit
    radius is 6378 + h) this reproduces all of Table 4.2 (ΔV to 0.1 m/s, δ to ~0.02 deg
    except the grazing 340 km row, ΔT_E to a few s); see the module tests.
    """
    h0 = _finite("altitude", altitude_m)
    v, g, he = _check_ei(ei_speed_mps, ei_fpa_deg, ei_altitude_m)
    mu, r_ref_m = _check_env(mu, r_ref_m)
    if h0 <= he:
        raise ValueError(f"altitude {h0 / 1e3:g} km must be above the EI altitude {he / 1e3:g} km")
    T = transfer_orbit(v, g, he, mu, r_ref_m)
    if not T.e < 1:
        raise ValueError("thesis model needs a closed transfer orbit")
    r0 = r_ref_m + h0
    V0 = math.sqrt(mu / r0)
    vd = math.sqrt(mu * (2.0 / r0 - 1.0 / T.a_m))
    c = T.h_m2ps / (r0 * vd)
    clipped = c > 1.0
    gd = -math.acos(min(1.0, c))
    dv = math.sqrt(V0 * V0 + vd * vd - 2.0 * V0 * vd * math.cos(gd))
    delta = math.degrees(math.asin(vd * math.sin(gd) / dv))
    e = T.e

    def mean(r, gam):
        th = math.atan2(T.p_m * math.tan(gam) / (e * r), (T.p_m - r) / (e * r))
        se = math.sqrt(1 - e * e) * math.sin(th) / (1 + e * math.cos(th))
        ce = (e + math.cos(th)) / (1 + e * math.cos(th))
        E = math.atan(se / ce)                       # principal value: the defect
        return E - e * math.sin(E)
    dm = (mean(T.ei_radius_m, math.radians(g)) - mean(r0, gd)) % TWO_PI
    return {"altitude_m": h0, "delta_v_mps": dv, "delta_deg": delta,
            "time_to_ei_s": dm * T.a_m ** 1.5 / math.sqrt(mu), "clipped": clipped}


# ---------------------------------------------------------------------------------------
# elliptic initial orbit: optimal impulsive deorbit point
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class EIRelation:
    """EI speed and flight-path angle as functions of one parameter s in [s_lo, s_hi].

    `func(s)` returns (speed m/s, fpa deg).  Build with `speed_of_fpa` (V = f(γ), s = γ in
    deg), `fpa_of_speed` (γ = g(V), s = V in m/s; Green & Stern's cos γ = Γ(V)) or `shuttle`
    (the Shuttle targeting line V*(γ*) over its unsaturated range, thesis 3.100-3.104).
    """
    name: str
    s_lo: float
    s_hi: float
    func: Callable[[float], tuple] = field(repr=False, compare=False)
    s_unit: str = ""

    def at(self, s):
        v, g = self.func(float(s))
        v = float(v)
        g = float(g)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"EI relation {self.name!r} gives speed {v} at s = {s}; must be > 0")
        if not -90.0 < g < 0.0:
            raise ValueError(f"EI relation {self.name!r} gives flight-path angle {g} deg at s = {s}; "
                             "must be in (-90, 0)")
        return v, g

    @staticmethod
    def speed_of_fpa(f, fpa_lo_deg, fpa_hi_deg, name="V(gamma)"):
        lo, hi = _finite("fpa_lo_deg", fpa_lo_deg), _finite("fpa_hi_deg", fpa_hi_deg)
        if not lo < hi:
            raise ValueError(f"need fpa_lo_deg < fpa_hi_deg, got {lo}, {hi}")
        _check_fpa(lo), _check_fpa(hi)
        return EIRelation(name, lo, hi, lambda s: (f(s), s), "deg")

    @staticmethod
    def fpa_of_speed(g, speed_lo_mps, speed_hi_mps, name="gamma(V)"):
        lo, hi = _finite("speed_lo_mps", speed_lo_mps), _finite("speed_hi_mps", speed_hi_mps)
        if not 0 < lo < hi:
            raise ValueError(f"need 0 < speed_lo_mps < speed_hi_mps, got {lo}, {hi}")
        return EIRelation(name, lo, hi, lambda s: (s, g(s)), "m/s")

    @staticmethod
    def shuttle(targeting: TargetingFunctions = SHUTTLE_TARGETING):
        g_lo = math.degrees(targeting.evaluate(targeting.theta_lo_rad)[0])
        g_hi = math.degrees(targeting.evaluate(targeting.theta_hi_rad)[0])
        lo, hi = min(g_lo, g_hi), max(g_lo, g_hi)
        return EIRelation.speed_of_fpa(targeting.speed_for_fpa_mps, lo, hi, name="shuttle")


@dataclass(frozen=True)
class EllipticImpulse:
    exists: bool
    reason: str
    mode: str                          # 'free' | 'fixed' | 'relation'
    perigee_altitude_m: float
    eccentricity: float
    ei_altitude_m: float
    mu: float
    r_ref_m: float
    nu_deg: float = math.nan            # burn true anomaly on the initial orbit, [0, 360)
    mirror_nu_deg: float = math.nan     # 360 - nu: same ΔV (Stern's symmetry), longer/shorter flight
    delta_v_mps: float = math.nan
    impulse_radial_mps: float = math.nan
    impulse_along_mps: float = math.nan
    delta_deg: float = math.nan                     # impulse elevation above local horizontal
    thrust_angle_from_velocity_deg: float = math.nan   # 180 = pure retro
    burn_altitude_m: float = math.nan
    pre_burn_speed_mps: float = math.nan
    pre_burn_fpa_deg: float = math.nan
    post_burn_speed_mps: float = math.nan
    post_burn_fpa_deg: float = math.nan
    ei_speed_mps: float = math.nan
    ei_fpa_deg: float = math.nan
    relation_parameter: float = math.nan
    time_to_ei_s: float = math.nan
    range_angle_deg: float = math.nan
    mirror_time_to_ei_s: float = math.nan
    transfer_apogee_altitude_m: float = math.nan
    transfer_perigee_altitude_m: float = math.nan
    apogee_burn_delta_v_mps: float = math.nan       # best impulse at apogee, for comparison
    extra: dict = field(default_factory=dict)

    def as_dict(self):
        return asdict(self)


def _pre_burn(nu, p, e, mu):
    r1 = p / (1.0 + e * np.cos(nu))
    xi = np.sqrt(mu * p) / r1                       # transverse speed   (2.41)
    eta = np.sqrt(mu / p) * e * np.sin(nu)          # radial speed       (2.42)
    return r1, xi, eta


def _dv_fixed(r1, xi, eta, r2, v2, g2, mu):
    """Impulse to reach r2 with speed v2 and fpa g2 (rad): (ΔV, ζ, w); ΔV nan if r1 is above
    the transfer apogee.  ζ takes the sign of η (η = 0: ζ <= 0, direct descent)."""
    lam = r2 * np.cos(g2) / r1
    w = lam * v2                                            # (2.35)
    z2 = 2.0 * mu * (1.0 / r1 - 1.0 / r2) + v2 * v2 * (1.0 - lam * lam)   # ζ² from (5.11)
    ok = z2 >= -_GRAZE_TOL * v2 * v2
    z = np.sqrt(np.maximum(z2, 0.0))
    zeta = np.where(eta > 0, z, -z)
    dv = np.where(ok, np.hypot(zeta - eta, w - xi), np.nan)
    return dv, zeta, w


def _free_dv2(zeta, r1, xi, eta, r2, g2, mu):
    """ΔV² (2.39) as a function of ζ for free EI speed; inf where the transfer is open and
    outbound (never reaches EI)."""
    lam = r2 * math.cos(g2) / r1
    alpha = 2.0 * mu * (1.0 / r1 - 1.0 / r2)
    v2 = np.sqrt((zeta * zeta - alpha) / (1.0 - lam * lam))      # (2.37)
    w = lam * v2
    dv2 = (zeta - eta) ** 2 + (w - xi) ** 2
    energy = 0.5 * (zeta * zeta + w * w) - mu / r1
    return np.where((energy >= 0) & (zeta > 0), np.inf, dv2)


def stern_quartic_min_dv(perigee_altitude_m, eccentricity, nu_deg, ei_fpa_deg=-1.0,
                         ei_altitude_m=EI_ALTITUDE_M, mu=MU_WGS84_M3PS2, r_ref_m=R_REF_M):
    """Cross-check: free-EI-speed impulse at ν from the real roots of Stern's quartic (2.40)
    evaluated in (2.39).  Returns (ΔV m/s, ζ m/s, real roots)."""
    p, e, r2, mu, r_ref_m = _orbit_args(perigee_altitude_m, eccentricity, ei_altitude_m, mu, r_ref_m)
    g2 = math.radians(_check_fpa(ei_fpa_deg))
    nu = math.radians(_finite("nu_deg", nu_deg))
    r1, xi, eta = (float(x) for x in _pre_burn(nu, p, e, mu))
    lam = r2 * math.cos(g2) / r1
    alpha = 2.0 * mu * (1.0 / r1 - 1.0 / r2)
    k = 1.0 - lam * lam
    coef = [1.0, -2.0 * eta * k, -alpha + eta * eta * k * k - xi * xi * lam * lam * k,
            2.0 * alpha * eta * k, -alpha * eta * eta * k * k]
    roots = np.roots(coef)
    real = sorted(float(z.real) for z in roots if abs(z.imag) <= 1e-6 * max(1.0, abs(z)))
    if not real:
        return math.nan, math.nan, real
    vals = [float(_free_dv2(np.array(z), r1, xi, eta, r2, g2, mu)) for z in real]
    i = int(np.argmin(vals))
    return math.sqrt(vals[i]), real[i], real


def _orbit_args(perigee_altitude_m, eccentricity, ei_altitude_m, mu, r_ref_m):
    hp = _finite("perigee altitude", perigee_altitude_m)
    e = _finite("eccentricity", eccentricity)
    he = _finite("EI altitude", ei_altitude_m)
    mu, r_ref_m = _check_env(mu, r_ref_m)
    if hp < 0:
        raise ValueError(f"perigee altitude must be >= 0 m, got {hp}")
    if he < 0:
        raise ValueError(f"EI altitude must be >= 0 m, got {he}")
    if not 0.0 <= e < 1.0:
        raise ValueError(f"eccentricity must be in [0, 1), got {e}")
    if hp <= he:
        raise ValueError(f"perigee altitude {hp / 1e3:g} km must be above the EI altitude {he / 1e3:g} km "
                         "(the orbit would reach EI without a burn)")
    rp = r_ref_m + hp
    return rp * (1.0 + e), e, r_ref_m + he, mu, r_ref_m


class _Problem:
    """Inner problem at a burn true anomaly ν: min ΔV over the free EI quantity."""

    def __init__(self, mode, p, e, r2, mu, g2=None, v2=None, relation=None, n_inner=201):
        self.mode, self.p, self.e, self.r2, self.mu = mode, p, e, r2, mu
        self.g2, self.v2, self.relation, self.n_inner = g2, v2, relation, n_inner
        if mode == "relation":
            s = np.linspace(relation.s_lo, relation.s_hi, n_inner)
            vg = [relation.at(x) for x in s]
            self.s_grid = s
            self.v_grid = np.array([x[0] for x in vg])
            self.g_grid = np.radians([x[1] for x in vg])

    # -- ν feasibility: r1(ν) <= max transfer apogee
    def nu_max(self):
        if self.mode == "free":
            return math.pi
        if self.mode == "fixed":
            ra = _apogee_radius(self.v2, self.g2, self.r2, self.mu)
        else:
            ras = [_apogee_radius(v, g, self.r2, self.mu) for v, g in zip(self.v_grid, self.g_grid)]
            k = int(np.argmax(ras))
            ra = ras[k]
            lo = self.s_grid[max(k - 1, 0)]
            hi = self.s_grid[min(k + 1, len(self.s_grid) - 1)]
            if hi > lo:
                res = minimize_scalar(lambda s: -_apogee_radius(*self._vg(s), self.r2, self.mu),
                                      bounds=(lo, hi), method="bounded", options={"xatol": 1e-12 * max(1, abs(hi))})
                ra = max(ra, -res.fun)
            self.ra_max = ra
        rp = self.p / (1.0 + self.e)
        if not math.isfinite(ra):
            return math.pi
        if ra < rp * (1.0 - _GRAZE_TOL):
            return None
        if self.e == 0.0:
            return math.pi
        c = (self.p / ra - 1.0) / self.e
        if c <= -1.0:
            return math.pi
        return math.acos(min(1.0, c))

    def _vg(self, s):
        v, g = self.relation.at(s)
        return v, math.radians(g)

    # -- vectorised ΔV_min over an array of ν (grid phase)
    def dv_grid(self, nu):
        r1, xi, eta = _pre_burn(nu, self.p, self.e, self.mu)
        if self.mode == "fixed":
            return _dv_fixed(r1, xi, eta, self.r2, self.v2, self.g2, self.mu)[0]
        if self.mode == "relation":
            dv = _dv_fixed(r1[:, None], xi[:, None], eta[:, None], self.r2,
                           self.v_grid[None, :], self.g_grid[None, :], self.mu)[0]
            dv = np.where(np.isnan(dv), np.inf, dv)
            out = dv.min(axis=1)
            return np.where(np.isfinite(out), out, np.nan)
        # free: bracket ζ in [η - D, η + D] with D = ΔV at ζ = η
        d0 = np.sqrt(_free_dv2(eta, r1, xi, eta, self.r2, self.g2, self.mu))
        t = np.linspace(-1.0, 1.0, self.n_inner)
        z = eta[:, None] + d0[:, None] * t[None, :]
        f = _free_dv2(z, r1[:, None], xi[:, None], eta[:, None], self.r2, self.g2, self.mu)
        return np.sqrt(f.min(axis=1))

    # -- scalar refined inner solve at one ν: (ΔV, ζ, w, v2, g2, s)
    def solve_at(self, nu):
        r1, xi, eta = (float(x) for x in _pre_burn(nu, self.p, self.e, self.mu))
        if self.mode == "fixed":
            dv, z, w = (float(x) for x in _dv_fixed(r1, xi, eta, self.r2, self.v2, self.g2, self.mu))
            return dv, z, w, self.v2, self.g2, math.nan
        if self.mode == "relation":
            dv = _dv_fixed(r1, xi, eta, self.r2, self.v_grid, self.g_grid, self.mu)[0]
            if np.all(np.isnan(dv)):
                return (math.nan,) * 6
            k = int(np.nanargmin(dv))
            best = (float(dv[k]), float(self.s_grid[k]))
            lo = self.s_grid[max(k - 1, 0)]
            hi = self.s_grid[min(k + 1, len(self.s_grid) - 1)]
            big = 10.0 * best[0] + 1.0

            def f(s):
                v2, g2 = self._vg(s)
                d = float(_dv_fixed(r1, xi, eta, self.r2, v2, g2, self.mu)[0])
                return d if math.isfinite(d) else big
            if hi > lo:
                res = minimize_scalar(f, bounds=(lo, hi), method="bounded",
                                      options={"xatol": 1e-10 * max(1.0, abs(hi - lo))})
                if res.fun < best[0]:
                    best = (float(res.fun), float(res.x))
            s = best[1]
            v2, g2 = self._vg(s)
            dv, z, w = (float(x) for x in _dv_fixed(r1, xi, eta, self.r2, v2, g2, self.mu))
            return dv, z, w, v2, g2, s
        # free
        d0 = math.sqrt(float(_free_dv2(np.array(eta), r1, xi, eta, self.r2, self.g2, self.mu)))
        t = np.linspace(-1.0, 1.0, self.n_inner)
        zg = eta + d0 * t
        fg = _free_dv2(zg, r1, xi, eta, self.r2, self.g2, self.mu)
        k = int(np.argmin(fg))
        lo, hi = zg[max(k - 1, 0)], zg[min(k + 1, len(zg) - 1)]
        best_z, best_f = float(zg[k]), float(fg[k])
        res = minimize_scalar(lambda z: float(_free_dv2(np.array(z), r1, xi, eta, self.r2, self.g2, self.mu)),
                              bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-12 * max(1.0, d0)})
        if res.fun < best_f:
            best_z, best_f = float(res.x), float(res.fun)
        if abs(eta) <= 1e-12 * xi and best_z > 0:
            best_z = -best_z                     # symmetric in ζ at η = 0: take the direct descent
        lam = self.r2 * math.cos(self.g2) / r1
        alpha = 2.0 * self.mu * (1.0 / r1 - 1.0 / self.r2)
        v2 = math.sqrt((best_z * best_z - alpha) / (1.0 - lam * lam))
        return math.sqrt(best_f), best_z, lam * v2, v2, self.g2, math.nan


def _apogee_radius(v2, g2, r2, mu):
    H = r2 * v2 * math.cos(g2)
    p = H * H / mu
    energy = 0.5 * v2 * v2 - mu / r2
    if energy >= 0:
        return math.inf
    a = -mu / (2.0 * energy)
    return a * (1.0 + math.sqrt(max(0.0, 1.0 - p / a)))


def optimal_impulse_elliptic(perigee_altitude_m, eccentricity, ei_fpa_deg=-1.0,
                             ei_speed_mps=None, relation: Optional[EIRelation] = None,
                             ei_altitude_m=EI_ALTITUDE_M, mu=MU_WGS84_M3PS2, r_ref_m=R_REF_M,
                             n_grid=721, n_inner=201, start_nu_deg=None) -> EllipticImpulse:
    """Minimum single impulse from an orbit (perigee altitude, e) to EI at `ei_altitude_m`.

    Mode by arguments: `relation` given -> EI speed and fpa tied by the relation (ei_fpa_deg
    and ei_speed_mps ignored; must be None / default); else `ei_speed_mps` given -> fixed EI
    speed and fpa (constraint 5.11); else free EI speed with fixed fpa (Stern).
    `start_nu_deg` (optional) adds `extra['coast_from_start_s']`, the forward coast time from
    that true anomaly to the primary burn point.  For e = 0 the burn point is arbitrary
    (reported as ν = 0).  `exists` is False when no burn point reaches EI (fixed speed:
    perigee above the transfer-orbit apogee; relation: above every apogee of the relation).
    `apogee_burn_delta_v_mps` is the best impulse at apogee (nan if apogee cannot reach EI).
    """
    p, e, r2, mu, r_ref_m = _orbit_args(perigee_altitude_m, eccentricity, ei_altitude_m, mu, r_ref_m)
    n_grid = int(n_grid)
    n_inner = int(n_inner)
    if n_grid < 16 or n_inner < 16:
        raise ValueError("n_grid and n_inner must be >= 16")
    if relation is not None:
        if ei_speed_mps is not None:
            raise ValueError("give either ei_speed_mps or relation, not both")
        mode = "relation"
        prob = _Problem(mode, p, e, r2, mu, relation=relation, n_inner=n_inner)
    elif ei_speed_mps is not None:
        mode = "fixed"
        v, g, _ = _check_ei(ei_speed_mps, ei_fpa_deg, r2 - r_ref_m)
        prob = _Problem(mode, p, e, r2, mu, g2=math.radians(g), v2=v)
    else:
        mode = "free"
        g = _check_fpa(ei_fpa_deg)
        prob = _Problem(mode, p, e, r2, mu, g2=math.radians(g), n_inner=n_inner)
    hp = p / (1.0 + e) - r_ref_m
    base = dict(mode=mode, perigee_altitude_m=hp, eccentricity=e, ei_altitude_m=r2 - r_ref_m,
                mu=mu, r_ref_m=r_ref_m)

    numax = prob.nu_max()
    if numax is None:
        if mode == "fixed":
            ra = _apogee_radius(prob.v2, prob.g2, r2, mu) - r_ref_m
            why = (f"perigee altitude {hp / 1e3:g} km is above the transfer-orbit apogee "
                   f"{ra / 1e3:.3f} km: no impulsive solution")
            base.update(ei_speed_mps=prob.v2, ei_fpa_deg=math.degrees(prob.g2))
        else:
            ra = prob.ra_max - r_ref_m
            why = (f"perigee altitude {hp / 1e3:g} km is above every transfer-orbit apogee of the "
                   f"relation (max {ra / 1e3:.3f} km): no impulsive solution")
        return EllipticImpulse(False, why, **base, transfer_apogee_altitude_m=ra)

    nus = np.linspace(0.0, numax, n_grid)
    dvs = prob.dv_grid(nus)
    dvs = np.where(np.isnan(dvs), np.inf, dvs)
    k = int(np.argmin(dvs))
    cands = [(float(dvs[k]), float(nus[k]))]
    lo, hi = nus[max(k - 1, 0)], nus[min(k + 1, n_grid - 1)]
    if hi > lo:
        big = 10.0 * cands[0][0] + 1.0

        def fnu(x):
            d = prob.solve_at(x)[0]
            return d if math.isfinite(d) else big
        res = minimize_scalar(fnu, bounds=(lo, hi), method="bounded", options={"xatol": 1e-11})
        cands.append((float(res.fun), float(res.x)))
    for x in (0.0, numax):
        d = prob.solve_at(x)[0]
        if math.isfinite(d):
            cands.append((d, x))
    nu_best = min(cands)[1]

    sols = []
    for nu in {nu_best, (TWO_PI - nu_best) % TWO_PI}:
        dv, z, w, v2, g2, s = prob.solve_at(nu)
        if not math.isfinite(dv):
            continue
        r1, xi, eta = (float(x) for x in _pre_burn(nu, p, e, mu))
        tof, rng = _time_to_descending_radius(r1, z, w, r2, mu)
        sols.append(dict(nu=nu, dv=dv, z=z, w=w, v2=v2, g2=g2, s=s, r1=r1, xi=xi, eta=eta,
                         tof=tof, rng=rng))
    if not sols:
        return EllipticImpulse(False, "no feasible burn point found", **base)
    sols.sort(key=lambda d: (d["tof"] if math.isfinite(d["tof"]) else math.inf))
    S = sols[0]
    M = sols[1] if len(sols) > 1 else sols[0]
    T = transfer_orbit(S["v2"], math.degrees(S["g2"]), r2 - r_ref_m, mu, r_ref_m)
    dr, da = S["z"] - S["eta"], S["w"] - S["xi"]
    v1 = math.hypot(S["xi"], S["eta"])
    cosang = (dr * S["eta"] + da * S["xi"]) / (S["dv"] * v1) if S["dv"] > 0 else 1.0
    apo = prob.solve_at(math.pi) if e > 0 else (S["dv"],)
    extra = {}
    if start_nu_deg is not None and e > 0:
        extra["start_nu_deg"] = float(start_nu_deg)
        extra["coast_from_start_s"] = _time_between_true_anomalies(
            math.radians(float(start_nu_deg)), S["nu"], p, e, mu)
    return EllipticImpulse(
        True, "", **base,
        nu_deg=math.degrees(S["nu"]) % 360.0, mirror_nu_deg=math.degrees(M["nu"]) % 360.0,
        delta_v_mps=S["dv"], impulse_radial_mps=dr, impulse_along_mps=da,
        delta_deg=math.degrees(math.asin(max(-1.0, min(1.0, dr / S["dv"])))) if S["dv"] > 0 else 0.0,
        thrust_angle_from_velocity_deg=math.degrees(math.acos(max(-1.0, min(1.0, cosang)))),
        burn_altitude_m=S["r1"] - r_ref_m, pre_burn_speed_mps=v1,
        pre_burn_fpa_deg=math.degrees(math.atan2(S["eta"], S["xi"])),
        post_burn_speed_mps=math.hypot(S["z"], S["w"]),
        post_burn_fpa_deg=math.degrees(math.atan2(S["z"], S["w"])),
        ei_speed_mps=S["v2"], ei_fpa_deg=math.degrees(S["g2"]), relation_parameter=S["s"],
        time_to_ei_s=S["tof"], range_angle_deg=math.degrees(S["rng"]),
        mirror_time_to_ei_s=M["tof"],
        transfer_apogee_altitude_m=T.apogee_altitude_m, transfer_perigee_altitude_m=T.perigee_altitude_m,
        apogee_burn_delta_v_mps=apo[0] if math.isfinite(apo[0]) else math.nan, extra=extra)


def optimal_impulse_for_case(case, ei_fpa_deg=-1.0, ei_speed_mps=None, relation=None,
                             ei_altitude_m=EI_ALTITUDE_M, mu=MU_WGS84_M3PS2, **kw) -> EllipticImpulse:
    """`optimal_impulse_elliptic` for a catalogue case (deorbit_guidance.cases.Case); the
    case's initial true anomaly is used for `extra['coast_from_start_s']`.  Uses the case
    catalogue's reference radius (R_REF_M)."""
    return optimal_impulse_elliptic(case.perigee_altitude_m, case.eccentricity, ei_fpa_deg=ei_fpa_deg,
                                    ei_speed_mps=ei_speed_mps, relation=relation,
                                    ei_altitude_m=ei_altitude_m, mu=mu, r_ref_m=R_REF_M,
                                    start_nu_deg=case.true_anomaly_deg, **kw)
