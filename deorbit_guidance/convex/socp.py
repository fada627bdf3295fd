"""The burn SOCP of the convex method, built once per (nodes, terminal rows) as Clarabel's
conic matrices (BurnSOCP: a fixed sparsity pattern, so a successive iteration or a guidance
cycle only writes numbers into it; no cvxpy import or canonicalisation at run time). CvxpyBurnSOCP is the same problem modelled in cvxpy (DPP Parameters), the
reference the assembly is tested against.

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


class CvxpyBurnSOCP:
    """The same SOCP modelled in cvxpy (DPP Parameters; the reference BurnSOCP's assembly is
    checked against, tests/test_convex.py): `solve(deadline, **values)` sets the parameters and
    solves with Clarabel through cvxpy; the solution as BurnSOCP's (ds, u, sigma, nu, duals)."""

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
        self.uv = cp.Variable((N, 3), name="u")
        self.sv = cp.Variable(N, name="sigma")
        self.dsv = cp.Variable(name="ds")
        self.nuv = cp.Variable(k, name="nu")
        r, v, u, s, ds = self.r, self.v, self.uv, self.sv, self.dsv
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
                 self.J @ xw - self.b == self.nuv,
                 cp.norm(xw - self.xbar, 2) <= self.delta,
                 cp.abs(ds) <= self.delta_s,
                 cp.norm(cp.vec(u - self.ubar, order="F"), 2) <= self.delta_u,
                 ds >= self.ds_min]
        self.problem = cp.Problem(cp.Minimize(ds + VIRTUAL_CONTROL_WEIGHT * cp.norm1(self.nuv)), cons)
        assert self.problem.is_dcp(dpp=True)
        self.ds: float = 0.0                    # the solution (after an optimal solve)
        self.u: np.ndarray | None = None
        self.sigma: np.ndarray | None = None
        self.nu: np.ndarray | None = None
        self.duals: np.ndarray | None = None

    def solve(self, deadline: float | None = None, **values):
        """Set the parameters (keyword = attribute name) and solve; returns cvxpy's status, or
        TIME_LIMIT when the deadline (time.perf_counter()) came first, passed to Clarabel as
        its own time limit so a solve does not run past it. cvxpy's warnings are not let
        through: the status says what they say."""
        cp = _cvxpy()
        self.duals = None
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
        if self.uv.value is not None:
            self.ds, self.u = float(self.dsv.value), np.asarray(self.uv.value, float)
            self.sigma, self.nu = np.asarray(self.sv.value, float), np.asarray(self.nuv.value, float)
        self.duals = (np.stack([np.asarray(c.dual_value, float) for c in self.vel], axis=1)
                      if self.vel[0].dual_value is not None else None)
        return self.problem.status

# Clarabel's statuses in cvxpy's words (what the successive iteration tests)
_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate", "PrimalInfeasible": "infeasible",
           "AlmostPrimalInfeasible": "infeasible_inaccurate", "DualInfeasible": "unbounded",
           "AlmostDualInfeasible": "unbounded_inaccurate", "MaxIterations": "user_limit", "MaxTime": "user_limit"}
_RETRY = ("NumericalError", "InsufficientProgress", "Unsolved")
_LOOSE = {"max_iter": 400, "tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7,
          "static_regularization_constant": 1e-7}


def _clarabel():
    """clarabel, imported when a problem is first built; cvxpy (the reference model,
    CvxpyBurnSOCP) is checked to be installed, not imported (0.7 s)."""
    import importlib.util

    from deorbit_guidance.errors import MissingDependency
    cl = require("clarabel", FEATURE, "cvxpy clarabel")
    if importlib.util.find_spec("cvxpy") is None:
        raise MissingDependency(f"{FEATURE} needs cvxpy, which is not installed: pip install cvxpy clarabel "
                                "(the tested versions: requirements.txt)")
    return cl


