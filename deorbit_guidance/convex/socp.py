"""The burn SOCP of the convex method, built once per (nodes, terminal rows) with cvxpy
Parameters (DPP), so a successive iteration or a guidance cycle only updates numbers.

The engine is not throttleable (thrust T or 0, as the plant flies it), so the burn is at full
thrust from ignition to cut-off and its length is a decision variable by time dilation: the
N nodes sit at t_j = s·τ_j, τ_j = j/(N−1), with the burn length s = s̄ + ds. Minimum
propellant is then minimum s. Variables (nondimensional, mass unit = mass at ignition):
    r, v (N, 3), u = T/m direction-free acceleration (N, 3), σ (N) its relaxed magnitude,
    ds (burn-length change), ν (k') virtual control.
Pinson (2016) P3 with the deorbit changes of the design digest §15, linearised about the
previous iterate (s̄, r̄, ū; bars are parameters):
    trapezoidal dynamics (7.1), h̄ = s̄/(2(N−1)), h1 = 1/(2(N−1)):
        r_j − r_{j−1} = h̄ (v_j + v_{j−1}) + h1 ds (v̄_j + v̄_{j−1})
        v_j − v_{j−1} = h̄ (u_j + u_{j−1} + G_j r_j + G_{j−1} r_{j−1} + c_j + c_{j−1})
                        + h1 ds (ū_j + ḡ_j + ū_{j−1} + ḡ_{j−1})
    gravity by the successive solution method (Ch. 6): g(r) ≈ G(r̄) r + c(r̄) (G the Kepler
        gradient, or Pinson's Option 5 dom·I; c carries the rest and J2);
    relaxed thrust (5.42), lossless: ‖u_j‖ ≤ σ_j, σ_j = T/m_j(s̄) + ∂(T/m_j)/∂s·ds (the mass
        of a full-thrust burn, m_j = 1 − q s τ_j, i.e. z_j = ln m_j; its convexity makes the
        tangent conservative);
    EI conditions through the exact coast map, linearised (SCvx):  J x_w − b = ν;
    trust region:  ‖x_w − x̄_w‖ ≤ Δ, |ds| ≤ Δ_s, ‖u − ū‖ ≤ Δ_u (all nodes);
    cost:  min ds + W ‖ν‖₁  (= max z_f, (5.38), for a full-thrust burn).
"""
from __future__ import annotations

import time
import warnings

import numpy as np

from deorbit_guidance.errors import require

VIRTUAL_CONTROL_WEIGHT = 1.0e3
TIME_LIMIT = "time limit"      # BurnSOCP.solve: the deadline came before a solution
FEATURE = "the convex method (--method convex, --cold-fallback convex)"


def _cvxpy():
    """cvxpy, imported when a problem is first built (so the rest of the guidance imports without
    it), with Clarabel checked too: cvxpy would otherwise report a missing solver as a failed solve."""
    require("clarabel", FEATURE, "cvxpy clarabel")
    return require("cvxpy", FEATURE, "cvxpy clarabel")


