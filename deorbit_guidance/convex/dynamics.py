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
from numba import njit

from ..kepler import mean_anomaly, propagate, time_to_radius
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
    z(t) = −∫σ/c (exact for linear σ). Returns r (N, 3), v (N, 3), z (N) at the nodes.
    Compiled (numba, `_propagate_burn_kernel`): it runs once per successive iteration."""
    times = np.ascontiguousarray(times, dtype=float)
    n = len(times)
    rs = np.empty((n, 3))
    vs = np.empty((n, 3))
    zs = np.zeros(n)
    _propagate_burn_kernel(np.asarray(r0, float), np.asarray(v0, float), times,
                           np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(sigma, dtype=float),
                           float(c), float(j2), int(substeps), rs, vs, zs)
    return rs, vs, zs


@njit(cache=True, error_model="numpy")
def _acc3(x, y, z, j2):
    """Gravity at one position (Kepler, plus perturbed.j2_perturbation when j2 > 0)."""
    r2 = x * x + y * y + z * z
    f = -1.0 / (r2 * math.sqrt(r2))
    if j2 == 0.0:
        return f * x, f * y, f * z
    gx, gy, gz = j2_perturbation(x, y, z, j2)
    return f * x + gx, f * y + gy, f * z + gz


@njit(cache=True, error_model="numpy")
def _rk4_stage(r, v, rp, vp, ua, ub, f, step, j2, a, rn, vn):
    """One RK4 stage from (r, v): a = g(rp) + u at the fraction f between the nodes' ua and ub,
    then (rn, vn) = (r + step·vp, v + step·a)."""
    g = _acc3(rp[0], rp[1], rp[2], j2)
    for i in range(3):
        a[i] = g[i] + ua[i] + (ub[i] - ua[i]) * f
        rn[i] = r[i] + step * vp[i]
        vn[i] = v[i] + step * a[i]


@njit(cache=True, error_model="numpy")
def _propagate_burn_kernel(r0, v0, times, u, sigma, c, j2, substeps, rs, vs, zs):
    n = times.shape[0]
    r = np.empty(3)
    v = np.empty(3)
    for i in range(3):
        r[i] = r0[i]
        v[i] = v0[i]
        rs[0, i] = r[i]
        vs[0, i] = v[i]
    zs[0] = 0.0
    r2 = np.empty(3)
    v2 = np.empty(3)
    r3 = np.empty(3)
    v3 = np.empty(3)
    r4 = np.empty(3)
    v4 = np.empty(3)
    a1 = np.empty(3)
    a2 = np.empty(3)
    a3 = np.empty(3)
    a4 = np.empty(3)
    for j in range(1, n):
        h = (times[j] - times[j - 1]) / substeps
        for k in range(substeps):
            f0 = k / substeps
            fm = (k + 0.5) / substeps
            f1 = (k + 1) / substeps
            _rk4_stage(r, v, r, v, u[j - 1], u[j], f0, 0.5 * h, j2, a1, r2, v2)
            _rk4_stage(r, v, r2, v2, u[j - 1], u[j], fm, 0.5 * h, j2, a2, r3, v3)
            _rk4_stage(r, v, r3, v3, u[j - 1], u[j], fm, h, j2, a3, r4, v4)
            g = _acc3(r4[0], r4[1], r4[2], j2)
            for i in range(3):
                ua, ub = u[j - 1, i], u[j, i]
                a4[i] = g[i] + ua + (ub - ua) * f1
                r[i] = r[i] + h / 6.0 * (v[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
                v[i] = v[i] + h / 6.0 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])
        for i in range(3):
            rs[j, i] = r[i]
            vs[j, i] = v[i]
        zs[j] = zs[j - 1] - 0.5 * (times[j] - times[j - 1]) * (sigma[j] + sigma[j - 1]) / c


@njit(cache=True, error_model="numpy")
def trapezoid_end(r0, v0, times, u, G, c):
    """The SOCP's own (trapezoidal, linear-gravity g ≈ G r + c) propagation of the controls u
    at the nodes: the burn-end state (r, v), (6,). Each step solves
    (I − h A_j) x_j = (I + h A_{j−1}) x_{j−1} + h (0, u_j + u_{j−1} + c_j + c_{j−1}),
    A = [[0, I], [G, 0]], by its block structure: (I − h² G_j) r_j = ρ_r + h ρ_v and
    v_j = ρ_v + h G_j r_j (ρ the right-hand side), the 3×3 system by Cramer's rule."""
    n = times.shape[0]
    x = np.empty(6)
    for i in range(3):
        x[i] = r0[i]
        x[3 + i] = v0[i]
    M = np.empty((3, 3))
    rhs_r = np.empty(3)
    rhs_v = np.empty(3)
    for j in range(1, n):
        h = 0.5 * (times[j] - times[j - 1])
        # (I + h A_{j−1}) x + h (0, w): r' = r + h v, v' = v + h (G_{j−1} r + w)
        for i in range(3):
            gr = G[j - 1, i, 0] * x[0] + G[j - 1, i, 1] * x[1] + G[j - 1, i, 2] * x[2]
            rhs_r[i] = x[i] + h * x[3 + i]
            rhs_v[i] = x[3 + i] + h * (gr + u[j, i] + u[j - 1, i] + c[j, i] + c[j - 1, i])
        # (I − h A_j) (r, v) = (rhs_r, rhs_v):  r − h v = rhs_r, v − h G_j r = rhs_v
        # → (I − h² G_j) r = rhs_r + h rhs_v, v = rhs_v + h G_j r
        for i in range(3):
            for m in range(3):
                M[i, m] = (1.0 if i == m else 0.0) - h * h * G[j, i, m]
            rhs_r[i] = rhs_r[i] + h * rhs_v[i]
        det = (M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
               - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
               + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))
        b0, b1, b2 = rhs_r[0], rhs_r[1], rhs_r[2]
        x[0] = (b0 * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]) - M[0, 1] * (b1 * M[2, 2] - M[1, 2] * b2)
                + M[0, 2] * (b1 * M[2, 1] - M[1, 1] * b2)) / det
        x[1] = (M[0, 0] * (b1 * M[2, 2] - M[1, 2] * b2) - b0 * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
                + M[0, 2] * (M[1, 0] * b2 - b1 * M[2, 0])) / det
        x[2] = (M[0, 0] * (M[1, 1] * b2 - b1 * M[2, 1]) - M[0, 1] * (M[1, 0] * b2 - b1 * M[2, 0])
                + b0 * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0])) / det
        for i in range(3):
            x[3 + i] = rhs_v[i] + h * (G[j, i, 0] * x[0] + G[j, i, 1] * x[1] + G[j, i, 2] * x[2])
    return x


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


