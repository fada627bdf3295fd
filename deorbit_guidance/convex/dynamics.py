"""Nondimensional dynamics of the convex method: gravity (Kepler + optional J2), the exact
propagation of a discretised thrust history, and the exact coast map to EI with its Jacobian.
J2 is the guidance's one J2 model (`perturbed.j2_perturbation`, with j2 = J2·(R_eq/R0)²).

Units are those of `deorbit_guidance.units.Scales` (R0, √(R0³/μ), √(μ/R0); μ = 1) with the
mass unit the mass at the start of the solve, so z = ln m starts at 0. The thrust history is
the one the SOCP discretises: acceleration u(t) and its bound σ(t) piecewise linear between
the nodes (trapezoidal rule, Pinson 7.1), ż = −σ/c (Pinson 5.34).
"""
from __future__ import annotations

import math

import numpy as np

from ..kepler import propagate, time_to_radius
from ..perturbed import coast_to_radius_j2, j2_acceleration, j2_perturbation


def gravity(r, j2):
    """Gravity acceleration at r (batched): −r/|r|³ plus J2 (perturbed.j2_acceleration) when j2 > 0."""
    rn = np.sqrt((r * r).sum(-1))[..., None]
    g = -r / rn ** 3
    if j2:
        g = g + j2_acceleration(r, j2)
    return g


def gravity_gradient(r):
    """Kepler gravity gradient ∂g/∂r = −(I − 3 r̂r̂ᵀ)/|r|³ (batched, (..., 3, 3))."""
    rn = np.sqrt((r * r).sum(-1))
    rh = r / rn[..., None]
    return -(np.eye(3) - 3.0 * rh[..., :, None] * rh[..., None, :]) / rn[..., None, None] ** 3


def propagate_burn(r0, v0, times, u, sigma, c, j2, substeps=2):
    """Exact (RK4) propagation of r, v under u(t) + g(r), u linear between the nodes, and
    z(t) = −∫σ/c (exact for linear σ). Returns r (N, 3), v (N, 3), z (N) at the nodes."""
    n = len(times)
    rs = np.empty((n, 3))
    vs = np.empty((n, 3))
    zs = np.zeros(n)
    r = np.array(r0, float)
    v = np.array(v0, float)
    rs[0], vs[0] = r, v
    for j in range(1, n):
        h = (times[j] - times[j - 1]) / substeps
        ua, ub = u[j - 1], u[j]
        for k in range(substeps):
            f0 = k / substeps
            fm = (k + 0.5) / substeps
            f1 = (k + 1) / substeps
            u0 = ua + (ub - ua) * f0
            um = ua + (ub - ua) * fm
            u1 = ua + (ub - ua) * f1
            a1 = _acc(r, j2) + u0
            r2, v2 = r + 0.5 * h * v, v + 0.5 * h * a1
            a2 = _acc(r2, j2) + um
            r3, v3 = r + 0.5 * h * v2, v + 0.5 * h * a2
            a3 = _acc(r3, j2) + um
            r4, v4 = r + h * v3, v + h * a3
            a4 = _acc(r4, j2) + u1
            r = r + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        rs[j], vs[j] = r, v
        zs[j] = zs[j - 1] - 0.5 * (times[j] - times[j - 1]) * (sigma[j] + sigma[j - 1]) / c
    return rs, vs, zs


def _acc(r, j2):
    """Gravity at one position r (Kepler, plus perturbed.j2_perturbation when j2 > 0)."""
    x, y, z = r
    r2 = x * x + y * y + z * z
    rn = math.sqrt(r2)
    f = -1.0 / (r2 * rn)
    if not j2:
        return np.array([f * x, f * y, f * z])
    gx, gy, gz = j2_perturbation(float(x), float(y), float(z), j2)
    return np.array([f * x + gx, f * y + gy, f * z + gz])


def coast(r, v, dt, j2, scales=None):
    """State after a coast of dt (Kepler analytic, or J2 by perturbed.coast_j2)."""
    if dt <= 0:
        return np.array(r, float), np.array(v, float)
    if not j2:
        r1, v1, _ = propagate(np.asarray(r, float), np.asarray(v, float), float(dt), want_stm=False)
        return r1, v1
    from ..perturbed import coast_j2
    L, T, V = scales.length_m, scales.time_s, scales.velocity_mps
    r1, v1 = coast_j2(np.asarray(r) * L, np.asarray(v) * V, dt * T, scales.mu_m3ps2)
    return r1 / L, v1 / V


FD_STEP = 1e-7          # nondimensional (0.6 m, 0.8 mm/s): forward differences of the J2 coast


class CoastMap:
    """Exact coast from the burn end x_w = (r, v) to the first descending crossing of the EI
    radius: F(x_w) = (t_EI, r_EI, v_EI), with its Jacobian for the successive convexification:
    Kepler: the event-corrected STM ∂(r, v)_EI/∂x_w = (I − ẋ r̂ᵀ/(r̂·v)) Φ (Battin's Φ);
    J2 (perturbed.coast_to_radius_j2): forward differences of the same coast."""

    def __init__(self, r_ei, j2, scales):
        self.r_ei = r_ei
        self.j2 = j2
        self.scales = scales

    def __call__(self, r, v, jacobian=True):
        """(t, r_EI, v_EI, D) or None when the coast does not reach the EI radius."""
        r = np.asarray(r, float)
        v = np.asarray(v, float)
        if np.linalg.norm(r) <= self.r_ei:
            return None
        t = time_to_radius(r, v, self.r_ei)
        if not np.isfinite(t):
            return None
        re, ve, stm = propagate(r, v, float(t), want_stm=jacobian)
        if self.j2:
            hit = self._j2(r, v, t)
            if hit is None:
                return None
            t, re, ve = hit
            if not jacobian:
                return t, re, ve, None
            # J2 changes the EI sensitivities by ~10 % over a half-orbit coast: forward
            # differences of the J2 coast itself (each ends on the EI radius: event-corrected)
            D = np.empty((6, 6))
            x0, xe = np.r_[r, v], np.r_[re, ve]
            for i in range(6):
                x = x0.copy()
                x[i] += FD_STEP
                h = self._j2(x[:3], x[3:], t)
                if h is None:
                    return None
                D[:, i] = (np.r_[h[1], h[2]] - xe) / FD_STEP
            return t, re, ve, D
        if not jacobian:
            return t, re, ve, None
        rh = re / np.linalg.norm(re)
        xdot = np.r_[ve, -re / np.linalg.norm(re) ** 3]
        proj = np.eye(6) - np.outer(xdot, np.r_[rh, np.zeros(3)]) / float(rh @ ve)
        return t, re, ve, proj @ stm


    def _j2(self, r, v, t_guess):
        sc = self.scales
        L, T, V = sc.length_m, sc.time_s, sc.velocity_mps
        hit = coast_to_radius_j2(r * L, v * V, self.r_ei * L, sc.mu_m3ps2, t_guess * T)
        if hit is None:
            return None
        return hit[0] / T, hit[1] / L, hit[2] / V


def rtn_frame(r, v):
    """Rows: radial, along-track, orbit-normal unit vectors of (r, v)."""
    er = r / np.linalg.norm(r)
    n = np.cross(r, v)
    en = n / np.linalg.norm(n)
    return np.array([er, np.cross(en, er), en])


def full_thrust(ctx, times):
    """T/m and its derivative along a full-thrust burn, m = 1 − q t (q = T/c), and z = ln m."""
    q = ctx.T / ctx.c
    m = 1.0 - q * times
    return ctx.T / m, np.log(m)