class BurnSOCP:
    """One compiled problem; `solve(**values)` sets the parameters and solves with Clarabel."""

    def __init__(self, n_nodes: int, n_terminal: int):
        cp = _cvxpy()
        N, k = int(n_nodes), int(n_terminal)
        self.N, self.k = N, k
        self.last_solve_s = 0.5          # wall time of the last solve: one more fits a deadline?
        #                                  (the first solve compiles the DPP problem: ~0.3 s)
        h1 = 0.5 / (N - 1)
        P = cp.Parameter
        self.r0 = P(3, name="r0")
        self.v0 = P(3, name="v0")
        self.hb = P(nonneg=True, name="hb")
        self.vsum = P((N - 1, 3), name="vsum")
        self.fsum = P((N - 1, 3), name="fsum")
        self.hG = [[P(N, name=f"hG{i}{m}") for m in range(3)] for i in range(3)]
        self.hc = P((N, 3), name="hc")
        self.sig_bar = P(N, nonneg=True, name="sig_bar")
        self.sig_der = P(N, name="sig_der")
        self.J = P((k, 6), name="J")
        self.b = P(k, name="b")
        self.xbar = P(6, name="xbar")
        self.delta = P(nonneg=True, name="delta")
        self.delta_s = P(nonneg=True, name="delta_s")
        self.ds_min = P(name="ds_min")
        self.ubar = P((N, 3), name="ubar")
        self.delta_u = P(nonneg=True, name="delta_u")

        self.r = cp.Variable((N, 3), name="r")
        self.v = cp.Variable((N, 3), name="v")
        self.u = cp.Variable((N, 3), name="u")
        self.s = cp.Variable(N, name="sigma")
        self.ds = cp.Variable(name="ds")
        self.nu = cp.Variable(k, name="nu")
        r, v, u, s, ds = self.r, self.v, self.u, self.s, self.ds
        xw = cp.hstack([r[N - 1], v[N - 1]])
        cons = [r[0] == self.r0, v[0] == self.v0,
                r[1:] - r[:-1] == self.hb * (v[1:] + v[:-1]) + h1 * ds * self.vsum]
        self.vel = []
        for i in range(3):
            acc = sum(cp.multiply(self.hG[i][m], r[:, m]) for m in range(3)) + self.hc[:, i]
            c = (v[1:, i] - v[:-1, i] == self.hb * (u[1:, i] + u[:-1, i]) + acc[1:] + acc[:-1]
                 + h1 * ds * self.fsum[:, i])
            self.vel.append(c)
        cons += self.vel
        self.cone = cp.norm(u, 2, axis=1) <= s
        cons += [self.cone,
                 s == self.sig_bar + ds * self.sig_der,
                 self.J @ xw - self.b == self.nu,
                 cp.norm(xw - self.xbar, 2) <= self.delta,
                 cp.abs(ds) <= self.delta_s,
                 cp.norm(cp.vec(u - self.ubar, order="F"), 2) <= self.delta_u,
                 ds >= self.ds_min]
        self.problem = cp.Problem(cp.Minimize(ds + VIRTUAL_CONTROL_WEIGHT * cp.norm1(self.nu)), cons)
        assert self.problem.is_dcp(dpp=True)

    def solve(self, deadline: float | None = None, **values):
        """Set the parameters (keyword = attribute name) and solve; returns cvxpy's status, or
        TIME_LIMIT when the deadline (time.perf_counter()) came first, passed to Clarabel as
        its own time limit so a solve does not run past it. cvxpy's warnings are not let
        through: the status says what they say."""
        cp = _cvxpy()
        hG = values.pop("hG")
        for i in range(3):
            for m in range(3):
                self.hG[i][m].value = hG[:, i, m]
        for name, val in values.items():
            getattr(self, name).value = val
        opts = {}
        t0 = time.perf_counter()
        if deadline is not None:
            left = deadline - t0
            if left <= self.last_solve_s:    # cvxpy's canonicalisation is not under Clarabel's limit
                return TIME_LIMIT
            opts["time_limit"] = left
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                self.problem.solve(solver=cp.CLARABEL, **opts)
            except cp.error.SolverError:
                try:                     # Clarabel stopped early (insufficient progress): looser, longer
                    self.problem.solve(solver=cp.CLARABEL, max_iter=400, tol_gap_abs=1e-7, tol_gap_rel=1e-7,
                                       tol_feas=1e-7, static_regularization_constant=1e-7, **opts)
                except cp.error.SolverError as exc:
                    return f"solver error: {exc}"
        self.last_solve_s = time.perf_counter() - t0
        if deadline is not None and time.perf_counter() >= deadline and self.problem.status != "optimal":
            return TIME_LIMIT
        return self.problem.status

    def velocity_duals(self):
        """Duals of the velocity-dynamics rows, (N−1, 3) (row j couples nodes j and j+1)."""
        return np.stack([np.asarray(c.dual_value, float) for c in self.vel], axis=1)


_CACHE: dict = {}
_BUILD_S = [0.5]         # wall time of the last build (and first solve's compile): one more fits?


def get_problem(n_nodes: int, n_terminal: int, deadline: float | None = None) -> BurnSOCP | None:
    """The compiled problem for this size (built on first use, then reused); None when it is
    not built yet and less time is left before the deadline (time.perf_counter()) than the
    last build took (a build is not interruptible)."""
    key = (int(n_nodes), int(n_terminal))
    if key not in _CACHE:
        t0 = time.perf_counter()
        if deadline is not None and deadline - t0 <= _BUILD_S[0]:
            return None
        _CACHE[key] = BurnSOCP(*key)
        _BUILD_S[0] = time.perf_counter() - t0
    return _CACHE[key]
