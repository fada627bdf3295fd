"""Compiled (numba) kernels of the burn and coast arcs, the solver's hot loop.

`burn_arc_kernel` is `arcs.burn_segment` (thesis 3.14-3.21 with the digest's errata and the
first-order gravity correction, J2 by `perturbed.j2_perturbation_r`, the guidance's one J2
model) repeated over the segments of a burn; `coast_arc_kernel`
is `kepler.propagate` with its STM and `kepler.adjoint_costate`. Both are written out per
batch row on scalars, so one call replaces hundreds of numpy operations on tiny arrays.
They work on float64 and on complex128 (complex-step Jacobians); tests/test_arcs.py checks
them against the numpy versions to round-off. Compiled on first use and cached on disk
(`cache=True`, next to this file; scripts/dev.sh compiles them after installing).

Far from any solution a solver's trial point can overflow or underflow a divisor to exactly
zero (a diverged continuation corrector gave burns of 1e76 time units: the Schuler rate ω
underflows to 0). numba raises ZeroDivisionError there for complex division under either
error model, where the numpy versions give inf/NaN that the solvers judge by |F|. So a row
whose divisor vanishes comes out NaN (`_poison`), and float division follows numpy
(`error_model="numpy"`): the kernels never raise, their results are unchanged elsewhere.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .perturbed import j2_perturbation_r

_BOOLE = np.array([7.0, 32.0, 12.0, 32.0, 7.0]) / 90.0
_NODES = np.linspace(0.0, 1.0, 5)


@njit(cache=True, error_model="numpy")
def _poison(rows, b):
    for i in range(3):
        rows[b, i] = np.nan


@njit(cache=True, error_model="numpy")
def burn_arc_kernel(r, v, m, pr, pv, dur, n_seg, thrust, q, j2):
    """arcs.burn_arc for a batch: rows (B, 3) / (B,), all float64 or all complex128."""
    B = r.shape[0]
    r1 = np.empty_like(r); v1 = np.empty_like(r); pr1 = np.empty_like(r); pv1 = np.empty_like(r)
    m1 = np.empty_like(m); jt = np.empty_like(m)
    ic = np.empty(3, r.dtype); is_ = np.empty(3, r.dtype)
    for b in range(B):
        x0, x1, x2 = r[b, 0], r[b, 1], r[b, 2]
        u0, u1, u2 = v[b, 0], v[b, 1], v[b, 2]
        p0, p1, p2 = pr[b, 0], pr[b, 1], pr[b, 2]
        l0, l1, l2 = pv[b, 0], pv[b, 1], pv[b, 2]
        mm = m[b]
        h = dur[b] / n_seg
        jsum = 0.0 * mm
        bad = False
        for _ in range(n_seg):
            rn = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
            pvn0 = np.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
            if rn == 0 or pvn0 == 0 or mm == 0:
                bad = True
                break
            rdot = (x0 * u0 + x1 * u1 + x2 * u2) / rn
            rddot = ((u0 * u0 + u1 * u1 + u2 * u2) - rdot * rdot) / rn - 1.0 / (rn * rn) \
                + thrust / mm * (l0 * x0 + l1 * x1 + l2 * x2) / (pvn0 * rn)
            rbar = rn + rdot * (0.5 * h) + rddot * (0.125 * h * h)
            if rbar == 0:
                bad = True
                break
            w = rbar ** -1.5
            if w == 0:
                bad = True
                break
            rn3 = rn * rn * rn
            a00 = -x0 / rn3 + thrust / mm * l0 / pvn0
            a01 = -x1 / rn3 + thrust / mm * l1 / pvn0
            a02 = -x2 / rn3 + thrust / mm * l2 / pvn0
            for i in range(3):
                ic[i] = 0.0; is_[i] = 0.0
            for k in range(5):
                zeta = h * _NODES[k]
                cz = np.cos(w * zeta); sz = np.sin(w * zeta)
                q0 = cz * l0 - sz / w * p0; q1 = cz * l1 - sz / w * p1; q2 = cz * l2 - sz / w * p2
                pvn = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
                mz = mm - q * zeta
                if pvn == 0 or mz == 0:
                    bad = True
                    break
                acc = thrust / mz
                wt = h * _BOOLE[k]
                hz = 0.5 * zeta * zeta
                y0 = x0 + u0 * zeta + a00 * hz; y1 = x1 + u1 * zeta + a01 * hz; y2 = x2 + u2 * zeta + a02 * hz
                yn2 = y0 * y0 + y1 * y1 + y2 * y2
                yn = np.sqrt(yn2)
                if yn == 0:
                    bad = True
                    break
                gg = w * w - 1.0 / (yn2 * yn)
                d0 = y0 * gg; d1 = y1 * gg; d2 = y2 * gg
                if j2 != 0.0:
                    g0, g1, g2 = j2_perturbation_r(y0, y1, y2, yn2, yn, j2)
                    d0 += g0; d1 += g1; d2 += g2
                f0 = acc * q0 / pvn + d0; f1 = acc * q1 / pvn + d1; f2 = acc * q2 / pvn + d2
                ic[0] += wt * cz * f0; ic[1] += wt * cz * f1; ic[2] += wt * cz * f2
                is_[0] += wt * sz * f0; is_[1] += wt * sz * f1; is_[2] += wt * sz * f2
                jsum += wt * thrust * pvn / (mz * mz)
            if bad:
                break
            c = np.cos(w * h); s = np.sin(w * h)
            nx0 = c * x0 + s * u0 / w + (s * ic[0] - c * is_[0]) / w
            nx1 = c * x1 + s * u1 / w + (s * ic[1] - c * is_[1]) / w
            nx2 = c * x2 + s * u2 / w + (s * ic[2] - c * is_[2]) / w
            nu0 = -w * s * x0 + c * u0 + c * ic[0] + s * is_[0]
            nu1 = -w * s * x1 + c * u1 + c * ic[1] + s * is_[1]
            nu2 = -w * s * x2 + c * u2 + c * ic[2] + s * is_[2]
            nl0 = c * l0 - s * p0 / w; nl1 = c * l1 - s * p1 / w; nl2 = c * l2 - s * p2 / w
            np0 = w * s * l0 + c * p0; np1 = w * s * l1 + c * p1; np2 = w * s * l2 + c * p2
            x0, x1, x2, u0, u1, u2 = nx0, nx1, nx2, nu0, nu1, nu2
            l0, l1, l2, p0, p1, p2 = nl0, nl1, nl2, np0, np1, np2
            mm = mm - q * h
        if bad:
            _poison(r1, b); _poison(v1, b); _poison(pr1, b); _poison(pv1, b)
            m1[b] = np.nan; jt[b] = np.nan
            continue
        r1[b, 0], r1[b, 1], r1[b, 2] = x0, x1, x2
        v1[b, 0], v1[b, 1], v1[b, 2] = u0, u1, u2
        pr1[b, 0], pr1[b, 1], pr1[b, 2] = p0, p1, p2
        pv1[b, 0], pv1[b, 1], pv1[b, 2] = l0, l1, l2
        m1[b] = mm; jt[b] = jsum
    return r1, v1, m1, pr1, pv1, jt


@njit(cache=True, error_model="numpy")
def _stumpff(z):
    """c2, c3, c4, c5 of z = αχ² (series for |z| < 0.5, as kepler.stumpff)."""
    if abs(z) < 0.5:
        out = np.zeros(4, np.asarray(z).dtype)
        for i in range(4):
            n = i + 2
            fact = 1.0
            for k in range(2, n + 1):
                fact *= k
            term = 1.0 / fact + 0.0 * z
            acc = term
            for k in range(1, 9):
                term = term * (-z) / ((2 * k + n - 1) * (2 * k + n))
                acc = acc + term
            out[i] = acc
        return out[0], out[1], out[2], out[3]
    if z.real > 0:
        sq = np.sqrt(z)
        c2 = (1 - np.cos(sq)) / z
        c3 = (sq - np.sin(sq)) / (sq * sq * sq)
    else:
        sq = np.sqrt(-z)
        c2 = (np.cosh(sq) - 1) / -z
        c3 = (np.sinh(sq) - sq) / (sq * sq * sq)
    return c2, c3, (0.5 - c2) / z, (1.0 / 6.0 - c3) / z


@njit(cache=True, error_model="numpy")
def _chi_step(r0n, sigma0, alpha, dt, chi):
    """Newton step of r0 U1 + σ0 U2 + U3 = Δt in the universal anomaly χ (μ = 1)."""
    c2, c3, _, _ = _stumpff(alpha * chi * chi)
    u2 = chi * chi * c2
    u3 = chi * chi * chi * c3
    u1 = chi - alpha * u3
    u0 = 1 - alpha * u2
    den = r0n * u0 + sigma0 * u1 + u2
    if den == 0:
        return np.nan + 0.0 * den
    return (r0n * u1 + sigma0 * u2 + u3 - dt) / den


@njit(cache=True, error_model="numpy")
def _chi(r0n, sigma0, alpha, dt):
    """Universal anomaly: Newton on the real problem, then two steps on the full (complex-
    step) one, as kepler.solve_chi."""
    ar, sr, rr, dr = alpha.real, sigma0.real, r0n.real, dt.real
    x = ar * dr if ar > 1e-6 else dr / rr
    for _ in range(60):
        step = _chi_step(rr, sr, ar, dr, x)
        x = x - step
        if abs(step) <= 1e-15 * (1 + abs(x)):
            break
    chi = x + 0.0 * dt
    for _ in range(2):
        chi = chi - _chi_step(r0n, sigma0, alpha, dt, chi)
    return chi


@njit(cache=True, error_model="numpy")
def coast_arc_kernel(r0s, v0s, pr0s, pv0s, dts):
    """arcs.coast_arc for a batch: Kepler state (universal variables) and the adjoint
    costate λ = Φ^{-T} λ0 through Battin's STM (kepler.propagate, kepler.adjoint_costate)."""
    B = r0s.shape[0]
    dtype = r0s.dtype
    r1 = np.empty_like(r0s); v1 = np.empty_like(r0s); pr1 = np.empty_like(r0s); pv1 = np.empty_like(r0s)
    Rr = np.empty((3, 3), dtype); Rv = np.empty((3, 3), dtype)
    Vr = np.empty((3, 3), dtype); Vv = np.empty((3, 3), dtype)
    for b in range(B):
        r0 = r0s[b]; v0 = v0s[b]; dt = dts[b]
        r0n = np.sqrt(r0[0] * r0[0] + r0[1] * r0[1] + r0[2] * r0[2])
        if r0n == 0:
            _poison(r1, b); _poison(v1, b); _poison(pr1, b); _poison(pv1, b)
            continue
        sigma0 = r0[0] * v0[0] + r0[1] * v0[1] + r0[2] * v0[2]
        alpha = 2.0 / r0n - (v0[0] * v0[0] + v0[1] * v0[1] + v0[2] * v0[2])
        chi = _chi(r0n, sigma0, alpha, dt)
        z = alpha * chi * chi
        c2, c3, c4, c5 = _stumpff(z)
        u0 = 1 - z * c2
        u1 = chi * (1 - z * c3)
        u2 = chi * chi * c2
        rn = r0n * u0 + sigma0 * u1 + u2
        if rn == 0 or not np.isfinite(chi):
            _poison(r1, b); _poison(v1, b); _poison(pr1, b); _poison(pv1, b)
            continue
        F = 1 - u2 / r0n
        G = r0n * u1 + sigma0 * u2
        Fd = -u1 / (rn * r0n)
        Gd = 1 - u2 / rn
        r = F * r0 + G * v0
        v = Fd * r0 + Gd * v0
        u4 = chi ** 4 * c4
        u5 = chi ** 5 * c5
        C = 3 * u5 - chi * u4 - dt * u2
        dv = v - v0
        k1 = r0n * (1 - F)
        rv = r[0] * v[0] + r[1] * v[1] + r[2] * v[2]
        rr = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        for i in range(3):
            Mi = r[i] * rv - v[i] * rr
            for j in range(3):
                e = 1.0 if i == j else 0.0
                Rr[i, j] = rn * dv[i] * dv[j] + (k1 * r[i] * r0[j] + C * v[i] * r0[j]) / r0n ** 3 + F * e
                Rv[i, j] = k1 * ((r[i] - r0[i]) * v0[j] - dv[i] * r0[j]) + C * v[i] * v0[j] + G * e
                Vv[i, j] = r0n * dv[i] * dv[j] + (k1 * r[i] * r0[j] - C * r[i] * v0[j]) / rn ** 3 + Gd * e
                Vr[i, j] = (-dv[i] * r0[j] / r0n ** 2 - r[i] * dv[j] / rn ** 2
                            + Fd * (e - r[i] * r[j] / rn ** 2 + Mi * dv[j] / rn)
                            - C * r[i] * r0[j] / (rn ** 3 * r0n ** 3))
        pr0 = pr0s[b]; pv0 = pv0s[b]
        for i in range(3):
            pr1[b, i] = (Vv[i, 0] * pr0[0] + Vv[i, 1] * pr0[1] + Vv[i, 2] * pr0[2]
                         - Vr[i, 0] * pv0[0] - Vr[i, 1] * pv0[1] - Vr[i, 2] * pv0[2])
            pv1[b, i] = (-Rv[i, 0] * pr0[0] - Rv[i, 1] * pr0[1] - Rv[i, 2] * pr0[2]
                         + Rr[i, 0] * pv0[0] + Rr[i, 1] * pv0[1] + Rr[i, 2] * pv0[2])
            r1[b, i] = r[i]
            v1[b, i] = v[i]
    return r1, v1, pr1, pv1


def compile_all():
    """Compile (or load from the cache) every kernel for float64 and complex128 inputs."""
    for dtype in (np.float64, np.complex128):
        x = np.ones((1, 3), dtype)
        s = np.ones(1, dtype)
        burn_arc_kernel(x, x, s, x, x, s, 1, 1.0, 0.1, 0.0)
        coast_arc_kernel(x * 0.9, x * 0.5, x, x, s)
