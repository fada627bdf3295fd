"""Successive convexification of the deorbit burn after Pinson (2016), with the deorbit changes
of the design digest §15: one SOCP per iteration over the burn window (socp.BurnSOCP), the
coast to EI as an exact map linearised about the previous iterate, a trust region and virtual
control on the EI conditions, and an outer bounded Brent search over the ignition time (CBC).

Public inputs and outputs are SI/ECI. Every iterate's reference is the exact (RK4)
propagation of the previous SOCP's thrust history, so the merit −z_f + W·|ψ| is measured on
a real trajectory; the trapezoidal rule's defect between the SOCP model and that propagation
is carried into the terminal constraint, so the converged plan meets the EI conditions on
the propagated trajectory, not only on the discretised one.

Length: the iteration, its reference propagation, the warm starts and the CBC ignition search
share one problem context; the cold start (cold_start.py), dynamics (dynamics.py) and the SOCP
(socp.py) are split out.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

from ..config import GuidanceConfig
from ..errors import PlanError
from ..interfaces import require_state
from ..perturbed import j2_nondimensional
from ..sequences import SEQUENCES
from ..sequences import sequence as sequence_of
from ..solution import EIConditions, ei_conditions
from ..targets import TerminalConditions
from ..units import Scales
from .cold_start import cold_burn, cold_controls
from .dynamics import (
    CoastMap,
    coast,
    full_thrust,
    gravity,
    gravity_gradient,
    propagate_burn,
    rtn_frame,
    trapezoid_end,
)
from .socp import TIME_LIMIT, VIRTUAL_CONTROL_WEIGHT, get_problem

DT_TARGET_S = 2.0            # node spacing aimed at (Pinson's nominal 2 s step)
MIN_NODES, MAX_NODES = 41, 301
MAX_ITER = 60
MAX_SOCP_SOLVES = 2000        # solve_convex's default SOCP budget (the CBC search's ~20 burns included)
CONTINUE_PSI = 3e-4          # a cold guess missing EI by more starts with the speed homotopy
POS_TOL_M = 0.5              # Pinson's convergence test: max position change between iterates
FLOOR_PSI_TOL = 1e-6          # ... accepted when no better step is found (trust-region floor)
PSI_TOL = 1e-7               # EI conditions (row-normalised, nondimensional state units: 0.6 m, 0.8 mm/s)
COST_TOL = 1.2e-7             # change of the burn length between iterates (1e-4 s)
TRUST0, TRUST_MIN = 0.1, 1e-9
TRUST0_RESUME = 0.025         # first trust scale of a later guidance cycle's re-solve (near its optimum)
RESUME_SOCPS = 2             # ... and its SOCPs, after which a reference meeting the EI conditions is final
POLISH_KAPPA = 1e3            # trust scale of the final (dual) solve
STOP_KAPPA = 1e-2            # a feasible iterate whose steps keep failing below this trust is final  # trust-region scale κ (≤ 1), shrunk ×¼ on a rejected step
TRUST_X = 0.02               # κ·TRUST_X bounds the burn-end state change (nondim, ~128 km)
TRUST_U = 0.5                # κ·TRUST_U·T·√N bounds the control change (all nodes)
TRUST_S = 0.5                # κ·(TRUST_S·s̄ + 20 s) bounds the burn-length change
_DEBUG = bool(__import__('os').environ.get('CONVEX_DEBUG'))
GRAVITY_FORMS = ("jacobian", "pinson")


@dataclass
class ConvexArc:
    kind: str               # "coast" | "burn"
    start_s: float          # from the plan's state time
    duration_s: float


@dataclass
class ConvexPlan:
    """A convex (SOCP) deorbit plan from one state; times are from t0_s unless named _abs."""
    converged: bool
    reason: str
    sequence: str
    targets: str
    t0_s: float
    arcs: list = field(default_factory=list)
    ei: EIConditions | None = None
    burn_time_s: float = 0.0             # full-thrust equivalent: propellant / ṁ
    propellant_kg: float = 0.0
    delta_v_mps: float = 0.0
    ignition_s: float = 0.0
    window_s: float = 0.0
    n_nodes: int = 0
    times_s: np.ndarray | None = None    # node times (from t0_s)
    direction_eci: np.ndarray | None = None   # thrust direction at the nodes (N, 3)
    thrust_fraction: np.ndarray | None = None  # σ m / T_max at the nodes
    primer_eci: np.ndarray | None = None      # unit primer from the SOCP duals (N, 3)
    primer_norm: np.ndarray | None = None     # |p_j| (normalised to 1 at ignition)
    primer_alignment_min: float = float("nan")  # min cos(thrust, dual primer) on burning nodes
    polish_step_m: float = float("nan")       # how far the final (dual) solve moved the path
    slack_max_mps2: float = float("nan")      # max(σ − |u|) over the nodes (physical units)
    virtual_control: float = float("nan")
    burns: int = 0
    intermediate_nodes: int = 0
    iterations: int = 0
    socp_solves: int = 0
    solve_time_ms: float = 0.0
    position_change_m: list = field(default_factory=list)
    manual_coast_s: float = 0.0
    target_unit: np.ndarray | None = None
    mass_kg: float = 0.0
    _frame: np.ndarray | None = None          # RTN rows at the ignition state (warm starts)

    @property
    def valid(self) -> bool:
        return self.converged

    @property
    def cutoff_s(self) -> float:
        """Engine cut-off (from t0_s) of the full-thrust burn that uses the same propellant."""
        return self.ignition_s + self.burn_time_s

    def direction_at(self, dt_s: float):
        """Unit ECI thrust direction dt_s after t0_s (linear between nodes), None outside burns."""
        if self.times_s is None or self.direction_eci is None or not (self.ignition_s - 1e-9 <= dt_s <= self.cutoff_s + 1e-9):
            return None
        t = self.times_s + self.ignition_s
        d = np.array([np.interp(dt_s, t, self.direction_eci[:, i]) for i in range(3)])
        n = np.linalg.norm(d)
        return d / n if n > 0 else None

    def as_dict(self) -> dict:
        return {
            "method": "convex", "converged": self.converged, "reason": self.reason,
            "sequence": self.sequence, "targets": self.targets, "manual_coast_s": self.manual_coast_s,
            "arcs": [{"kind": a.kind, "start_s": a.start_s, "duration_s": a.duration_s} for a in self.arcs],
            "burn_time_s": self.burn_time_s, "propellant_kg": self.propellant_kg,
            "delta_v_mps": self.delta_v_mps, "ei": None if self.ei is None else dict(self.ei), "iterations": self.iterations,
            "socp_solves": self.socp_solves, "solve_time_ms": self.solve_time_ms,
            "slack_max_mps2": self.slack_max_mps2, "virtual_control": self.virtual_control,
            "burns": self.burns, "intermediate_nodes": self.intermediate_nodes,
            "primer_alignment_min": self.primer_alignment_min, "window_s": self.window_s,
            "n_nodes": self.n_nodes,
        }


class _Budget(Exception):
    """The solve's budget ran out: 'watchdog' (its wall-clock limit) or 'socp' (its SOCP count)."""

    def __init__(self, kind="watchdog"):
        super().__init__(kind)
        self.kind = kind


