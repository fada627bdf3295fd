"""Analytical multiple shooting for burn/coast sequences (thesis Appendix C, completed).

Unknowns z = (p0, [x_i, λ_i] for each interior node, arc durations): 13(N-1)+7 for N arcs
(the layout is solution.py's).
Equations: state and costate continuity (12 per node), the 6 terminal conditions of the
target set, H(τ_f) = 0 (3.54), and one switching condition S(τ_i) = 0 per node with the
mass costate carried explicitly (digest §13.3); S is scaled by the mass flow.
The Jacobian is exact to round-off by complex step through the closed-form arcs.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from .arcs import burn_arc, coast_arc
from .budget import Budget
from .sequences import sequence as sequence_entry
from .solution import pack_z, unpack_z, z_size

_CSTEP = 1e-30


def _norm(a):
    return np.sqrt(np.sum(a * a, axis=-1))


class ArcCache:
    """The last real arc evaluation (key, arcs): a plan read back after its solve reuses it.
    One per solve (planning.problem.Context), shared by the problems that solve builds."""

    def __init__(self):
        self.key = None
        self.arcs = None


@dataclass
class ArcEnd:
    r: np.ndarray
    v: np.ndarray
    m: float
    pr: np.ndarray
    pv: np.ndarray


class ShootingProblem:
    """The square nonlinear system for one sequence from a fixed initial state."""

    def __init__(self, r0, v0, m0, engine, sequence, terminal, n_seg, cache: ArcCache | None = None,
                 budget: Budget | None = None):
        self.arcs_of = sequence_entry(sequence)       # ValueError for no pattern of B and C
        self.r0, self.v0, self.m0 = np.asarray(r0), np.asarray(v0), float(m0)
        self.engine, self.seq, self.terminal = engine, sequence, terminal
        self.N = len(sequence)
        self.n_seg = list(n_seg)
        self.n = z_size(self.N)
        self._cache = cache if cache is not None else ArcCache()
        self.budget = budget          # charged per Jacobian, checked per residual (budget.py)

    # --- layout -------------------------------------------------------------------------
    def pack(self, p0, nodes, durations):
        return pack_z(p0, nodes, durations)

    def unpack(self, z):
        return unpack_z(z, self.N)

    # --- model --------------------------------------------------------------------------
    def arcs(self, z):
        """Propagate every arc from its own node; returns starts, ends and ∫ṗ_m per arc.
        A real z equal to the last one evaluated (e.g. the plan read back after a solve)
        reuses that result."""
        key = None
        if z.ndim == 1 and not np.iscomplexobj(z):
            eng = self.engine
            key = (z.tobytes(), self.r0.tobytes(), self.v0.tobytes(), self.m0, self.seq, tuple(self.n_seg),
                   eng.thrust, eng.q, eng.j2)
            if self._cache.key == key:
                return self._cache.arcs
            z = z.copy()          # the node states are views of z: callers (MINPACK) reuse their buffers
        out = self._arcs(z)
        if key is not None:
            self._cache.key, self._cache.arcs = key, out
        return out

    def _arcs(self, z):
        p0, nodes, d = self.unpack(z)
        shape = z.shape[:-1]
        r = np.broadcast_to(self.r0, shape + (3,))
        v = np.broadcast_to(self.v0, shape + (3,))
        pr, pv = p0[..., :3], p0[..., 3:]
        m = np.full(shape, self.m0) + 0 * d[..., 0]
        starts, ends, js = [], [], []
        for a, burn in enumerate(self.arcs_of.burns):
            if a > 0:
                x, lam = nodes[a - 1]
                r, v, pr, pv = x[..., :3], x[..., 3:], lam[..., :3], lam[..., 3:]
            starts.append(ArcEnd(r, v, m, pr, pv))
            if not burn:
                r1, v1, pr1, pv1 = coast_arc(r, v, pr, pv, d[..., a])
                m1, j = m, 0.0 * m
            else:
                r1, v1, m1, pr1, pv1, j = burn_arc(r, v, m, pr, pv, d[..., a], self.n_seg[a], self.engine)
            ends.append(ArcEnd(r1, v1, m1, pr1, pv1))
            js.append(j)
            m = m1
        return starts, ends, js

    def residual(self, z):
        if self.budget is not None:
            self.budget.check()
        starts, ends, js = self.arcs(z)
        _, nodes, _ = self.unpack(z)
        eng = self.engine
        out = []
        for a in range(self.N - 1):
            x, lam = nodes[a]
            e = ends[a]
            out += [np.concatenate([e.r, e.v], -1) - x, np.concatenate([e.pr, e.pv], -1) - lam]
        f = ends[-1]
        out.append(self.terminal.residual(f.r, f.v, f.pr, f.pv))
        rn = _norm(f.r)
        h = np.sum(f.pr * f.v, -1) - np.sum(f.pv * f.r, -1) / rn ** 3
        if self.arcs_of.ends_with_burn:       # burn ends at EI: H includes the thrust term, p_m(τf) = 0
            h = h + eng.thrust * _norm(f.pv) / f.m - eng.q
        # switching conditions at the start of arcs 1..N-1: S/q = T|p_V|/(m q) - (1 + p_m)
        sw = []
        for i in range(1, self.N):
            pm = -sum(js[a] for a in range(i, self.N) if self.arcs_of.is_burn(a))
            s = starts[i]
            sw.append((eng.thrust * _norm(s.pv) / (s.m * eng.q) - (1.0 + pm))[..., None])
        hold = getattr(self.terminal, "final_coast_pin", None)
        if hold is not None and self.arcs_of.ends_with_coast and self.N >= 2:
            # final coast held (the minimum final coast, active): the last cutoff and EI move
            # together, so only dJ/dt_cut + dJ/dt_f = 0 remains: H just before the cutoff,
            # H(τf) + S(t_cut), is zero instead of H(τf) and S(t_cut) each (H jumps by S at
            # the cutoff); the freed row holds the coast. At a held coast of 0 this is BCB's
            # H(τf) = 0 with the burn's thrust term, so BCBC continues from BCB.
            _, _, d = self.unpack(z)
            h = h + eng.q * sw[-1][..., 0]
            sw[-1] = (d[..., -1] - hold)[..., None]
        out.append(h[..., None])
        return np.concatenate(out + sw, -1)

    def jacobian(self, z):
        """Residual and its exact Jacobian by one batched complex-step evaluation."""
        if self.budget is not None:
            self.budget.charge(1)
        n = z.size
        Z = z[None, :] + 1j * _CSTEP * np.eye(n)
        R = self.residual(Z)
        return R[0].real.copy(), (R.imag / _CSTEP).T


class _Converged(Exception):
    def __init__(self, z, F):
        super().__init__()
        self.z, self.F = z, F


@dataclass
class NewtonResult:
    z: np.ndarray
    converged: bool
    iterations: int
    residual_norm: float
    reason: str
    wall_ms: float


class _Capped(Exception):
    """A solve's Jacobian count reached its cap (solve(max_jacobians=...))."""


