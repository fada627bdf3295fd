"""Zonal-gravity coast to EI for the J2-aware guidance (independent of the plant's code).

DOP853 with event location on the descending EI crossing, J2 only (the thesis's model,
eqs. 3.22-3.24), in SI units.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .constants import J2, R_EQ_J2_M


def _rhs(t, y, mu):
    r = y[:3]
    rn2 = r @ r
    rn = np.sqrt(rn2)
    z2 = r[2] * r[2] / rn2
    k = 1.5 * J2 * R_EQ_J2_M ** 2 / rn2
    a = -mu * r / (rn2 * rn) * np.array([1 - k * (5 * z2 - 1), 1 - k * (5 * z2 - 1), 1 - k * (5 * z2 - 3)])
    return np.r_[y[3:], a]


def coast_j2(r_m, v_mps, dt_s, mu):
    """State (r, v) after coasting dt_s under J2 (the J2-aware guidance's manual coast)."""
    if dt_s <= 0:
        return np.asarray(r_m, float), np.asarray(v_mps, float)
    sol = solve_ivp(_rhs, (0.0, dt_s), np.r_[r_m, v_mps], method="DOP853", rtol=1e-11, atol=1e-5,
                    args=(mu,))
    y = sol.y[:, -1]
    return y[:3], y[3:]


def coast_to_radius_j2(r_m, v_mps, radius_m, mu, t_guess_s):
    """State (t, r, v) at the first descending crossing of `radius_m` under J2, or None."""
    def ev(t, y, mu):
        return np.linalg.norm(y[:3]) - radius_m
    ev.terminal = True
    ev.direction = -1
    t_end = 1.5 * t_guess_s + 600.0
    sol = solve_ivp(_rhs, (0.0, t_end), np.r_[r_m, v_mps], method="DOP853", rtol=1e-11, atol=1e-5,
                    args=(mu,), events=ev)
    if not sol.t_events[0].size:
        return None
    y = sol.y_events[0][0]
    return float(sol.t_events[0][0]), y[:3], y[3:]