def _watch(deadline):
    """Raise _Budget past the wall-clock deadline (time.perf_counter())."""
    if time.perf_counter() > deadline:
        raise _Budget()


def _socp(ctx, prob, deadline, stats, kappa, r0, v0, ref):
    """One SOCP of the successive iterations, within both limits of the solve: the SOCP count
    (the budget that decides, the same on any machine) is checked before it, the watchdog
    before it and inside it (Clarabel's own time_limit, BurnSOCP.solve). Returns the status."""
    if stats["socp"] >= stats["max_socp"]:
        raise _Budget("socp")
    _watch(deadline)
    status = prob.solve(deadline, **_params(ctx, r0, v0, ref, kappa))
    stats["socp"] += 1
    stats["status"] = status
    if status == TIME_LIMIT:
        raise _Budget()
    return status


class _Context:
    """Everything fixed for one solve: scales, engine, targets, coast map."""

    def __init__(self, config: GuidanceConfig, mass_kg: float, target_unit, gravity_form="jacobian"):
        if gravity_form not in GRAVITY_FORMS:
            raise PlanError(f"gravity_form must be one of {', '.join(GRAVITY_FORMS)}, got {gravity_form!r}")
        self.config = config
        self.deadline: float | None = None     # time.perf_counter() the solve must end by
        veh = config.vehicle
        self.sc = Scales(config.profile.mu_m3ps2, mass_kg, config.profile.r_ref_m)
        self.T = veh.thrust_n / (mass_kg * self.sc.accel_mps2)             # T/m0 (nondim)
        self.c = (veh.thrust_n / veh.mass_flow_kgps) / self.sc.velocity_mps  # T/ṁ: ż = −σ/c
        self.j2 = j2_nondimensional(self.sc.length_m) if config.gravity == "j2" else 0.0
        self.zdry = math.log(max(veh.dry_mass_kg, 1e-9) / mass_kg) if veh.dry_mass_kg > 0 else -50.0
        self.term = TerminalConditions(config.targets, self.sc.velocity_mps,
                                       target_unit if config.targets.uses_site else None,
                                       self.sc.length_m)
        self.target_unit = None if target_unit is None else np.asarray(target_unit, float)
        self.coast_map = CoastMap(self.term.r_ei, self.j2, self.sc)
        self.gravity_form = gravity_form
        self.mass_kg = mass_kg


