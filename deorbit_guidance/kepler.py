"""Two-body conics: the one place for Kepler propagation and orbit elements.

The kernels (propagate, its analytic STM, adjoint_costate, time_to_radius) play the role of
Goodyear's method in the thesis (Sec. 3.2.2): exact coast arcs and their partials,
nondimensional (μ = 1), on batches (leading axes) of real or complex numbers so the shooting
residual can be differentiated by complex step through them. The SI helpers at the end
(mean_anomaly, eccentricity, orbital_period_s, time_to_periapsis_s, coast_si) are what the
rest of the project uses.
"""
from __future__ import annotations

import math

import numpy as np

_SERIES_Z = 0.5          # |z| below which Stumpff functions use their series


def _dot(a, b):
    """Dot product over the last axis without conjugation (complex-step safe)."""
    return (a * b).sum(-1)


def stumpff(z, high=True):
    """Stumpff functions c2, c3 (and c4, c5 if high) of z = αχ² (real or complex)."""
    z = np.asarray(z)
    small = np.abs(z) < _SERIES_Z
    any_small = bool(small.any())
    zs = np.where(small, 1.0, z) if any_small else z
    pos = zs.real > 0
    if pos.all():
        sq = np.sqrt(zs)
        c2 = (1 - np.cos(sq)) / zs
        c3 = (sq - np.sin(sq)) / (sq * sq * sq)
    else:
        sq = np.sqrt(np.where(pos, zs, -zs))
        c2 = np.where(pos, (1 - np.cos(sq)) / zs, (np.cosh(sq) - 1) / -zs)
        c3 = np.where(pos, (sq - np.sin(sq)) / (sq ** 3), (np.sinh(sq) - sq) / (sq ** 3))
    out = [c2, c3]
    if high:
        out += [(0.5 - c2) / zs, (1.0 / 6.0 - c3) / zs]
    if any_small:
        # series c_n = sum_k (-z)^k / (2k+n)!, 8 terms is ample for |z| < 0.5
        zz = np.where(small, z, 0.0)
        for i, n in enumerate((2, 3, 4, 5)[:len(out)]):
            term = np.ones_like(zz) / math.factorial(n)
            acc = term
            for k in range(1, 9):
                term = term * (-zz) / ((2 * k + n - 1) * (2 * k + n))
                acc = acc + term
            out[i] = np.where(small, acc, out[i])
    return tuple(out)


def solve_chi(r0n, sigma0, alpha, dt, iters=60):
    """Universal anomaly χ with r0 U1 + σ0 U2 + U3 = Δt (μ = 1), by Newton.

    For complex (complex-step) input the real problem is solved first; two more Newton
    steps then converge the first-order imaginary part exactly.
    """
    if np.iscomplexobj(r0n) or np.iscomplexobj(sigma0) or np.iscomplexobj(alpha) or np.iscomplexobj(dt):
        chi = solve_chi(np.real(r0n), np.real(sigma0), np.real(alpha), np.real(dt), iters).astype(complex)
        chi = np.broadcast_to(chi, np.broadcast(r0n, sigma0, alpha, dt).shape).copy()
        return _chi_newton(r0n, sigma0, alpha, dt, chi, 2)
    alpha_pos = alpha > 1e-6
    chi = np.where(alpha_pos, alpha * dt, dt / r0n)
    return _chi_newton(r0n, sigma0, alpha, dt, chi, iters, check=True)


def _chi_newton(r0n, sigma0, alpha, dt, chi, iters, check=False):
    for _ in range(iters):
        z = alpha * chi * chi
        c2, c3 = stumpff(z, high=False)
        chi2 = chi * chi
        u2 = chi2 * c2
        u3 = chi2 * chi * c3
        u1 = chi - alpha * u3
        u0 = 1 - alpha * u2
        step = (r0n * u1 + sigma0 * u2 + u3 - dt) / (r0n * u0 + sigma0 * u1 + u2)
        chi = chi - step
        if check and np.all(np.abs(step) <= 1e-15 * (1 + np.abs(chi))):
            break
    return chi


def propagate(r0, v0, dt, want_stm=True):
    """Two-body state after dt (μ = 1) and optionally the 6×6 STM ∂(r,v)/∂(r0,v0).

    STM from Battin (1999) Sec. 9.7 in universal functions. Returns r, v, stm (or None).
    """
    r0n = np.sqrt(_dot(r0, r0))
    sigma0 = _dot(r0, v0)
    alpha = 2.0 / r0n - _dot(v0, v0)
    chi = solve_chi(r0n, sigma0, alpha, dt)
    z = alpha * chi * chi
    c2, c3, c4, c5 = stumpff(z)
    u0 = 1 - z * c2
    u1 = chi * (1 - z * c3)
    u2 = chi * chi * c2
    rn = r0n * u0 + sigma0 * u1 + u2
    F = 1 - u2 / r0n
    G = r0n * u1 + sigma0 * u2
    Fd = -u1 / (rn * r0n)
    Gd = 1 - u2 / rn
    e = lambda a: a[..., None]
    r = e(F) * r0 + e(G) * v0
    v = e(Fd) * r0 + e(Gd) * v0
    if not want_stm:
        return r, v, None
    u4 = chi ** 4 * c4
    u5 = chi ** 5 * c5
    C = 3 * u5 - chi * u4 - dt * u2
    dv = v - v0
    I3 = np.eye(3)
    outer = lambda a, b: a[..., :, None] * b[..., None, :]
    ee = lambda a: a[..., None, None]
    Rr = (ee(rn) * outer(dv, dv) + (ee(r0n * (1 - F)) * outer(r, r0) + ee(C) * outer(v, r0)) / ee(r0n ** 3)
          + ee(F) * I3)
    Rv = (ee(r0n * (1 - F)) * (outer(r - r0, v0) - outer(dv, r0)) + ee(C) * outer(v, v0) + ee(G) * I3)
    Vv = (ee(r0n) * outer(dv, dv) + (ee(r0n * (1 - F)) * outer(r, r0) - ee(C) * outer(r, v0)) / ee(rn ** 3)
          + ee(Gd) * I3)
    rvT_vrT = outer(r, v) - outer(v, r)
    M = rvT_vrT @ r[..., :, None]                              # (...,3,1)
    Vr = (-outer(dv, r0) / ee(r0n ** 2) - outer(r, dv) / ee(rn ** 2)
          + ee(Fd) * (I3 - outer(r, r) / ee(rn ** 2) + (M * dv[..., None, :]) / ee(rn))
          - ee(C) * outer(r, r0) / ee(rn ** 3 * r0n ** 3))
    top = np.concatenate([Rr, Rv], axis=-1)
    bot = np.concatenate([Vr, Vv], axis=-1)
    return r, v, np.concatenate([top, bot], axis=-2)


