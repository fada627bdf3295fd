"""The guidance's J2 model and its zonal-gravity coasts (independent of the plant's code).

J2 only (the thesis's model, eqs. 3.22-3.24). `j2_perturbation_r` is the one definition of
the J2 acceleration on the guidance side (`j2_perturbation`: the same from a position alone):
compiled scalar code on float64 or complex128 (complex-step Jacobians), in any units through
μ·J2·R_eq² (SI: μ·`J2_REQ2_M2`; solver units, μ = 1: `j2_nondimensional`). The J2 coasts
here, the burn kernel (`arc_kernels.burn_arc_kernel`: numba inlines the call), the batched
`j2_acceleration` (the numpy burn segment, the convex method's gravity) and the convex
method's RK4 call it. The plant keeps its own model on purpose (`sim_node.gravity`,
docs/architecture.md rule 7). Numba checks only the caller's file for a stale cache: after
editing `j2_perturbation_r`, clear the numba files of `arc_kernels` in `__pycache__` too
(tests/test_arcs.py compares the kernel with the numpy segment and fails on a stale kernel).

The coast to EI runs every guidance cycle, so it is a fixed-step classical Runge-Kutta on
scalars, compiled with numba (cached on disk, as arc_kernels): at the 5-s step its EI state
differs from a tight DOP853 by millimetres (tests/test_perturbed.py), far below the J2 offset
iteration's tolerance, at about a tenth of the cost of scipy's adaptive DOP853 on these short
arcs. The EI crossing is found by Newton on the length of the last step.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .constants import J2, R_EQ_J2_M

STEP_S = 5.0                   # coast to EI
MANUAL_STEP_S = 10.0           # manual coast (once per plan; decimetres over 8 h)
J2_REQ2_M2 = J2 * R_EQ_J2_M ** 2       # J2·R_eq² (m²): times μ, the SI coefficient of j2_perturbation


def j2_nondimensional(length_m: float) -> float:
    """The J2 coefficient of j2_perturbation in solver units (μ = 1, lengths in length_m):
    J2·(R_eq/R0)², `Engine.j2`."""
    if not (math.isfinite(length_m) and length_m > 0.0):
        raise ValueError(f"length unit must be finite and positive, got {length_m!r}")
    return J2 * (R_EQ_J2_M / length_m) ** 2


@njit(cache=True, error_model="numpy")
def j2_perturbation_r(x, y, z, r2, rn, mu_j2_req2):
    """J2 part of the gravity acceleration at (x, y, z) (3.22-3.24), with r2 = x² + y² + z² and
    rn = √r2 that the caller has already (a hot loop: one complex square root less);
    mu_j2_req2 = μ·J2·R_eq² in the caller's units; float64 or complex128. The caller keeps
    r ≠ 0 (numba raises on a complex division by zero)."""
    z2 = z * z / r2
    k = -1.5 * mu_j2_req2 / (r2 * r2 * rn)
    kxy = k * (1 - 5 * z2)
    return kxy * x, kxy * y, k * (3 - 5 * z2) * z


@njit(cache=True, error_model="numpy")
def j2_perturbation(x, y, z, mu_j2_req2):
    """J2 part of the gravity acceleration at (x, y, z): j2_perturbation_r with r² and |r|."""
    r2 = x * x + y * y + z * z
    return j2_perturbation_r(x, y, z, r2, np.sqrt(r2), mu_j2_req2)


@njit(cache=True, error_model="numpy")
def _j2_rows(r, mu_j2_req2, out):
    for b in range(r.shape[0]):
        out[b, 0], out[b, 1], out[b, 2] = j2_perturbation(r[b, 0], r[b, 1], r[b, 2], mu_j2_req2)
    return out


def j2_acceleration(r, j2):
    """J2 acceleration at positions r (..., 3), batched (float or complex): j2_perturbation
    row by row (compiled), j2 = μ·J2·R_eq² in r's units (solver units: j2_nondimensional)."""
    r = np.asarray(r)
    if r.shape[-1:] != (3,):
        raise ValueError(f"positions must have a last axis of 3, got shape {r.shape}")
    rows = np.ascontiguousarray(r.reshape(-1, 3), dtype=np.result_type(r, float))
    out = _j2_rows(rows, float(j2), np.empty_like(rows))
    return out.reshape(r.shape)


@njit(cache=True, error_model="numpy")
def _acc(x, y, z, mu):
    """Gravity acceleration (point mass + J2) at (x, y, z), SI."""
    r2 = x * x + y * y + z * z
    rn = math.sqrt(r2)
    f = -mu / (r2 * rn)
    jx, jy, jz = j2_perturbation_r(x, y, z, r2, rn, mu * J2_REQ2_M2)
    return f * x + jx, f * y + jy, f * z + jz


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
    for dtype in (np.float64, np.complex128):
        j2_acceleration(np.ones((1, 3), dtype), 1e-3)
    coast_to_radius_j2(np.array([7e6, 0.0, 0.0]), np.array([0.0, -100.0, 7.5e3]), 6.9e6, 3.986e14, 60.0)
    coast_j2(np.array([7e6, 0.0, 0.0]), np.array([0.0, 0.0, 7.5e3]), 20.0, 3.986e14)