@dataclass
class _Ref:
    """A reference: burn length, controls and their exact propagation to EI."""
    sbar: float
    u: np.ndarray
    r: np.ndarray
    v: np.ndarray
    z: np.ndarray
    t_ei: float
    r_ei: np.ndarray
    v_ei: np.ndarray
    psi: np.ndarray          # ψ rows 2..k, normalised
    J: np.ndarray            # their gradient wrt the burn-end state (normalised rows)
    merit: float


def _evaluate(ctx, r0, v0, sbar, u):
    """Propagate the controls u at the nodes t = s̄ τ exactly, coast to EI, linearise ψ there."""
    n = len(u)
    times = sbar * np.linspace(0.0, 1.0, n)
    if 1.0 - ctx.T / ctx.c * sbar <= math.exp(ctx.zdry):
        return None
    a, z = full_thrust(ctx, times)
    r, v, _ = propagate_burn(r0, v0, times, u, a, ctx.c, ctx.j2)
    hit = ctx.coast_map(r[-1], v[-1])
    if hit is None:
        return None
    t_ei, re, ve, D = hit
    psi, G = ctx.term.psi_grad(re[None], ve[None])
    psi, G = psi[0, 1:], G[0][:, 1:].T                  # drop |r| = r_EI (met by the event)
    J = G @ D
    scale = np.linalg.norm(J, axis=1)
    scale[scale == 0] = 1.0
    psi, J = psi / scale, J / scale[:, None]
    merit = sbar + VIRTUAL_CONTROL_WEIGHT * float(np.abs(psi).sum())
    return _Ref(sbar, u, r, v, z, t_ei, re, ve, psi, J, merit)


def _linear_model(ctx, ref):
    """Gravity about the reference, g(r) ≈ G r + c (Kepler gradient, or Pinson Option 5)."""
    g = gravity(ref.r, ctx.j2)
    if ctx.gravity_form == "jacobian":
        G = gravity_gradient(ref.r)
    else:
        rn = np.linalg.norm(ref.r, axis=1)
        G = -np.eye(3)[None] / rn[:, None, None] ** 3
    c = g - np.einsum("nij,nj->ni", G, ref.r)
    return g, G, c


def _trapezoid(r0, v0, times, u, G, c):
    """The SOCP's own (trapezoidal, linear-gravity) propagation of u: its burn-end state."""
    return trapezoid_end(np.asarray(r0, float), np.asarray(v0, float), np.ascontiguousarray(times, dtype=float),
                         np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(G, dtype=float),
                         np.ascontiguousarray(c, dtype=float))


