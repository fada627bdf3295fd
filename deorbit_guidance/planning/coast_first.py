"""A leading coast optimised by Newton on dBT/dc (the thesis's switching condition S(τ1) = 0
in a form that keeps the model's rotational symmetry), and a coarse scan over one orbit."""
from __future__ import annotations

import math

import numpy as np

from ..kepler import propagate
from ..sequences import sequence
from ..shooting import ShootingProblem
from ..shooting import solve as lm_solve
from ..solution import rotate_z

G_TOL = 1e-7              # |dBT/dc| below which the leading coast is optimal


def solve_coast_first(ctx, inner_seq, start, solve_direct, scan=False, quick=False, coast_steps=None,
                      warm_gradient=None):
    """Leading coast c that minimises the total burn time: Newton on g(c) = dBT/dc,
    with g exact from the implicit-function theorem at each inner solution and each
    inner solve started from the prediction z + Δc·dz/dc. Returns (z, reason, iterations, c)
    and leaves the last g in ctx.coast_gradient.

    `start` is the warm (c, z) or None; `solve_direct(ctx, seq, z0, quick)` solves the inner
    problem; `scan`: a cold solve looks over one orbit of coast first; `warm_gradient`: g at
    the warm start's solution, if known (an unchanged solution of an optimal coast is kept).

    (g plays the role of the switching condition S(τ1) = 0 of the thesis, but unlike S
    it inherits the exact rotational symmetry of the model: on circular orbits with
    fixed EI conditions every coast is optimal and g vanishes to round-off.)
    """
    sc = ctx.sc
    iters = 0
    c, z = (start if start is not None else (0.0, None))
    z, reason, it = solve_direct(ctx.coasted(c), inner_seq, z, quick)
    iters += it
    if z is None:
        return None, f"{inner_seq} after the coast did not converge: {reason}", iters, 0.0
    burns = np.array(sequence(inner_seq).burns)
    hc = 1.0 / sc.time_s
    if start is None and scan:
        c, z = scan_coast(ctx, inner_seq, c, z, burns)

    def grad(cc, zz):
        prob = ctx.coasted(cc).problem(inner_seq, zz)
        _, J = prob.jacobian(zz)
        # ∂F/∂c by complex step through the coast of the initial state
        rc, vc, _ = propagate(ctx.r, ctx.v, cc + 1e-30j, want_stm=False)
        pc = ShootingProblem(rc, vc, ctx.m0, ctx.eng, inner_seq, ctx.term, prob.n_seg)
        Fc = pc.residual(zz.astype(complex)).imag / 1e-30
        dz = np.linalg.solve(J, -Fc)
        return float(dz[-len(inner_seq):][burns].sum()), dz

    def resolve(cc, zp):
        nonlocal iters
        res = lm_solve(ctx.coasted(cc).problem(inner_seq, zp), zp, quick=True)
        iters += res.iterations
        return res.z if res.converged else None

    if start is not None and it == 0 and warm_gradient is not None and abs(warm_gradient) < G_TOL:
        ctx.coast_gradient = warm_gradient
        return z, "", iters, c          # unchanged solution of an optimal coast: still optimal
    g, dz = grad(c, z)
    ctx.coast_gradient = g
    # warm (1 Hz): one Newton step on the coast per cycle, the optimisation is amortised
    for _ in range(coast_steps if coast_steps is not None else (15 if start is None else 1)):
        if abs(g) < G_TOL:
            break
        zh = resolve(c + hc, z + hc * dz)
        if zh is None:
            break
        gh, _ = grad(c + hc, zh)
        gp = (gh - g) / hc
        step = -g / gp if gp > 0 else -math.copysign(60.0 / sc.time_s, g)
        step = float(np.clip(step, -600.0 / sc.time_s, 600.0 / sc.time_s))
        if c + step < 0:
            step = -c
            if step == 0:           # the optimum wants a negative coast: none
                break
        for _h in range(6):
            zn = resolve(c + step, z + step * dz)
            if zn is not None:
                break
            step *= 0.5
        else:
            break
        c, z = c + step, zn
        g, dz = grad(c, z)
        ctx.coast_gradient = g
        if abs(step) < 1e-4 / sc.time_s:
            break
    return z, "", iters, c


def scan_coast(ctx, inner_seq, c0, z0, burns, n=24):
    """Coarse global look over one orbit of leading coast (the burn-time landscape in
    c is multimodal with the range-dependent sets), each point warm-started from the
    previous solution rotated along the orbit; returns the best (c, z)."""
    n_hat = np.cross(ctx.r, ctx.v)
    n_hat /= np.linalg.norm(n_hat)
    a = 1.0 / (2.0 / np.linalg.norm(ctx.r) - ctx.v @ ctx.v)
    period = 2 * math.pi * a ** 1.5
    best = (float(z0[-len(inner_seq):][burns].sum()), c0, z0)
    zp, cp = z0, c0
    for k in range(1, n):
        c = c0 + k * period / n
        zw = rotate_z(zp, len(inner_seq), n_hat, (c - cp) * a ** -1.5)
        res = lm_solve(ctx.coasted(c).problem(inner_seq, zw), zw, quick=True)
        if not res.converged:
            continue
        zp, cp = res.z, c
        bt = float(res.z[-len(inner_seq):][burns].sum())
        if bt < best[0] - 1e-9:
            best = (bt, c, res.z)
    return best[1], best[2]
