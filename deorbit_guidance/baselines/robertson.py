"""Robertson's impulsive deorbit from a circular orbit (thesis eqs. 2.1-2.21, Table 4.2)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from ..constants import EI_ALTITUDE_M, MU_WGS84_M3PS2, R_REF_M
from .transfer import (
    GRAZE_TOL,
    TWO_PI,
    check_ei,
    check_env,
    check_finite,
    time_to_descending_radius,
    transfer_orbit,
)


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
    h0 = check_finite("altitude", altitude_m)
    v, g, he = check_ei(ei_speed_mps, ei_fpa_deg, ei_altitude_m)
    mu, r_ref_m = check_env(mu, r_ref_m)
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
    if c > 1.0 + GRAZE_TOL:
        return CircularImpulse(False, f"circular orbit at {h0 / 1e3:g} km is above the transfer-orbit "
                               f"apogee {T.apogee_altitude_m / 1e3:.3f} km: no impulsive solution",
                               **base)
    vd = math.sqrt(vd2)
    gd = -math.acos(min(1.0, c))                                  # (2.4), descending
    dv_r = vd * math.sin(gd)
    dv_a = vd * math.cos(gd) - V0
    dv = math.hypot(dv_r, dv_a)                                   # (2.5)
    delta = math.degrees(math.asin(max(-1.0, min(1.0, dv_r / dv)))) if dv > 0 else 0.0   # (2.6)
    tof, rng = time_to_descending_radius(r0, vd * math.sin(gd), vd * math.cos(gd), T.ei_radius_m, mu)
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
    h0 = check_finite("altitude", altitude_m)
    v, g, he = check_ei(ei_speed_mps, ei_fpa_deg, ei_altitude_m)
    mu, r_ref_m = check_env(mu, r_ref_m)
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