def _inner(ctx, r0, v0, sbar, u, deadline, stats, resume=False):
    """Successive convexification of one full-thrust burn from (r0, v0) (nondim), burn length
    by time dilation. Returns (status, ref, socp, history of max position change in m).
    resume: u is a converged plan's thrust history carried to a later guidance cycle (the
    same burn from a state it flew to): the trust region starts at TRUST0_RESUME, and a
    reference that already meets the EI conditions and that no step improves is final
    without an accepted step first (a cold start needs one), and after RESUME_SOCPS SOCPs
    a reference that meets them is final (the re-solve corrects a one-cycle deviation; the
    steps after that trade noise at Clarabel's accuracy floor, 1e-3 s of burn); a resumed
    solve ends without the polish (_final): its plan has no dual primer."""
    n = len(u)
    ref = _evaluate(ctx, r0, v0, sbar, u)
    if ref is None:
        if 1.0 - ctx.T / ctx.c * sbar <= math.exp(ctx.zdry):
            need = ctx.mass_kg * (ctx.T / ctx.c * sbar)
            return (f"not enough propellant: the {sbar * ctx.sc.time_s:.0f}-s start burn needs {need:.0f} kg, "
                    f"{ctx.mass_kg * (1.0 - math.exp(ctx.zdry)):.0f} kg on board"), None, None, []
        return "the reference burn's coast does not reach the EI radius", None, None, []
    prob = get_problem(n, len(ref.psi), deadline)
    if prob is None:
        raise _Budget()             # not enough time left to build the problem for this size
    kappa = TRUST0_RESUME if resume else TRUST0
    hist = []
    feasible_start = resume and np.max(np.abs(ref.psi)) < PSI_TOL
    for it in range(MAX_ITER):
        _watch(deadline)
        if resume and it >= RESUME_SOCPS and np.max(np.abs(ref.psi)) < PSI_TOL:
            return _final(ctx, r0, v0, ref, prob, hist, stats, resume)     # a cycle's re-solve: its best so far
        sb = ref.sbar
        status = _socp(ctx, prob, deadline, stats, kappa, r0, v0, ref)
        if status not in ("optimal", "optimal_inaccurate"):
            if _DEBUG:
                print(f"  it {it} kappa {kappa:.2e} SOCP status {status}")
            if (hist or feasible_start) and np.max(np.abs(ref.psi)) < PSI_TOL and kappa < STOP_KAPPA:
                return _final(ctx, r0, v0, ref, prob, hist, stats, resume)
            kappa *= 0.25
            if kappa < TRUST_MIN:
                return f"SOCP {status}", ref, prob, hist
            continue
        ds = prob.ds
        cand = _evaluate(ctx, r0, v0, sb + ds, prob.u)
        if _DEBUG:
            print(f"  it {it} kappa {kappa:.2e} ds {ds * ctx.sc.time_s:+.6f} s nu {np.max(np.abs(prob.nu)):.2e} "
                  f"psi_ref {np.max(np.abs(ref.psi)):.2e} psi_new {np.max(np.abs(cand.psi)) if cand else float('nan'):.2e} "
                  f"dmerit {(cand.merit - ref.merit) if cand else float('nan'):+.3e}")
        if cand is None or cand.merit > ref.merit + 1e-13:
            if (hist or feasible_start) and np.max(np.abs(ref.psi)) < PSI_TOL and kappa < STOP_KAPPA:
                return _final(ctx, r0, v0, ref, prob, hist, stats, resume)   # feasible, and no step improves it
            kappa *= 0.25
            if kappa < TRUST_MIN:
                if np.max(np.abs(ref.psi)) < FLOOR_PSI_TOL:
                    return _final(ctx, r0, v0, ref, prob, hist, stats, resume)   # no better step: a local optimum
                return "trust region collapsed", ref, prob, hist
            continue
        dr = float(np.max(np.linalg.norm(cand.r - ref.r, axis=1))) * ctx.sc.length_m
        hist.append(dr)
        ref = cand
        stats["iterations"] += 1
        stats["nu"] = float(np.max(np.abs(prob.nu))) if prob.nu is not None else 0.0
        stats["slack"] = float(np.max(prob.sigma - np.linalg.norm(prob.u, axis=1)))
        kappa = min(1.0, 2.0 * kappa)
        if np.max(np.abs(ref.psi)) < PSI_TOL and (dr < POS_TOL_M or abs(ds) < COST_TOL):
            return _final(ctx, r0, v0, ref, prob, hist, stats, resume)
    return f"no convergence in {MAX_ITER} iterations", ref, prob, hist


def _params(ctx, r0, v0, ref, kappa):
    n = len(ref.u)
    tau = np.linspace(0.0, 1.0, n)
    q = ctx.T / ctx.c
    s_unit = 1.0 / ctx.sc.time_s
    sb = ref.sbar
    times = sb * tau
    g, G, c = _linear_model(ctx, ref)
    hb = 0.5 * sb / (n - 1)
    xbar = _trapezoid(r0, v0, times, ref.u, G, c)
    f = ref.u + g
    m = 1.0 - q * times
    return dict(r0=r0, v0=v0, hb=hb, vsum=ref.v[1:] + ref.v[:-1], fsum=f[1:] + f[:-1],
                hG=hb * G, hc=hb * c, sig_bar=ctx.T / m, sig_der=ctx.T * q * tau / m ** 2,
                J=ref.J, b=ref.J @ xbar - ref.psi, xbar=xbar, delta=kappa * TRUST_X,
                delta_s=kappa * (TRUST_S * sb + 20.0 * s_unit), ds_min=0.5 * s_unit - sb,
                ubar=ref.u, delta_u=kappa * TRUST_U * ctx.T * math.sqrt(n))


def _final(ctx, r0, v0, ref, prob, hist, stats, resume):
    """The converged reference: polished for the duals (_polish), or as it is for a later
    guidance cycle's re-solve (the guidance flies the directions, not the primer: one SOCP
    less per cycle). Its relaxation slack is then that of its own controls."""
    if not resume:
        return _polish(ctx, r0, v0, ref, prob, hist, stats)
    a, _ = full_thrust(ctx, ref.sbar * np.linspace(0.0, 1.0, len(ref.u)))
    stats["slack"] = float(np.max(a - np.linalg.norm(ref.u, axis=1)))
    return "", ref, None, hist


