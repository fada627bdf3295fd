"""The convex method's cold start (the k = 0 reference): a full-thrust burn steered at fixed
angles to the local velocity, its length and angles fitted to the EI conditions."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import PlanError
from ..perturbed import j2_perturbation
from .dynamics import coast_to_ei_batch, full_thrust


def steer(r, v, alpha, beta):
    """Unit thrust direction: against the velocity, pitched by alpha toward the radial
    direction (in plane) and yawed by beta out of plane."""
    return np.array(_steer(float(r[0]), float(r[1]), float(r[2]), float(v[0]), float(v[1]), float(v[2]),
                           math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)))


@njit(cache=True, error_model="numpy")
def _steer(x, y, z, vx, vy, vz, ca, sa, cb, sb):
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    hx, hy, hz = vx / vn, vy / vn, vz / vn
    nx, ny, nz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / nn, ny / nn, nz / nn
    ux, uy, uz = hy * nz - hz * ny, hz * nx - hx * nz, hx * ny - hy * nx   # in-plane, ⊥ v, outward
    return (-ca * cb * hx + sa * ux + ca * sb * nx, -ca * cb * hy + sa * uy + ca * sb * ny,
            -ca * cb * hz + sa * uz + ca * sb * nz)


@njit(cache=True, error_model="numpy")
def _guess_acc(x, y, z, vx, vy, vz, zz, T, j2, ca, sa, cb, sb):
    r2 = x * x + y * y + z * z
    f = -1.0 / (r2 * math.sqrt(r2))
    gx, gy, gz = f * x, f * y, f * z
    if j2 != 0.0:
        px, py, pz = j2_perturbation(x, y, z, j2)
        gx, gy, gz = gx + px, gy + py, gz + pz
    a = T * math.exp(-zz)
    dx, dy, dz = _steer(x, y, z, vx, vy, vz, ca, sa, cb, sb)
    return gx + a * dx, gy + a * dy, gz + a * dz


@njit(cache=True, error_model="numpy")
def _burn_guess(r0, v0, tb, dt, z0, T, c, j2, ca, sa, cb, sb):
    n = max(1, int(math.ceil(tb / dt - 1e-9)))
    h = tb / n
    x, y, z = r0[0], r0[1], r0[2]
    vx, vy, vz = v0[0], v0[1], v0[2]
    zz = z0
    for _ in range(n):
        k1 = _guess_acc(x, y, z, vx, vy, vz, zz, T, j2, ca, sa, cb, sb)
        xm, ym, zm_ = x + 0.5 * h * vx, y + 0.5 * h * vy, z + 0.5 * h * vz
        vxm, vym, vzm = vx + 0.5 * h * k1[0], vy + 0.5 * h * k1[1], vz + 0.5 * h * k1[2]
        zm = zz - 0.5 * h * T * math.exp(-zz) / c
        k2 = _guess_acc(xm, ym, zm_, vxm, vym, vzm, zm, T, j2, ca, sa, cb, sb)
        x, y, z = x + h * vxm, y + h * vym, z + h * vzm
        vx, vy, vz = vx + h * k2[0], vy + h * k2[1], vz + h * k2[2]
        zz -= h * T * math.exp(-zm) / c
    return np.array([x, y, z]), np.array([vx, vy, vz])


def burn_guess(ctx, r0, v0, tb, alpha, beta, dt, z0=0.0):
    """Full-thrust burn of length tb with the fixed steering angles (RK2, a guess only;
    compiled: the pitch scan runs it a thousand times)."""
    return _burn_guess(np.asarray(r0, float), np.asarray(v0, float), float(tb), float(dt), float(z0),
                       float(ctx.T), float(ctx.c), float(ctx.j2), math.cos(alpha), math.sin(alpha),
                       math.cos(beta), math.sin(beta))


def guess_residual(ctx, r, v):
    """Row-normalised ψ rows 2..k at EI after the coast from (r, v), or a perigee penalty."""
    hit = ctx.coast_map(r, v, jacobian=True)
    k1 = ctx.term.k - 1
    if hit is None:
        h = np.linalg.norm(np.cross(r, v))
        energy = 0.5 * v @ v - 1.0 / np.linalg.norm(r)
        e = math.sqrt(max(0.0, 1.0 + 2.0 * energy * h * h))
        rp = h * h / (1.0 + e)
        return np.full(k1, 1.0 + 10.0 * max(rp - ctx.term.r_ei, 0.0))
    _, re, ve, D = hit
    psi, G = ctx.term.psi_grad(re[None], ve[None])
    J = G[0][:, 1:].T @ D
    return psi[0, 1:] / np.linalg.norm(J, axis=1)


def guess_residuals(ctx, R, V):
    """guess_residual for a batch of states (B, 3) (Kepler: one batched coast and ψ; J2: row
    by row), (B, k − 1)."""
    if ctx.j2:
        return np.array([guess_residual(ctx, r, v) for r, v in zip(R, V, strict=True)])
    k1 = ctx.term.k - 1
    hit, re, ve, D = coast_to_ei_batch(R, V, ctx.term.r_ei)
    out = np.empty((len(R), k1))
    if hit.any():
        psi, G = ctx.term.psi_grad(re[hit], ve[hit])
        J = np.swapaxes(G[:, :, 1:], 1, 2) @ D[hit]
        out[hit] = psi[:, 1:] / np.linalg.norm(J, axis=2)
    miss = ~hit
    if miss.any():                          # the perigee penalty of guess_residual
        r, v = R[miss], V[miss]
        hh = np.linalg.norm(np.cross(r, v), axis=1)
        energy = 0.5 * np.einsum("bi,bi->b", v, v) - 1.0 / np.linalg.norm(r, axis=1)
        e = np.sqrt(np.maximum(0.0, 1.0 + 2.0 * energy * hh * hh))
        rp = hh * hh / (1.0 + e)
        out[miss] = (1.0 + 10.0 * np.maximum(rp - ctx.term.r_ei, 0.0))[:, None]
    return out


def cold_burn(ctx, r0, v0, check=None):
    """k = 0 reference: a full-thrust burn steered at fixed angles to the local velocity
    (pitch, and yaw when the set has a crossrange condition), its length and angles fitted
    to the EI conditions by least squares (a scan over the length against the velocity
    first). Returns (s̄, alpha, beta). check(), if given, is called at every step of the scan
    and every residual of the fit (the solve's watchdog: it raises to stop the solve)."""
    check = check or (lambda: None)
    from scipy.optimize import least_squares
    dt = 4.0 / ctx.sc.time_s
    t_max = ctx.config.limits.burn_time_max_s / ctx.sc.time_s
    # scan: for each pitch, one march in 8-s steps, the EI error read at every step (all the
    # pitches marched together, their errors in one batched evaluation)
    h = 8.0 / ctx.sc.time_s
    alphas = np.radians(np.arange(-80.0, 81.0, 10.0))
    npitch = len(alphas)
    R = np.tile(np.asarray(r0, float), (npitch, 1))
    V = np.tile(np.asarray(v0, float), (npitch, 1))
    best_err = np.full(npitch, math.inf)
    best_t = np.zeros(npitch)
    worse = np.zeros(npitch, int)
    active = np.ones(npitch, bool)
    t = 0.0
    while t < t_max and active.any():
        z0 = full_thrust(ctx, np.array([t]))[1][0]
        idx = np.flatnonzero(active)
        for i in idx:
            R[i], V[i] = burn_guess(ctx, R[i], V[i], h, alphas[i], 0.0, h, z0=z0)
        t += h
        check()
        errs = np.linalg.norm(guess_residuals(ctx, R[idx], V[idx]), axis=1)
        for i, err in zip(idx, errs, strict=True):
            if err < best_err[i]:
                best_err[i], best_t[i], worse[i] = err, t, 0
            elif best_err[i] < 1.0:
                worse[i] += 1
                if worse[i] > 40:
                    active[i] = False
    scan = [(float(best_err[i]), float(best_t[i]), float(alphas[i])) for i in range(npitch)]
    scan.sort()
    n_ang = 2 if ctx.term.k - 1 >= 3 else 1
    best = None
    for err0, tb0, a0 in scan[:3]:
        if not math.isfinite(err0):
            continue

        def fun(x, tb0=tb0):
            check()
            return guess_residual(ctx, *burn_guess(ctx, r0, v0, x[0] * tb0, x[1], x[2] if n_ang == 2 else 0.0, dt))

        x0 = np.array([1.0, a0] + ([0.0] if n_ang == 2 else []))
        lb = [1e-3, -1.5] + ([-1.0] if n_ang == 2 else [])
        ub = [max(t_max / tb0, 1.0 + 1e-6), 1.5] + ([1.0] if n_ang == 2 else [])
        sol = least_squares(fun, x0, bounds=(lb, ub), max_nfev=60)
        if best is None or sol.cost < best[0].cost:
            best = (sol, tb0)
        if best[0].cost < 1e-12:
            break
    if best is None:
        raise PlanError("no steered burn within the burn-time bound reaches the EI radius")
    x = best[0].x
    return x[0] * best[1], x[1], (x[2] if n_ang == 2 else 0.0)


def cold_controls(ctx, r0, v0, sbar, n, alpha=0.0, beta=0.0):
    """Full-thrust controls at the guess's steering angles along its own path, at n nodes."""
    times = sbar * np.linspace(0.0, 1.0, n)
    a, _ = full_thrust(ctx, times)
    u = np.zeros((n, 3))
    r, v = np.array(r0, float), np.array(v0, float)
    for j in range(n):
        u[j] = a[j] * steer(r, v, alpha, beta)
        if j + 1 < n:
            h = times[j + 1] - times[j]
            rr, vv = burn_guess(ctx, r, v, h, alpha, beta, h)
            r, v = rr, vv
    return u

