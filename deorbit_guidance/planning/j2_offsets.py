"""J2-aware terminal conditions by offset targets (the Shuttle's idea, digest §J2)."""
from __future__ import annotations

import numpy as np

from ..perturbed import coast_to_radius_j2
from ..sequences import sequence
from ..shooting import solve as lm_solve


def j2_offsets(ctx, seq, z, lead, max_iter=12, tol=1e-8):
    """J2-aware terminal conditions by the Shuttle's offset-target idea: the final coast
    is flown with J2 from the end of the last burn, its EI state's difference from the
    Keplerian one (radial/along/normal frame) shifts the terminal conditions, and the
    plan is re-solved from the warm solution until the offset stops changing. The burns
    carry J2 in their perturbation term (Engine.j2)."""
    inner_seq = sequence(seq).inner
    if not sequence(inner_seq).ends_with_coast:
        return z, 0
    sc, term = ctx.sc, ctx.term
    sub = ctx.coasted(lead)
    iters = 0
    prev = None                                     # Anderson(1) acceleration
    for _ in range(max_iter):
        prob = sub.problem(inner_seq, z)
        _, ends, _ = prob.arcs(z)
        rb, vb = np.real(ends[-2].r), np.real(ends[-2].v)
        rk, vk = np.real(ends[-1].r), np.real(ends[-1].v)
        hit = coast_to_radius_j2(rb * sc.length_m, vb * sc.velocity_mps, term.r_ei * sc.length_m,
                                 sc.mu_m3ps2, float(z[-1]) * sc.time_s)
        if hit is None:
            return None, iters
        t_hit, rj, vj = hit
        term.time_offset_s = t_hit - float(z[-1]) * sc.time_s
        fo = term.offset_between(rk, vk, rj / sc.length_m, vj / sc.velocity_mps)
        o = np.zeros(6) if term.state_offset is None else term.state_offset
        g = fo - o
        if np.max(np.abs(g)) < tol:
            return z, iters
        new = fo
        if prev is not None:
            dg = g - prev[1]
            if dg @ dg > 0:
                new = fo - (dg @ g) / (dg @ dg) * (fo - prev[2])
        prev = (o, g, fo)
        term.state_offset = new
        res = lm_solve(sub.problem(inner_seq, z), z)
        iters += res.iterations
        if not res.converged:
            return None, iters
        z = res.z
    return z, iters