def _polish(ctx, r0, v0, ref, prob, hist, stats):
    """One more SOCP about the converged reference with the trust region opened wide, so that
    no trust-region multiplier enters the duals the primer is read from (at a local optimum
    the solution stays where it is); its step is kept only if it is no worse. How far its
    solution moved is reported (ConvexPlan.polish_step_m): when it moved, its duals belong to
    another linearised solution and the dual primer is not that of the plan."""
    status = _socp(ctx, prob, ctx.deadline, stats, POLISH_KAPPA, r0, v0, ref)
    if status in ("optimal", "optimal_inaccurate"):
        stats["slack"] = float(np.max(prob.sigma - np.linalg.norm(prob.u, axis=1)))
        cand = _evaluate(ctx, r0, v0, ref.sbar + prob.ds, prob.u)
        stats["polish_step_m"] = (float(np.max(np.linalg.norm(cand.r - ref.r, axis=1))) * ctx.sc.length_m
                                  if cand is not None else float("nan"))
        if cand is not None and cand.merit <= ref.merit + 1e-12 and np.max(np.abs(cand.psi)) < FLOOR_PSI_TOL:
            ref = cand
    return "", ref, prob, hist


def _nodes_for(ctx, sbar):
    return int(np.clip(round(sbar * ctx.sc.time_s / DT_TARGET_S) + 1, MIN_NODES, MAX_NODES))


def _warm_controls(ctx, warm: ConvexPlan, t_s, r0, v0, sbar, n, mode):
    """Full-thrust controls at n nodes over [t_s, t_s + s̄] from an earlier plan's directions:
    'time' resamples them at the same absolute times (a later guidance cycle), 'rotate'
    carries them, relative to ignition, from the frame of its ignition state to this one (a
    different ignition time)."""
    assert warm.times_s is not None and warm.direction_eci is not None      # a solved plan
    old_t = warm.times_s + warm.ignition_s + warm.t0_s            # absolute s
    d_old = warm.direction_eci
    times = sbar * np.linspace(0.0, 1.0, n)
    if mode == "time":
        q = t_s + times * ctx.sc.time_s
    else:
        q = old_t[0] + times * ctx.sc.time_s * (old_t[-1] - old_t[0]) / max(sbar * ctx.sc.time_s, 1e-9)
    d = np.stack([np.interp(q, old_t, d_old[:, i]) for i in range(3)], 1)
    if mode != "time":
        d = d @ (rtn_frame(r0, v0).T @ warm._frame).T
    d /= np.linalg.norm(d, axis=1)[:, None]
    a, _ = full_thrust(ctx, times)
    return a[:, None] * d


def _solve_bc(ctx, t_s, r0, v0, warm, deadline, stats, warm_mode="rotate"):
    """One full-thrust burn from (r0, v0) (nondim) at t_s; returns (status, ref, prob, hist)."""
    if warm is not None and warm.direction_eci is not None:
        sbar = warm.burn_time_s / ctx.sc.time_s
        if warm_mode == "time":
            sbar -= (t_s - warm.t0_s - warm.ignition_s) / ctx.sc.time_s
            n = warm.n_nodes
        else:
            n = _nodes_for(ctx, sbar)
        sbar = max(sbar, 1.0 / ctx.sc.time_s)
        u = _warm_controls(ctx, warm, t_s, r0, v0, sbar, n, warm_mode)
        res = _inner(ctx, r0, v0, sbar, u, deadline, stats, resume=warm_mode == "time")
        if not res[0]:
            return res
    sbar, alpha, beta = cold_burn(ctx, r0, v0, lambda: _watch(deadline))
    n = _nodes_for(ctx, sbar)
    u = cold_controls(ctx, r0, v0, sbar, n, alpha, beta)
    if _evaluate(ctx, r0, v0, sbar, u) is None and (alpha or beta):
        u = cold_controls(ctx, r0, v0, sbar, n)     # the fitted guess misses EI: the plain retro burn
    ref = _evaluate(ctx, r0, v0, sbar, u)
    if ref is not None and np.max(np.abs(ref.psi)) > CONTINUE_PSI:
        res = _continue_speed(ctx, r0, v0, sbar, u, deadline, stats)
        if res is not None:
            return res
    return _inner(ctx, r0, v0, sbar, u, deadline, stats)


