"""Shorter flights for the slow tests: the same case, started shortly before its opportunity.

Most of a catalogue flight is the manual coast (circular-1 to 28.615 N 120 W: 34,400 s of
37,500 s). `later_start` gives the flight that starts at t = 0 where the case is at t_s: the
state coasted t_s by the plant itself (engine off, 1-s steps as in `fly`), and the site's
longitude advanced by the Earth's rotation in t_s, so the guidance sees the same geometry
(the site enters only as longitude + Earth angle + ω t; the zonal plants do not see it).
Skipping whole orbits (`periods`) keeps a circular orbit's burn starts where they were; the
first plan from the later state may still pick another opportunity than the flight from t = 0
(its search reaches further ahead), so a test that checks the numbers of one opportunity flies
from t = 0.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from deorbit_guidance.closed_loop import make_plant
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import Site
from deorbit_guidance.kepler import orbital_period_s


def periods(config: GuidanceConfig, r, v, n: int) -> float:
    """n orbital periods of the state (a skip that keeps the burn starts of a circular orbit's
    search where they were)."""
    return n * orbital_period_s(np.asarray(r, float), np.asarray(v, float), config.profile.mu_m3ps2)


def later_start(config: GuidanceConfig, r, v, t_s: float, plant_gravity: str = "kepler"):
    """(config, r, v) of the flight from t = 0 that sees what the case sees from t_s."""
    plant = make_plant(config, r, v, config.vehicle.mass_kg, plant_gravity)
    while plant.t_s < t_s - 1e-9:
        plant.advance(min(1.0, t_s - plant.t_s), False)
    site = config.site
    lon = site.lon_deg + math.degrees(config.profile.omega_earth_radps * t_s)
    lon = (lon + 180.0) % 360.0 - 180.0
    moved = Site("custom", site.lat_deg, lon)
    return replace(config, site=moved), np.array(plant.r_m, float), np.array(plant.v_mps, float)


def site_arg(config: GuidanceConfig) -> str:
    """The config's site as `deorbit sim --site LAT,LON`."""
    return f"{config.site.lat_deg!r},{config.site.lon_deg!r}"


def state_arg(r, v) -> str:
    """A state as `deorbit sim --state x,y,z,vx,vy,vz`."""
    return ",".join(repr(float(c)) for c in (*r, *v))
