"""The convex method as the indirect cold start's fallback (issue 19 item 3; design digest
§15.5.4 read the other way): when the indirect cold start of a single burn (BC) fails or
runs past its share of the budget, the planner (planning.solver, `guidance.cold_fallback:
convex`) asks this module for a shooting vector built from the convex plan.

The costate is not read from the SOCP duals (they are unreliable on the long burns with a
near-null primer, docs/convex.md): the convex burn is flown in the shooting problem's units,
the terminal costate λ_f = G ν (transversality, thesis 3.50-3.52) is carried back along the
coast by the Keplerian STM and along the burn by the exact adjoint ṗ_V = −p_R,
ṗ_R = −(∂g/∂r) p_V, and ν (with H(τ_f) = 0) is the least-squares fit of the primer p_V to the
flown thrust direction at every node; its scale makes S = 0 at the cut-off. Nondimensional
units of the shooting problem (planning.problem.Context) inside; SI across solve_convex.

Handed to the planner by the guidance (guidance.cold_fallback_for, planning.solver.cold_fallback),
so planning (layer 4) never imports this layer.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..kepler import propagate, time_to_radius
from ..sequences import sequence
from ..solution import pack_z
from .dynamics import gravity_gradient, propagate_burn
from .solver import ConvexPlan, solve_convex

FALLBACK_BUDGET_S = 60.0      # the convex solve's own wall-clock cap (less if the planner has less left)


def shooting_start(ctx, plan: ConvexPlan):
    """Shooting vector z (BC: λ0, the coast node, the burn and coast lengths) for the planner
    context `ctx` from the convex plan of the same state; None if its burn misses EI."""
    sc, eng = ctx.sc, ctx.eng
    tau = np.asarray(plan.times_s, float) / sc.time_s
    tb = float(tau[-1])
    m = ctx.m0 - eng.q * tau
    if tb <= 0 or m[-1] <= 0:
        return None
    d = np.asarray(plan.direction_eci, float)
    u = (eng.thrust / m)[:, None] * d
    r, v, _ = propagate_burn(ctx.r, ctx.v, tau, u, np.zeros_like(tau), 1.0, eng.j2)
    tc = time_to_radius(r[-1], v[-1], ctx.term.r_ei, descending=True)
    if not np.isfinite(tc) or tc <= 0:
        return None
    rf, vf, stm = propagate(r[-1], v[-1], float(tc))
    _, G = ctx.term.psi_grad(rf[None], vf[None])
    G0 = np.real(G[0])                                   # (6, k): λ_f = G0 ν
    lam = stm.T @ G0                                     # at the cut-off (λ(t0) = Φᵀ λ(t1))
    lam_end = lam.copy()
    n = len(tau)
    pv_nodes = np.empty((n, 3, G0.shape[1]))
    pv_nodes[-1] = lam[3:]
    gg = gravity_gradient(r)                             # (n, 3, 3), symmetric

    def rhs(x, Gm):                                      # d/dt (p_R, p_V) of the adjoint
        return np.vstack([-Gm @ x[3:], -x[:3]])

    for j in range(n - 1, 0, -1):                        # RK4 backwards, gradient linear in t
        h = tau[j - 1] - tau[j]
        Gmid = 0.5 * (gg[j] + gg[j - 1])
        k1 = rhs(lam, gg[j])
        k2 = rhs(lam + 0.5 * h * k1, Gmid)
        k3 = rhs(lam + 0.5 * h * k2, Gmid)
        k4 = rhs(lam + h * k3, gg[j - 1])
        lam = lam + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        pv_nodes[j - 1] = lam[3:]
    # ν in the subspace H(τ_f) = 0 (final coast: H = p_R·v − p_V·r/|r|³)
    hrow = vf @ G0[:3] - (rf / np.linalg.norm(rf) ** 3) @ G0[3:]
    B = np.linalg.svd(hrow[None, :])[2][1:].T            # (k, k−1)
    M = np.zeros((B.shape[1], B.shape[1]))
    for j in range(n):
        P = pv_nodes[j] @ B                              # (3, k−1)
        Q = P - np.outer(d[j], d[j] @ P)                 # the part of p_V across the thrust
        M += Q.T @ Q
    mu = np.linalg.eigh(M)[1][:, 0]
    nu = B @ mu
    if float(np.einsum("nik,k,ni->", pv_nodes, nu, d)) < 0:
        nu = -nu
    pv_end = lam_end[3:] @ nu
    scale = m[-1] * eng.q / (eng.thrust * np.linalg.norm(pv_end))     # S = 0 at the cut-off
    nu = nu * scale
    lam0 = lam @ nu
    node = (np.r_[r[-1], v[-1]], lam_end @ nu)
    return pack_z(lam0, [node], [tb, float(tc)])


def convex_start(config, target_unit, ctx, seq, budget=None):
    """The planner's cold-start fallback: (z0, note). z0 is None (note says why) when the
    sequence is not BC or the convex solve does not converge within its budget."""
    if not sequence(seq).cold_fallback:
        return None, f"the convex fallback starts BC only, not {seq}"
    sc = ctx.sc
    wall = FALLBACK_BUDGET_S if budget is None else min(FALLBACK_BUDGET_S, budget.remaining_s())
    if wall <= 1.0:
        return None, "no budget left for the convex fallback"
    t = time.perf_counter()
    # J2-aware guidance: the indirect cold start is Keplerian too (its J2 offsets come after)
    plan = solve_convex(0.0, ctx.r * sc.length_m, ctx.v * sc.velocity_mps, ctx.m0 * sc.mass_kg,
                        replace(config, gravity="kepler"), target_unit, "BC", budget_s=wall)
    if not plan.converged:
        return None, f"convex fallback: {plan.reason} ({time.perf_counter() - t:.1f} s)"
    z0 = shooting_start(ctx, plan)
    if z0 is None:
        return None, "convex fallback: its burn does not reach EI in the shooting model"
    return z0, ""


def cold_fallback_for(config):
    """The planner's cold-start fallback that config.cold_fallback names (None for 'none')."""
    return convex_start if config.cold_fallback == "convex" else None