def _continue_speed(ctx, r0, v0, sbar, u, deadline, stats, steps=4, max_halvings=3):
    """Homotopy in the EI speed condition when the cold solve fails (the guess cannot meet
    every EI condition, e.g. above the transfer-apogee limit; docs/shooting.md): start with
    the speed target moved to what the guess reaches (TerminalConditions.speed_offset), and
    move it back to the target in steps, each warm-started from the last. None if it fails."""
    ref = _evaluate(ctx, r0, v0, sbar, u)
    if ref is None:
        return None
    term = ctx.term
    off0 = term.offset_for(ref.r_ei, ref.v_ei)
    if not math.isfinite(off0) or off0 == 0.0:
        return None
    cur, frac, step = ref, 1.0, 1.0 / steps
    res = None
    try:
        term.speed_offset = off0
        res = _inner(ctx, r0, v0, cur.sbar, cur.u, deadline, stats)
        if res[0]:
            return None
        cur = res[1]
        halvings = 0
        while frac > 0.0:
            nxt = max(0.0, frac - step)
            term.speed_offset = off0 * nxt
            trial = _inner(ctx, r0, v0, cur.sbar, cur.u, deadline, stats)
            if trial[0]:
                halvings += 1
                if halvings > max_halvings:
                    return None
                step *= 0.5
                continue
            res, cur, frac = trial, trial[1], nxt
        return res
    finally:
        term.speed_offset = 0.0


def warm_from_directions(t0_s, ignition_s, burn_time_s, direction_fn, r_ign_m, v_ign_mps, n_nodes=None):
    """A warm start for solve_convex from another method's burn: direction_fn(dt) is its unit
    thrust direction dt seconds after ignition (e.g. the indirect plan's primer; design
    digest §15.5.4: the indirect trajectory as the k = 0 reference). r/v_ign: the state at
    ignition (for the frame the directions are carried in)."""
    n = n_nodes or int(np.clip(round(burn_time_s / DT_TARGET_S) + 1, MIN_NODES, MAX_NODES))
    p = ConvexPlan(True, "", "BC", "", float(t0_s))
    p.ignition_s, p.burn_time_s, p.n_nodes = float(ignition_s), float(burn_time_s), n
    p.times_s = np.linspace(0.0, burn_time_s, n)
    p.direction_eci = np.array([direction_fn(float(t)) for t in p.times_s])
    p._frame = rtn_frame(np.asarray(r_ign_m, float), np.asarray(v_ign_mps, float))
    return p


def _failure(seq, status, stats, t_start):
    """A failed solve's reason in the method's words: what stopped it, the last SOCP's status
    (Clarabel's, as cvxpy names it), the SOCP solves and accepted iterations, the time."""
    last = stats.get("status")
    return (f"the convex {seq} solve did not converge: {status} (last SOCP status: "
            f"{last.replace('_', ' ') if last else 'none solved'}; {stats['socp']} SOCP solves, "
            f"{stats['iterations']} accepted iterations, {time.perf_counter() - t_start:.2f} s)")


def _finish(ctx, t_s, lead_s, seq, status, ref, prob, hist, stats, t_start):
    """ConvexPlan from the last iterate (SI), with the slack and dual-primer checks."""
    cfg = ctx.config
    sc = ctx.sc
    plan = ConvexPlan(converged=not status, reason=_failure(seq, status, stats, t_start) if status else "",
                      sequence=seq, targets=cfg.targets.name, t0_s=t_s)
    plan.iterations, plan.socp_solves = stats["iterations"], stats["socp"]
    plan.target_unit, plan.mass_kg = ctx.target_unit, ctx.mass_kg
    plan.position_change_m = hist
    plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
    if ref is None:
        return plan
    n = len(ref.u)
    plan.times_s = ref.sbar * np.linspace(0.0, 1.0, n) * sc.time_s
    plan.ignition_s = lead_s
    plan.n_nodes = n
    plan._frame = rtn_frame(ref.r[0], ref.v[0])
    un = np.linalg.norm(ref.u, axis=1)
    plan.direction_eci = ref.u / np.where(un > 0, un, 1.0)[:, None]
    a, _ = full_thrust(ctx, ref.sbar * np.linspace(0.0, 1.0, n))
    plan.thrust_fraction = un / a
    plan.burn_time_s = ref.sbar * sc.time_s
    plan.window_s = plan.burn_time_s
    plan.slack_max_mps2 = stats.get("slack", float("nan")) * sc.accel_mps2
    m_end = ctx.mass_kg * math.exp(ref.z[-1])
    plan.propellant_kg = ctx.mass_kg - m_end
    plan.delta_v_mps = cfg.vehicle.delta_v_mps(ctx.mass_kg, m_end)
    t_ei_s = plan.burn_time_s + ref.t_ei * sc.time_s
    plan.ei = ei_conditions(ref.r_ei * sc.length_m, ref.v_ei * sc.velocity_mps, lead_s + t_ei_s,
                            t_s + lead_s + t_ei_s, ctx.config, ctx.target_unit)
    plan.virtual_control = float(stats.get("nu", float("nan")))
    plan.polish_step_m = float(stats.get("polish_step_m", float("nan")))
    plan.burns = 1
    plan.intermediate_nodes = int(np.sum(plan.thrust_fraction < 0.999))
    arcs = [ConvexArc("coast", 0.0, lead_s)] if sequence_of(seq).coast_first else []
    arcs.append(ConvexArc("burn", lead_s, plan.burn_time_s))
    arcs.append(ConvexArc("coast", plan.cutoff_s, t_ei_s - plan.burn_time_s))
    plan.arcs = arcs
    # primer vector from the duals of the velocity rows: u_j enters rows j-1 and j (trapezoid)
    if prob is not None and prob.duals is not None:
        lam = prob.duals
        p = np.zeros((n, 3))
        p[1:] += lam
        p[:-1] += lam
        pn = np.linalg.norm(p, axis=1)
        sign = 1.0 if float(np.sum(p * ref.u)) >= 0 else -1.0
        p = sign * p
        plan.primer_eci = p / np.where(pn > 0, pn, 1.0)[:, None]
        plan.primer_norm = pn / pn[0] if pn[0] > 0 else pn
        plan.primer_alignment_min = float(np.min(np.sum(plan.primer_eci * plan.direction_eci, axis=1)))
    if not status:
        lim = cfg.limits
        if not (lim.burn_time_min_s <= plan.burn_time_s <= lim.burn_time_max_s):
            plan.converged, plan.reason = False, (
                f"the convex {seq} plan's burn of {plan.burn_time_s:.1f} s is outside the burn-time limits "
                f"[{lim.burn_time_min_s:g}, {lim.burn_time_max_s:g}] s ({stats['socp']} SOCP solves, "
                f"{time.perf_counter() - t_start:.2f} s)")
    return plan