def coast_to_ei_batch(r, v, r_ei):
    """CoastMap.__call__ (Kepler, with the Jacobian) on a batch of burn-end states (B, 3):
    (hit (B,) bool, r_EI, v_EI, D (B, 6, 6)), rows that do not reach the EI radius masked
    out (their values are not used). kepler.time_to_radius written out on arrays; the cold
    start's scan evaluates all its pitches at once with it."""
    r = np.asarray(r, float)
    v = np.asarray(v, float)
    B = r.shape[0]
    with np.errstate(all="ignore"):
        h = np.cross(r, v)
        hn = np.linalg.norm(h, axis=1)
        r0n = np.linalg.norm(r, axis=1)
        energy = 0.5 * np.einsum("bi,bi->b", v, v) - 1.0 / r0n
        a = -0.5 / energy
        p = hn * hn
        e_vec = np.cross(v, h) - r / r0n[:, None]
        e = np.linalg.norm(e_vec, axis=1)
        rp = p / (1 + e)
        ra = np.where(e < 1, p / (1 - e), np.inf)
        hit = (r0n > r_ei) & (a > 0) & (rp <= r_ei) & (r_ei <= ra) & (e >= 1e-12)
        cos_nu = np.clip((p / r_ei - 1) / e, -1, 1)
        nu_t = -np.arccos(cos_nu)
        cos_nu0 = np.clip((p / r0n - 1) / e, -1, 1)
        nu0 = np.arccos(cos_nu0) * np.where(np.einsum("bi,bi->b", r, v) >= 0, 1.0, -1.0)
        dM = (mean_anomaly(nu_t, e) - mean_anomaly(nu0, e)) % (2 * np.pi)
        t = dM / a ** -1.5
    hit &= np.isfinite(t)
    re = np.zeros((B, 3))
    ve = np.zeros((B, 3))
    D = np.zeros((B, 6, 6))
    if hit.any():
        rr, vv, stm = propagate(r[hit], v[hit], t[hit], want_stm=True)
        ren = np.linalg.norm(rr, axis=1)
        rh = rr / ren[:, None]
        xdot = np.concatenate([vv, -rr / ren[:, None] ** 3], axis=1)
        row = np.concatenate([rh, np.zeros_like(rh)], axis=1)
        proj = np.eye(6)[None] - xdot[:, :, None] * row[:, None, :] / np.einsum("bi,bi->b", rh, vv)[:, None, None]
        re[hit], ve[hit], D[hit] = rr, vv, proj @ stm
    return hit, re, ve, D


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
