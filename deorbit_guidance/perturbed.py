"""Zonal-gravity coasts for the J2-aware guidance (independent of the plant's code).

J2 only (the thesis's model, eqs. 3.22-3.24), in SI units. The coast to EI runs every
guidance cycle, so it is a fixed-step classical Runge-Kutta on scalars, compiled with numba
(cached on disk, as arc_kernels): at the 5-s step its EI state differs from a tight DOP853 by millimetres
(tests/test_perturbed.py), far below the J2 offset iteration's tolerance, at about a
tenth of the cost of scipy's adaptive DOP853 on these short arcs. The EI crossing is
found by Newton on the length of the last step.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .constants import J2, R_EQ_J2_M

STEP_S = 5.0                   # coast to EI
MANUAL_STEP_S = 10.0           # manual coast (once per plan; decimetres over 8 h)
_K = 1.5 * J2 * R_EQ_J2_M ** 2


@njit(cache=True, error_model="numpy")
def _acc(x, y, z, mu):
    """J2 gravity acceleration (3.22-3.24) at (x, y, z)."""
    r2 = x * x + y * y + z * z
    k = _K / r2
    q = 5.0 * z * z / r2
    f = -mu / (r2 * math.sqrt(r2))
    a = f * (1.0 - k * (q - 1.0))
    return a * x, a * y, f * (1.0 - k * (q - 3.0)) * z


@njit(cache=True, error_model="numpy")
def _rk4(x, y, z, vx, vy, vz, h, mu):
    """One classical Runge-Kutta step of the J2 coast from (x, y, z, vx, vy, vz)."""
    h2 = 0.5 * h
    ax1, ay1, az1 = _acc(x, y, z, mu)
    x2, y2, z2 = x + h2 * vx, y + h2 * vy, z + h2 * vz
    vx2, vy2, vz2 = vx + h2 * ax1, vy + h2 * ay1, vz + h2 * az1
    ax2, ay2, az2 = _acc(x2, y2, z2, mu)
    x3, y3, z3 = x + h2 * vx2, y + h2 * vy2, z + h2 * vz2
    vx3, vy3, vz3 = vx + h2 * ax2, vy + h2 * ay2, vz + h2 * az2
    ax3, ay3, az3 = _acc(x3, y3, z3, mu)
    x4, y4, z4 = x + h * vx3, y + h * vy3, z + h * vz3
    vx4, vy4, vz4 = vx + h * ax3, vy + h * ay3, vz + h * az3
    ax4, ay4, az4 = _acc(x4, y4, z4, mu)
    h6 = h / 6.0
    return (x + h6 * (vx + 2.0 * (vx2 + vx3) + vx4), y + h6 * (vy + 2.0 * (vy2 + vy3) + vy4),
            z + h6 * (vz + 2.0 * (vz2 + vz3) + vz4), vx + h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4),
            vy + h6 * (ay1 + 2.0 * (ay2 + ay3) + ay4), vz + h6 * (az1 + 2.0 * (az2 + az3) + az4))


@njit(cache=True, error_model="numpy")
def _radius(s):
    return math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])


@njit(cache=True, error_model="numpy")
def _radial_rate(s):
    return (s[0] * s[3] + s[1] * s[4] + s[2] * s[5]) / _radius(s)


@njit(cache=True, error_model="numpy")
def _coast_kernel(s, n, h, mu):
    for _ in range(n):
        s = _rk4(s[0], s[1], s[2], s[3], s[4], s[5], h, mu)
    return s


@njit(cache=True, error_model="numpy")
def _to_radius_kernel(s, radius_m, mu, t_end, step_s):
    """(found, t, state) at the first descending crossing of radius_m before t_end."""
    t = 0.0
    while t < t_end:
        nxt = _rk4(s[0], s[1], s[2], s[3], s[4], s[5], step_s, mu)
        if _radius(nxt) <= radius_m and _radial_rate(nxt) < 0.0:
            tau = step_s * (_radius(s) - radius_m) / (_radius(s) - _radius(nxt))
            for _ in range(8):                      # Newton on the last step's length
                hit = _rk4(s[0], s[1], s[2], s[3], s[4], s[5], tau, mu)
                g = _radius(hit) - radius_m
                tau -= g / _radial_rate(hit)
                if abs(g) < 1e-7:
                    break
            return True, t + tau, _rk4(s[0], s[1], s[2], s[3], s[4], s[5], tau, mu)
        s, t = nxt, t + step_s
    return False, t, s


def _state(r_m, v_mps):
    r, v = np.asarray(r_m, float), np.asarray(v_mps, float)
    return (float(r[0]), float(r[1]), float(r[2]), float(v[0]), float(v[1]), float(v[2]))


def coast_j2(r_m, v_mps, dt_s, mu, step_s=MANUAL_STEP_S):
    """State (r, v) after coasting dt_s under J2 (the J2-aware guidance's manual coast)."""
    s = _state(r_m, v_mps)
    if dt_s > 0:
        n = max(1, math.ceil(dt_s / step_s))
        s = _coast_kernel(s, n, dt_s / n, float(mu))
    return np.array(s[:3]), np.array(s[3:])


def coast_to_radius_j2(r_m, v_mps, radius_m, mu, t_guess_s, step_s=STEP_S):
    """State (t, r, v) at the first descending crossing of `radius_m` under J2, or None."""
    found, t, s = _to_radius_kernel(_state(r_m, v_mps), float(radius_m), float(mu),
                                    1.5 * t_guess_s + 600.0, float(step_s))
    if not found:
        return None
    return t, np.array(s[:3]), np.array(s[3:])


def compile_all():
    """Compile (or load from the cache) the kernels."""
    coast_to_radius_j2(np.array([7e6, 0.0, 0.0]), np.array([0.0, -100.0, 7.5e3]), 6.9e6, 3.986e14, 60.0)
    coast_j2(np.array([7e6, 0.0, 0.0]), np.array([0.0, 0.0, 7.5e3]), 20.0, 3.986e14)