class _CappedProblem:
    """`problem` whose jacobian raises _Capped once it has been evaluated `cap` times."""

    def __init__(self, problem, cap):
        self._problem, self._left = problem, cap

    def __getattr__(self, name):
        return getattr(self._problem, name)

    def jacobian(self, z):
        if self._left <= 0:
            raise _Capped()
        self._left -= 1
        return self._problem.jacobian(z)


def solve(problem: ShootingProblem, z0, tol=1e-10, max_iter=60, quick=False, max_jacobians=None):
    """Newton from a good start; then Powell's hybrid method (MINPACK hybrj, as the
    thesis) with the exact Jacobian; then Levenberg-Marquardt. `quick` stops after Newton
    (for warm starts that are expected to be close). `max_jacobians`: give up (not
    converged) after this many Jacobians in all, a count, so the outcome is the same on
    any machine (the outer loop's cheap cold solves: those that converge need far fewer
    than those that fail use). Durations must come out >= 0."""
    if max_jacobians is None:
        return _solve(problem, z0, tol, max_iter, quick)
    t0 = time.perf_counter()
    try:
        return _solve(_CappedProblem(problem, max_jacobians), z0, tol, max_iter, quick)
    except _Capped:
        return NewtonResult(np.array(z0, float), False, max_jacobians, float("inf"),
                            f"stopped after {max_jacobians} Jacobians", (time.perf_counter() - t0) * 1e3)


