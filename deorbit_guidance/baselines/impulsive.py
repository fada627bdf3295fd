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
from .robertson import CircularImpulse, circular_impulse, circular_impulse_thesis_model
from .stern import (
                    EIRelation,
                    EllipticImpulse,
                    optimal_impulse_elliptic,
                    optimal_impulse_for_case,
                    stern_quartic_min_dv,
)
from .transfer import TransferOrbit, transfer_apogee_altitude_m, transfer_orbit

__all__ = ["CircularImpulse", "EIRelation", "EllipticImpulse", "TransferOrbit", "circular_impulse",
           "circular_impulse_thesis_model", "optimal_impulse_elliptic", "optimal_impulse_for_case",
           "stern_quartic_min_dv", "transfer_apogee_altitude_m", "transfer_orbit"]