def adjoint_costate(stm, pr0, pv0):
    """Costate after a coast: λ(t) = Φ^{-T} λ0, using the symplectic form of Φ.

    With Φ = [[A, B], [C, D]], Φ^{-T} = [[D, -C], [-B, A]] (exact; conserves H0).
    """
    A = stm[..., :3, :3]
    B = stm[..., :3, 3:]
    C = stm[..., 3:, :3]
    D = stm[..., 3:, 3:]
    mv = lambda M, x: np.einsum("...ij,...j->...i", M, x)
    pr = mv(D, pr0) - mv(C, pv0)
    pv = -mv(B, pr0) + mv(A, pv0)
    return pr, pv


def time_to_radius(r0, v0, radius, descending=True, period_guess=None):
    """Time of flight from (r0, v0) to the next crossing of |r| = radius (μ = 1).

    Returns np.nan when the orbit never reaches that radius. Real inputs only.
    """
    r0 = np.asarray(r0, float)
    v0 = np.asarray(v0, float)
    h = np.cross(r0, v0)
    hn = np.linalg.norm(h)
    r0n = np.linalg.norm(r0)
    energy = 0.5 * v0 @ v0 - 1.0 / r0n
    a = -0.5 / energy
    if a <= 0:
        return np.nan
    p = hn * hn
    e_vec = np.cross(v0, h) - r0 / r0n
    e = np.linalg.norm(e_vec)
    rp, ra = p / (1 + e), p / (1 - e) if e < 1 else np.inf
    if not (rp <= radius <= ra) or e < 1e-12:
        return np.nan
    cos_nu = np.clip((p / radius - 1) / e, -1, 1)
    nu_target = -np.arccos(cos_nu) if descending else np.arccos(cos_nu)
    cos_nu0 = np.clip((p / r0n - 1) / e, -1, 1)
    nu0 = np.arccos(cos_nu0) * (1 if r0 @ v0 >= 0 else -1)

    n = a ** -1.5
    dM = (mean_anomaly(nu_target, e) - mean_anomaly(nu0, e)) % (2 * np.pi)
    return dM / n


# --- the SI conic API: every caller outside the solver's nondimensional core uses these -------
def mean_anomaly(nu, e):
    """Mean anomaly of true anomaly nu on an ellipse of eccentricity e (Kepler's equation)."""
    E = 2 * np.arctan2(np.sqrt(1 - e) * np.sin(nu / 2), np.sqrt(1 + e) * np.cos(nu / 2))
    return E - e * np.sin(E)


def eccentricity(r, v, mu: float) -> float:
    """|e| of the conic through (r, v) (any consistent units)."""
    r, v = np.asarray(r, float), np.asarray(v, float)
    e = ((v @ v - mu / np.linalg.norm(r)) * r - (r @ v) * v) / mu
    return float(np.linalg.norm(e))


def orbital_period_s(r_m, v_mps, mu: float) -> float:
    """Two-body period of the orbit through (r, v), SI."""
    a = 1.0 / (2.0 / np.linalg.norm(r_m) - (np.asarray(v_mps) @ v_mps) / mu)
    return 2 * math.pi * math.sqrt(a ** 3 / mu)


def time_to_periapsis_s(r_m, v_mps, mu: float, period_s: float) -> float:
    """Two-body time from (r, v) to the next periapsis, SI."""
    r, v = np.asarray(r_m, float), np.asarray(v_mps, float)
    e_vec = ((v @ v - mu / np.linalg.norm(r)) * r - (r @ v) * v) / mu
    e = np.linalg.norm(e_vec)
    nu = math.atan2(np.cross(e_vec, r) @ np.cross(r, v) / np.linalg.norm(np.cross(r, v)), e_vec @ r)
    return float(((-mean_anomaly(nu, e)) % (2 * math.pi)) / (2 * math.pi) * period_s)


def coast_si(r_m, v_mps, dt_s: float, mu: float):
    """Two-body state (r, v) after dt_s (either sign), SI."""
    r, v = np.asarray(r_m, float), np.asarray(v_mps, float)
    if dt_s == 0.0:
        return r.copy(), v.copy()
    L = float(np.linalg.norm(r))
    T = math.sqrt(L ** 3 / mu)
    rr, vv, _ = propagate(r / L, v * T / L, dt_s / T, want_stm=False)
    return rr * L, vv * L / T