class BurnSOCP:
    """The burn SOCP of the module doc assembled as Clarabel's conic matrices directly, once per
    (N, k): the sparsity pattern is fixed, a solve writes the numbers into it (numpy, no
    canonicalisation) and hands them to a new Clarabel solver (_run). `solve(deadline, **values)` takes the values of
    solver._params; afterwards ds, u (N, 3), sigma (N), nu (k) and duals (the velocity rows'
    multipliers, (N−1, 3)) hold the solution.

    Variables x = (r_1..r_{N−1}, v_1..v_{N−1}, u_0..u_{N−1}, ds, t_1..t_k, ν_1..ν_k): r_0, v_0
    are the given state (moved to the right-hand side), σ_j = σ̄_j + ds σ'_j is substituted into
    the cone rows, J x_w − ν = b are equality rows and |ν| ≤ t its epigraph (cost ds + W Σ t).
    (With ν substituted, ±(J x_w − b) ≤ t, a third of the cycles' SOCPs ended in Clarabel's
    InsufficientProgress.)"""

    def __init__(self, n_nodes: int, n_terminal: int):
        cl = _clarabel()
        import scipy.sparse as sp
        self._cl = cl
        N, k = int(n_nodes), int(n_terminal)
        self.N, self.k = N, k
        self.last_solve_s = 0.05         # wall time of the last solve: one more fits a deadline?
        M = N - 1
        self.oV, self.oU = 3 * M, 6 * M
        self.oD = self.oU + 3 * N
        self.oT = self.oD + 1
        self.oN = self.oT + k
        self.n_var = self.oN + k
        self.Q0 = 3 * M                                  # velocity rows
        self.E0 = 6 * M                                  # ν rows
        self.NN0 = 6 * M + k                             # nonnegative rows
        self.S0 = self.NN0 + 2 * k + 3                   # node cones
        self.X0 = self.S0 + 4 * N                        # burn-end trust cone
        self.U0 = self.X0 + 7                            # control trust cone
        self.n_row = self.U0 + 1 + 3 * N
        rows, cols = self._pattern()
        nnz = len(rows)
        A = sp.csc_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=(self.n_row, self.n_var))
        assert A.nnz == nnz                              # no duplicate entries
        self._perm = A.data.astype(np.int64) - 1         # COO order → CSC data order
        self._A = A
        self._P = sp.csc_matrix((self.n_var, self.n_var))
        self._q = np.zeros(self.n_var)
        self._q[self.oD] = 1.0
        self._q[self.oT:self.oT + k] = VIRTUAL_CONTROL_WEIGHT
        self._cones = [cl.ZeroConeT(6 * M + k), cl.NonnegativeConeT(2 * k + 3)] + \
            [cl.SecondOrderConeT(4)] * N + [cl.SecondOrderConeT(7), cl.SecondOrderConeT(3 * N + 1)]
        self.ds: float = 0.0                    # the solution (after an optimal solve)
        self.u: np.ndarray | None = None
        self.sigma: np.ndarray | None = None
        self.nu: np.ndarray | None = None
        self.duals: np.ndarray | None = None

    # index helpers (j: node, m: component)
    def _r(self, j, m):
        return 3 * (j - 1) + m

    def _v(self, j, m):
        return self.oV + 3 * (j - 1) + m

    def _u(self, j, m):
        return self.oU + 3 * j + m

    def _pattern(self):
        """(rows, cols) of A's entries in the order _values writes them."""
        N, k = self.N, self.k
        j = np.arange(1, N)[:, None]                     # (M, 1)
        m = np.arange(3)[None, :]                        # (1, 3)
        j2, m2 = j[1:], m                                # j ≥ 2 (node j−1 is a variable)
        R, C = [], []

        def add(r, c):
            r, c = np.broadcast_arrays(r, c)
            R.append(r.ravel())
            C.append(c.ravel())
        # position rows 3(j−1)+m
        pr = 3 * (j - 1) + m
        add(pr, self._r(j, m))
        add(pr[1:], self._r(j2 - 1, m2))
        add(pr, self._v(j, m))
        add(pr[1:], self._v(j2 - 1, m2))
        add(pr, np.full_like(pr, self.oD))
        # velocity rows Q0 + 3(j−1)+i
        vr = self.Q0 + pr
        add(vr, self._v(j, m))
        add(vr[1:], self._v(j2 - 1, m2))
        add(vr, self._u(j, m))
        add(vr, self._u(j - 1, m))
        for mm in range(3):                              # G_j[i, mm] r_j,mm and G_{j−1}[i, mm] r_{j−1},mm
            add(vr, np.broadcast_to(self._r(j, mm), vr.shape))
            add(vr[1:], np.broadcast_to(self._r(j2 - 1, mm), vr[1:].shape))
        add(vr, np.full_like(vr, self.oD))
        # ν rows J x_w − ν = b, then terminal rows ±ν − t ≤ 0
        xw = np.r_[[self._r(N - 1, c) for c in range(3)], [self._v(N - 1, c) for c in range(3)]]
        add(self.E0 + np.arange(k)[:, None], xw[None, :])
        add(self.E0 + np.arange(k), self.oN + np.arange(k))
        for sgn in range(2):
            rr = self.NN0 + sgn * k + np.arange(k)
            add(rr, self.oN + np.arange(k))
            add(rr, self.oT + np.arange(k))
        add(np.arange(3) + self.NN0 + 2 * k, np.full(3, self.oD))          # |ds| ≤ δ_s, ds ≥ ds_min
        # node cones (σ_j, u_j)
        jn = np.arange(N)
        add(self.S0 + 4 * jn, np.full(N, self.oD))
        add(self.S0 + 4 * jn[:, None] + 1 + m, self._u(jn[:, None], m))
        # burn-end trust cone (row X0 has no entries) and control trust cone (row U0 neither)
        add(self.X0 + 1 + np.arange(6), xw)
        add(self.U0 + 1 + np.arange(3 * N), self.oU + np.arange(3 * N))
        return np.concatenate(R), np.concatenate(C)

    def _values(self, v):
        """A's entries (the _pattern order) and b for the parameter values v."""
        N, k = self.N, self.k
        M = N - 1
        hb, h1 = float(v["hb"]), 0.5 / (N - 1)
        hG, J = np.asarray(v["hG"], float), np.asarray(v["J"], float)
        D = []
        D += [np.ones(3 * M), -np.ones(3 * (M - 1)), np.full(3 * M, -hb), np.full(3 * (M - 1), -hb),
              (-h1 * np.asarray(v["vsum"], float)).ravel()]
        D += [np.ones(3 * M), -np.ones(3 * (M - 1)), np.full(3 * M, -hb), np.full(3 * M, -hb)]
        for mm in range(3):
            D += [-hG[1:, :, mm].ravel(), -hG[1:-1, :, mm].ravel()]
        D += [(-h1 * np.asarray(v["fsum"], float)).ravel()]
        D += [J.ravel(), -np.ones(k), np.ones(k), -np.ones(k), -np.ones(k), -np.ones(k)]
        D += [np.array([1.0, -1.0, -1.0])]
        D += [-np.asarray(v["sig_der"], float), -np.ones(3 * N), -np.ones(6), -np.ones(3 * N)]
        data = np.concatenate(D)
        b = np.zeros(self.n_row)
        r0, v0 = np.asarray(v["r0"], float), np.asarray(v["v0"], float)
        b[0:3] = r0 + hb * v0
        hc = np.asarray(v["hc"], float)
        b[self.Q0:self.Q0 + 3 * M] = (hc[1:] + hc[:-1]).ravel()
        b[self.Q0:self.Q0 + 3] += v0 + hG[0] @ r0
        bt = np.asarray(v["b"], float)
        b[self.E0:self.E0 + k] = bt
        b[self.NN0 + 2 * k:self.NN0 + 2 * k + 3] = [float(v["delta_s"]), float(v["delta_s"]), -float(v["ds_min"])]
        b[self.S0 + 4 * np.arange(N)] = np.asarray(v["sig_bar"], float)
        b[self.X0] = float(v["delta"])
        b[self.X0 + 1:self.X0 + 7] = -np.asarray(v["xbar"], float)
        b[self.U0] = float(v["delta_u"])
        b[self.U0 + 1:] = -np.asarray(v["ubar"], float).ravel()
        return data, b

    def _settings(self, time_limit, loose):
        st = self._cl.DefaultSettings()
        st.verbose = False
        if time_limit is not None:
            st.time_limit = float(time_limit)
        for key, val in (_LOOSE.items() if loose else ()):
            setattr(st, key, val)
        return st

    def _run(self, A, b, time_limit, loose):
        """One Clarabel solve from scratch: a solver made for these numbers (its equilibration
        is theirs; a data update would keep the scaling of the problem solved before, which on
        the cold start's widely varying trust regions ended in InsufficientProgress, and would
        make a solve depend on the one before it: the same request, the same plan)."""
        return self._cl.DefaultSolver(self._P, self._q, A, b, self._cones, self._settings(time_limit, loose)).solve()

    def solve(self, deadline: float | None = None, **values):
        """Write the values (solver._params) into the matrices and solve; returns the status in
        cvxpy's words ("optimal", "optimal_inaccurate", "infeasible", ...), or TIME_LIMIT when
        the deadline (time.perf_counter()) came first: the time left is Clarabel's own
        time_limit, so a solve does not run past it. A solve that stops on numerical trouble
        is tried once more with looser tolerances (as before with cvxpy's SolverError)."""
        t0 = time.perf_counter()
        left = None
        if deadline is not None:
            left = deadline - t0
            if left <= self.last_solve_s:        # the assembly is not under Clarabel's limit
                return TIME_LIMIT
        self.duals = None
        data, b = self._values(values)
        A = self._A.copy()
        A.data = data[self._perm]
        sol = self._run(A, b, left, False)
        status = str(sol.status)
        if status in _RETRY:
            if deadline is not None:
                left = deadline - time.perf_counter()
                if left <= 0:
                    return TIME_LIMIT
            sol = self._run(A, b, left, True)
            status = str(sol.status)
        self.last_solve_s = time.perf_counter() - t0
        if status == "MaxTime" or (deadline is not None and time.perf_counter() >= deadline and status != "Solved"):
            return TIME_LIMIT
        if status in _RETRY:
            return f"solver error: Clarabel {status}"
        out = _STATUS.get(status, f"solver error: Clarabel {status}")
        if out in ("optimal", "optimal_inaccurate"):
            x = np.asarray(sol.x, float)
            self.ds = float(x[self.oD])
            self.u = x[self.oU:self.oD].reshape(self.N, 3)
            self.sigma = np.asarray(values["sig_bar"], float) + self.ds * np.asarray(values["sig_der"], float)
            self.nu = x[self.oN:self.oN + self.k]
            self.duals = np.asarray(sol.z, float)[self.Q0:self.Q0 + 3 * (self.N - 1)].reshape(self.N - 1, 3)
        return out


_CACHE: dict = {}
_BUILD_S = [0.05]        # wall time of the last build (and first solve's compile): one more fits?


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
