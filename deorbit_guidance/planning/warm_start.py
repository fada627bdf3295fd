"""Warm starts: a previous plan carried to a later state (the 1 Hz re-solve) or moved along
its orbit (the outer loop's search), and the part of a plan still ahead."""
from __future__ import annotations

import math

import numpy as np

from ..arcs import coast_arc
from ..sequences import from_kinds, sequence
from ..solution import Plan, SolvedProblem, pack_z, rotate_z, unpack_z


def remaining_sequence(plan: Plan, t_s: float) -> str:
    """The part of the plan's sequence still ahead at t_s ('' once the last burn is over)."""
    return from_kinds((a.kind for a in plan.arcs if plan.t0_s + a.start_s + a.duration_s > t_s + 1e-9),
                      need_burn=True)

def translate(warm: Plan, t_s, seq, direct=False):
    """Warm start for `seq` at t_s from a previous plan: (lead coast, z) or None.

    Node states and costates are at absolute times, so they carry over; only the arc in
    progress is shortened (and its costate advanced to t_s). `direct`: a leading coast is
    an arc of the shooting problem (Solver.solve between_burns), not a separate lead.
    """
    inner = warm._inner
    if inner is None or not warm.converged:
        return None
    sc = inner.scales
    e = (t_s - inner.t0_s) / sc.time_s
    iseq, z = inner.seq, inner.z
    N = len(iseq)
    coast_first, inner_seq = sequence(seq).coast_first, sequence(seq).inner
    if e <= 1e-12:
        if coast_first and not direct and inner_seq == iseq:
            return max(-e, 0.0), z.copy()
        return (0.0, z.copy()) if e > -1e-12 and seq == iseq else None
    p0, nodes, d = unpack_z(z, N)
    cum = np.concatenate([[0.0], np.cumsum(d)])
    k = int(np.searchsorted(cum, e, side="right") - 1)
    if k >= N:
        return None
    into = e - cum[k]
    lam_k = p0 if k == 0 else nodes[k - 1][1]
    x_k = np.r_[inner.r0, inner.v0] if k == 0 else nodes[k - 1][0]
    if direct:
        if seq != iseq[k:] or sequence(iseq).is_burn(k):
            return None
        _, _, pr, pv = coast_arc(x_k[:3], x_k[3:], lam_k[:3], lam_k[3:], into)
        dd = d[k:].copy()
        dd[0] -= into
        return 0.0, pack_z(np.r_[pr, pv], nodes[k:], dd)
    if not sequence(iseq).is_burn(k):
        # inside a coast: a coast-first problem whose inner part starts at arc k+1
        if not coast_first or k + 1 >= N or inner_seq != iseq[k + 1:]:
            return None
        return d[k] - into, pack_z(nodes[k][1], nodes[k + 1:], d[k + 1:])
    if coast_first or seq != iseq[k:]:
        return None
    # advance the burn costate by `into` with the closed-form solution (3.15)
    w = np.linalg.norm(x_k[:3]) ** -1.5
    c, s_ = math.cos(w * into), math.sin(w * into)
    pr, pv = lam_k[:3], lam_k[3:]
    dd = d[k:].copy()
    dd[0] -= into
    return 0.0, pack_z(np.r_[w * s_ * pv + c * pr, c * pv - s_ * pr / w], nodes[k:], dd)

def shifted(plan: Plan, dt_s: float):
    """The plan moved dt_s later along its orbit: every vector rotated about the orbit
    normal by the mean motion times dt_s. Exact for a circular orbit in a central field,
    a good warm start otherwise (used by the crossrange search)."""
    inner = plan._inner
    if inner is None:
        return None
    n = np.cross(inner.r0, inner.v0)
    n /= np.linalg.norm(n)
    a = 1.0 / (2.0 / np.linalg.norm(inner.r0) - inner.v0 @ inner.v0)
    th = dt_s / inner.scales.time_s * a ** -1.5
    z = rotate_z(inner.z, len(inner.seq), n, th)
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    R = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K
    new = Plan(True, "", plan.sequence, plan.targets, plan.t0_s + dt_s, arcs=plan.arcs)
    # (dBT/dc is invariant under the rotation on a circle, so the coast gradient carries over)
    new._inner = SolvedProblem(inner.seq, z, inner.lead, R @ inner.r0, R @ inner.v0, inner.m0, inner.scales,
                               inner.n_seg, inner.t0_s + dt_s, inner.eng, coast_gradient=inner.coast_gradient,
                               range_pin_rad=inner.range_pin_rad, final_coast_pin=inner.final_coast_pin)
    return new