def solve_convex(t_s, r_m, v_mps, mass_kg, config: GuidanceConfig, target_unit=None, sequence="BC",
                 warm: ConvexPlan | None = None, budget_s: float = 30.0, coast_s: float | None = None,
                 coast_bounds_s: tuple | None = None, gravity_form: str = "jacobian",
                 max_socp_solves: int = MAX_SOCP_SOLVES) -> ConvexPlan:
    """Convex (SOCP) deorbit plan from the ECI state (r_m, v_mps, mass_kg) at t_s.

    sequence 'BC': ignition at t_s, one burn, coast to EI. 'CBC': a leading coast first, of
    coast_s if given, else found by a bounded Brent search on the propellant over
    coast_bounds_s (default: warm's coast ± a quarter orbit, or one orbit from t_s after a
    coarse 8-point scan). target_unit is the targeted point 1_HAC (needed by the sets that
    use the site). warm: an earlier ConvexPlan (a later guidance cycle resamples its thrust
    history at the same absolute times). gravity_form 'jacobian' linearises the Kepler term
    about the previous iterate, 'pinson' keeps only its dominant −μ/|r̄|³ (Pinson Option 5).
    Never raises for a plan that fails: the ConvexPlan says why (converged False).

    Budget: max_socp_solves SOCPs decide (the same request stops at the same point on any
    machine); budget_s is the wall-clock watchdog, checked between the SOCPs, inside each
    (Clarabel's time_limit is the time left) and in the cold start's scan. Either running out
    is a failed plan whose reason starts "budget exceeded" (which limit, the SOCP solves, the
    last SOCP status, the time), never a partial answer. No library warning is printed: the
    statuses carry what they say.
    """
    t_start = time.perf_counter()
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        return _solve_convex(t_start, t_s, r_m, v_mps, mass_kg, config, target_unit, sequence, warm, budget_s,
                             coast_s, coast_bounds_s, gravity_form, int(max_socp_solves))