def _solve(problem, z0, tol, max_iter, quick):
    t0 = time.perf_counter()
    nd = problem.N
    z, F, its = _newton(problem, np.array(z0, float), tol, 8, max_damped=None if quick else 3)
    if z is not None and np.max(np.abs(F)) < tol and np.all(z[-nd:] >= 0):
        return NewtonResult(z, True, its, float(np.max(np.abs(F))), "", (time.perf_counter() - t0) * 1e3)
    if quick:
        return NewtonResult(np.array(z0, float), False, its, float("inf"), "Newton did not converge",
                            (time.perf_counter() - t0) * 1e3)
    calls = [its]

    def jac(z):
        calls[0] += 1
        return problem.jacobian(z)[1]

    def fun(z):                 # MINPACK stops on its step size only: stop it once |F| is small
        F = problem.residual(z)
        if np.max(np.abs(F)) < 0.1 * tol and np.all(z[-nd:] >= 0):
            raise _Converged(z.copy(), F)
        return F

    try:
        sol = root(fun, z0, jac=jac, method="hybr", options={"xtol": 1e-13, "maxfev": 20 * max_iter})
        x, F = sol.x, sol.fun
    except _Converged as done:
        x, F = done.z, done.F
    except (np.linalg.LinAlgError, ValueError):
        x, F = None, None
    if x is not None and np.all(np.isfinite(F)) and np.max(np.abs(F)) < tol and np.all(x[-nd:] >= 0):
        return NewtonResult(x, True, calls[0], float(np.max(np.abs(F))), "",
                            (time.perf_counter() - t0) * 1e3)
    res = levenberg_marquardt(problem, z0, tol, max_iter)
    res.iterations += calls[0]
    res.wall_ms = (time.perf_counter() - t0) * 1e3
    return res


def _newton(problem, z, tol, max_iter, max_damped=None):
    """Plain Newton with backtracking; quadratic from a warm start. (z, F, iterations).
    Stops early (as not converged) after `max_damped` damped steps in a row: far from
    quadratic convergence the fallback solvers do better."""
    F, J = problem.jacobian(z)          # the residual comes with the Jacobian: one pass for both
    fn = np.linalg.norm(F)
    damped = 0
    for it in range(max_iter):
        if not np.isfinite(fn):
            return None, F, it
        if np.max(np.abs(F)) < tol:
            return z, F, it
        if it > 0:
            J = problem.jacobian(z)[1]
        try:
            step = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            return None, F, it
        t = 1.0
        while t > 1e-3:
            zt = z + t * step
            Ft = problem.residual(zt)
            ft = np.linalg.norm(Ft)
            if np.isfinite(ft) and ft < (1 - 0.5 * t) * fn + 1e-300:
                break
            t *= 0.5
        else:
            return z, F, it + 1
        z, F, fn = zt, Ft, ft
        damped = damped + 1 if t < 1.0 else 0
        if damped == max_damped:
            return z, F, it + 1
    return z, F, max_iter


def levenberg_marquardt(problem: ShootingProblem, z0, tol=1e-10, max_iter=60, duration_floor=0.0):
    """Levenberg-Marquardt with the exact Jacobian and bound-clamped durations.

    The damping keeps steps bounded along directions in which the optimum is a family
    (e.g. the free initial coast on a circular orbit with fixed EI conditions, where
    S(τ1) = 0 becomes redundant) and vanishes near a regular root, where the iteration
    is Newton's and converges quadratically.
    """
    t0 = time.perf_counter()
    z = np.array(z0, float)
    nd = problem.N
    F, J = problem.jacobian(z)
    f2 = float(F @ F)
    A = J.T @ J
    mu = 1e-6 * float(np.max(np.diag(A)))
    nu = 2.0
    it = nfail = 0
    ok, reason = False, "max iterations"
    while it < max_iter:
        if not np.isfinite(f2):
            reason = "non-finite residual"
            break
        if np.max(np.abs(F)) < tol:
            ok, reason = True, ""
            break
        if not np.all(np.isfinite(J)):
            reason = "non-finite Jacobian"
            break
        it += 1
        D = np.sqrt(np.diag(A) + 1e-24)
        # augmented least squares [J; √μ D] s = [-F; 0] (no normal equations: J is ill-conditioned)
        s = np.linalg.lstsq(np.vstack([J, np.diag(math.sqrt(mu) * D)]),
                            np.concatenate([-F, np.zeros(F.size)]), rcond=None)[0]
        zt = z + s
        zt[-nd:] = np.maximum(zt[-nd:], duration_floor)
        s = zt - z
        Ft = problem.residual(zt)
        ft2 = float(Ft @ Ft) if np.all(np.isfinite(Ft)) else np.inf
        pred = f2 - float(np.sum((F + J @ s) ** 2))
        rho = (f2 - ft2) / pred if pred > 0 else -1.0
        if rho > 1e-4:
            z, F = zt, Ft
            F, J = problem.jacobian(z)
            f2 = float(F @ F)
            A = J.T @ J
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            nfail = 0
        else:
            mu *= nu
            nu *= 2.0
            nfail += 1
            if nfail > 30:
                reason = "no progress"
                break
    return NewtonResult(z, ok, it, float(np.max(np.abs(F))) if np.all(np.isfinite(F)) else float("inf"),
                        reason, (time.perf_counter() - t0) * 1e3)
