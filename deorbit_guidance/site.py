"""Rotating-Earth landing-site geometry (thesis Sec. 3.4): 1_HAC(t), the two points where
the site's latitude circle meets the orbit plane, and crossrange / range angle at EI.

SI units; angles in radians unless the name says _deg. The Earth rotation angle at t = 0
(Greenwich sidereal angle) comes from the Profile (default 0, `thesis` 351.06°).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .constants import Profile, Site
from .kepler import mean_anomaly


def site_unit_vector(site: Site, profile: Profile, t_s: float) -> np.ndarray:
    """ECI unit vector of the site at time t (spherical Earth)."""
    lat = math.radians(site.lat_deg)
    lon = math.radians(site.lon_deg + profile.earth_angle_deg) + profile.omega_earth_radps * t_s
    return np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])


def site_eci_longitude(site: Site, profile: Profile, t_s: float) -> float:
    return math.radians(site.lon_deg + profile.earth_angle_deg) + profile.omega_earth_radps * t_s


@dataclass(frozen=True)
class TargetPoint:
    """One intersection of the site latitude circle with the orbit plane."""
    unit: np.ndarray          # fixed ECI unit vector (1_HACk)
    site_time_s: float        # next time the rotating site passes through it (t_k)
    vehicle_time_s: float     # Kepler time of flight of the vehicle to its direction (t_vk)


def plane_intersections(r_m, v_m, site: Site, profile: Profile, t_s: float, mu: float):
    """The two target points 1_HAC1, 1_HAC2 for the orbit (r, v) at time t_s.

    Raises ValueError when the orbit inclination is below the site latitude (the site is
    never in the orbit plane).
    """
    r = np.asarray(r_m, float)
    v = np.asarray(v_m, float)
    n = np.cross(r, v)
    n /= np.linalg.norm(n)
    lat = math.radians(site.lat_deg)
    rho = math.hypot(n[0], n[1])
    c = -n[2] * math.tan(lat) / rho if rho > 0 else float("inf")
    if abs(c) > 1:
        raise ValueError("the landing site never lies in the orbit plane (inclination below site latitude)")
    beta = math.atan2(n[1], n[0])
    lon_site = site_eci_longitude(site, profile, t_s)
    pts = []
    for sgn in (1.0, -1.0):
        alpha = beta + sgn * math.acos(c)
        u = np.array([math.cos(lat) * math.cos(alpha), math.cos(lat) * math.sin(alpha), math.sin(lat)])
        t_site = ((alpha - lon_site) % (2 * math.pi)) / profile.omega_earth_radps
        pts.append(TargetPoint(u, t_s + t_site, t_s + time_to_direction(r, v, u, mu)))
    pts.sort(key=lambda p: p.site_time_s)
    return pts


def time_to_direction(r_m, v_mps, u, mu: float) -> float:
    """Two-body time for the vehicle to reach the in-plane direction of u."""
    r = np.asarray(r_m, float)
    v = np.asarray(v_mps, float)
    h = np.cross(r, v)
    hn = np.linalg.norm(h)
    rn = np.linalg.norm(r)
    e_vec = np.cross(v, h) / mu - r / rn
    e = np.linalg.norm(e_vec)
    p = hn * hn / mu
    a = p / (1 - e * e)
    if e < 1e-10:
        e_hat = r / rn
    else:
        e_hat = e_vec / e
    q_hat = np.cross(h / hn, e_hat)
    nu0 = math.atan2(r @ q_hat, r @ e_hat)
    up = u - (u @ h / hn) * h / hn
    nu1 = math.atan2(up @ q_hat, up @ e_hat)

    n_mean = math.sqrt(mu / a ** 3)
    return float(((mean_anomaly(nu1, e) - mean_anomaly(nu0, e)) % (2 * math.pi)) / n_mean)


def crossrange_rad(r_ei, v_ei, t_ei_s, site: Site, profile: Profile, target_unit) -> float:
    """Crossrange at EI by the profile's definition (see Profile)."""
    s = site_unit_vector(site, profile, t_ei_s)
    if profile.crossrange == "target":
        return math.acos(max(-1.0, min(1.0, float(s @ target_unit))))
    n = np.cross(r_ei, v_ei)
    n /= np.linalg.norm(n)
    return abs(math.asin(max(-1.0, min(1.0, float(s @ n)))))


def site_crossrange_rad(t_ei_s, config, target_unit, normal):
    """Crossrange (rad) of the site at EI times t_ei_s (vectorised) for a fixed EI orbit
    normal: what the outer loop predicts across its search window."""
    prof, site = config.profile, config.site
    lat = math.radians(site.lat_deg)
    lon = math.radians(site.lon_deg + prof.earth_angle_deg) + prof.omega_earth_radps * np.asarray(t_ei_s)
    s = np.stack([math.cos(lat) * np.cos(lon), math.cos(lat) * np.sin(lon), np.full_like(lon, math.sin(lat))], -1)
    if prof.crossrange == "target":
        return np.arccos(np.clip(s @ target_unit, -1, 1))
    return np.abs(np.arcsin(np.clip(s @ normal, -1, 1)))


def range_angle_rad(r_ei, target_unit) -> float:
    """Θ_f: angle from the EI position to the targeted point (thesis 3.30)."""
    return math.acos(max(-1.0, min(1.0, float(np.asarray(r_ei) @ target_unit / np.linalg.norm(r_ei)))))