def _solve_convex(t_start, t_s, r_m, v_mps, mass_kg, config, target_unit, sequence, warm, budget_s, coast_s,
                  coast_bounds_s, gravity_form, max_socp):
    deadline = t_start + budget_s
    if sequence not in SEQUENCES or not SEQUENCES[sequence].convex:
        raise PlanError(f"the convex method plans {' and '.join(n for n, s in SEQUENCES.items() if s.convex)}, "
                        f"not {sequence!r}")
    coast_first = SEQUENCES[sequence].coast_first
    r, v = require_state(r_m, v_mps, mass_kg, config)
    if config.gravity == "j2" and warm is None:
        # J2 is a perturbation: start from the Keplerian plan (a cold J2 start can settle on
        # another, far costlier local optimum)
        from dataclasses import replace
        kep = _solve_convex(t_start, t_s, r, v, mass_kg, replace(config, gravity="kepler"), target_unit, sequence,
                            None, budget_s, coast_s, coast_bounds_s, gravity_form, max_socp)
        if kep.reason.startswith("budget exceeded"):
            return kep                  # one budget for both solves
        if kep.converged:
            warm = kep
            if coast_first and coast_s is None:
                coast_s = kep.ignition_s
        max_socp -= kep.socp_solves
    ctx = _Context(config, float(mass_kg), target_unit, gravity_form)
    ctx.deadline = deadline
    sc = ctx.sc
    r0, v0 = r / sc.length_m, v / sc.velocity_mps
    stats = {"iterations": 0, "socp": 0, "max_socp": max_socp, "status": ""}
    try:
        if not coast_first or coast_s is not None:
            lead = float(coast_s) if coast_first and coast_s is not None else 0.0
            rc, vc = coast(r0, v0, lead / sc.time_s, ctx.j2, sc)
            mode = "time" if (warm is not None and not coast_first and warm.t0_s + warm.ignition_s <= t_s + 1e-6
                              and t_s < warm.t0_s + warm.cutoff_s) else "rotate"
            status, ref, prob, hist = _solve_bc(ctx, t_s + lead, rc, vc, warm, deadline, stats, mode)
            return _finish(ctx, t_s, lead, sequence, status, ref, prob, hist, stats, t_start)
        return _solve_cbc(ctx, t_s, r0, v0, warm, deadline, stats, t_start, coast_bounds_s)
    except _Budget as exc:
        last = stats["status"].replace("_", " ") if stats["status"] else "none solved"
        limit = (f"its {budget_s:.3g}-s wall-clock budget (watchdog)" if exc.kind == "watchdog" else
                 f"its budget of {max_socp} SOCP solves")
        plan = ConvexPlan(False, f"budget exceeded: the convex {sequence} solve stopped at {limit} after "
                          f"{stats['socp']} SOCP solves, {stats['iterations']} accepted iterations (last SOCP "
                          f"status: {last}; {time.perf_counter() - t_start:.2f} s)",
                          sequence, config.targets.name, t_s)
        plan.iterations, plan.socp_solves = stats["iterations"], stats["socp"]
        plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
        return plan


def _solve_cbc(ctx, t_s, r0, v0, warm, deadline, stats, t_start, bounds):
    sc = ctx.sc
    period = 2 * math.pi / math.sqrt((2.0 / np.linalg.norm(r0) - v0 @ v0) ** 3)     # nondim
    if bounds is None:
        if warm is not None and sequence_of(warm.sequence).coast_first and warm.times_s is not None:
            c0 = warm.t0_s + warm.ignition_s - t_s
            bounds = (max(0.0, c0 - 0.25 * period * sc.time_s), c0 + 0.25 * period * sc.time_s)
        else:
            bounds = (0.0, period * sc.time_s)
    lo, hi = bounds
    cache = {}
    ref_plan = [warm]

    def run(c_s):
        key = round(c_s, 6)
        if key in cache:
            return cache[key]
        rc, vc = coast(r0, v0, c_s / sc.time_s, ctx.j2, sc)
        status, ref, prob, hist = _solve_bc(ctx, t_s + c_s, rc, vc, ref_plan[0], deadline, stats, "rotate")
        plan = _finish(ctx, t_s, c_s, "CBC", status, ref, prob, hist, stats, t_start)
        cache[key] = plan
        if plan.converged:
            ref_plan[0] = plan
        return plan

    tol_m = ctx.config.limits.crossrange_tol_m

    def cost(c_s):
        # propellant, plus a penalty that leads the search back to where the EI crossrange is
        # within the tolerance (the outer loop's acceptance rule, docs/conventions.md)
        p = run(c_s)
        if not p.converged:
            return 1e12
        xr = p.ei["crossrange_km"] * 1e3
        return p.propellant_kg + (1e3 + 1e-2 * (xr - tol_m) if np.isfinite(xr) and xr > tol_m else 0.0)

    if warm is None:
        grid = np.linspace(lo, hi, 9)[:-1] if hi - lo >= 0.99 * period * sc.time_s else np.linspace(lo, hi, 8)
        vals = [cost(c) for c in grid]
        k = int(np.argmin(vals))
        if vals[k] >= 1e12:
            best = run(grid[k])
            best.reason = best.reason or "no converged ignition time"
            best.converged = False
            return best
        step = grid[1] - grid[0]
        a, b = max(lo, grid[k] - step), min(hi if hi - lo < 0.99 * period * sc.time_s else hi, grid[k] + step)
        ref_plan[0] = run(grid[k])
    else:
        a, b = lo, hi
    res = minimize_scalar(cost, bounds=(a, b), method="bounded", options={"xatol": 0.5})
    cands = [p for p in cache.values() if p.converged and not (p.ei["crossrange_km"] * 1e3 > tol_m)]
    if not cands:
        plan = run(res.x)
        return plan
    best = min(cands, key=lambda p: p.propellant_kg)
    best.iterations, best.socp_solves = stats["iterations"], stats["socp"]
    best.solve_time_ms = (time.perf_counter() - t_start) * 1e3
    return best
