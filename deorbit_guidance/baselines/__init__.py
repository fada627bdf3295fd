"""Baseline (reference) deorbit solutions that need no ROS and no finite-burn solver.

`impulsive` holds the impulsive deorbit analyses of Baldwin (2010) Ch. 2, Sec. 4.1 and
Sec. 5.2: Robertson's circular-orbit procedure, the transfer-orbit apogee limit and the
optimal impulsive deorbit point on an elliptic orbit (free, fixed or functionally related
EI speed). SI units at the boundary (m, m/s, s; angles in degrees where named *_deg).
"""
from .impulsive import (  # noqa: F401
    CircularImpulse,
    EIRelation,
    EllipticImpulse,
    TransferOrbit,
    circular_impulse,
    circular_impulse_thesis_model,
    optimal_impulse_elliptic,
    optimal_impulse_for_case,
    stern_quartic_min_dv,
    transfer_apogee_altitude_m,
    transfer_orbit,
)
