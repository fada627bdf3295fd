"""Nondimensional scaling used inside the solver (thesis Sec. 3.2).

Length R0, velocity sqrt(μ/R0), time sqrt(R0³/μ), mass m_ref (the mass at the start of
the solve), so μ = 1 and every unknown is O(1). Nothing outside the solver sees these.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .constants import R_REF_M, Vehicle


@dataclass(frozen=True)
class Scales:
    mu_m3ps2: float
    mass_kg: float
    length_m: float = R_REF_M

    @property
    def velocity_mps(self) -> float:
        return math.sqrt(self.mu_m3ps2 / self.length_m)

    @property
    def time_s(self) -> float:
        return math.sqrt(self.length_m ** 3 / self.mu_m3ps2)

    @property
    def accel_mps2(self) -> float:
        return self.mu_m3ps2 / self.length_m ** 2


@dataclass(frozen=True)
class Engine:
    """Nondimensional engine: thrust acceleration at unit mass and mass flow (m' = -q).

    j2 = J2·(R_eq/R0)² when the guidance models J2 on burns (0: Keplerian); time_unit_s is
    the time scale, which burn segments are sized in (arcs.segments_for works in seconds)."""
    thrust: float
    q: float
    j2: float = 0.0
    time_unit_s: float = 806.8

    @staticmethod
    def from_vehicle(vehicle: Vehicle, scales: Scales, j2: float = 0.0) -> "Engine":
        return Engine(vehicle.thrust_n / (scales.mass_kg * scales.accel_mps2),
                      vehicle.mass_flow_kgps * scales.time_s / scales.mass_kg, j2, scales.time_s)
