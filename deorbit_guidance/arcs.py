"""Burn and coast arcs of the shooting problem (nondimensional, batched, complex-safe).

Burn arcs: linear ("Schuler") gravity g = -ω² r (thesis 3.4) with the closed-form costate
(3.15) and state (3.18)-(3.20, with x = (r; +V/ω), digest §20), the thrust integrals by
Boole's 5-point rule (3.21); J2 (Engine.j2) by the guidance's one J2 model,
`perturbed.j2_perturbation`. Long burns are split into equal segments, each with its own
ω taken at the predicted mid-segment radius, so 2,000 s burns stay accurate.
Coast arcs: exact Kepler state with the exact adjoint costate (conserves H0).
"""
from __future__ import annotations

import math

import numpy as np

from .arc_kernels import burn_arc_kernel, coast_arc_kernel
from .perturbed import j2_acceleration

_BOOLE = np.array([7.0, 32.0, 12.0, 32.0, 7.0]) / 90.0
_NODES = np.linspace(0.0, 1.0, 5)
BURN_SEGMENT_S = 40.0          # longest burn segment (dimensional), see docs/shooting.md
TURN_SEGMENT_DEG = 100.0       # most turn of the thrust direction in one segment, at its fastest
MAX_TURN_REFINE = 4            # at most this many times the segments of the length rule
MAX_SEGMENTS = 1024            # hard cap (a 10,000-s burn at the length rule uses 250): a trial
                               # duration far outside any plan must not stall the compiled kernel


def _norm(a):
    return np.sqrt((a * a).sum(-1))


def burn_segment(r, v, m, pr, pv, h, engine):
    """One linear-gravity burn segment of nondimensional length h.

    Returns (r, v, m, pr, pv, j) at its end, j = ∫ T|p_V|/m² dτ (mass-costate rate).
    """
    e = lambda a: np.asarray(a)[..., None]
    rn = _norm(r)
    rdot = (r * v).sum(-1) / rn
    rddot = ((v * v).sum(-1) - rdot * rdot) / rn - 1.0 / (rn * rn) \
        + engine.thrust / m * (pv * r).sum(-1) / (_norm(pv) * rn)
    rbar = rn + rdot * (0.5 * h) + rddot * (0.125 * h * h)      # predicted mid-segment radius
    w = rbar ** -1.5
    zeta = e(h) * _NODES                                      # (..., 5)
    cz, sz = np.cos(e(w) * zeta), np.sin(e(w) * zeta)
    pvz = cz[..., None] * pv[..., None, :] - (sz / e(w))[..., None] * pr[..., None, :]
    pvn = _norm(pvz)                                          # (..., 5)
    mz = e(m) - engine.q * zeta
    acc = engine.thrust / mz                                  # (..., 5)
    wts = e(h) * _BOOLE
    dirs = pvz / pvn[..., None]
    # inverse-square minus linear gravity on the Taylor-predicted path (first-order
    # perturbation correction: takes the segment error from O(h^3) to O(h^4))
    a0 = -r / e(rn ** 3) + engine.thrust / e(m) * pv / e(_norm(pv))
    zz = zeta[..., None]
    rz = r[..., None, :] + v[..., None, :] * zz + 0.5 * a0[..., None, :] * zz * zz
    rzn = _norm(rz)
    dg = rz * (w[..., None, None] ** 2 - (rzn ** -3)[..., None])
    if engine.j2:
        dg = dg + j2_acceleration(rz, engine.j2)
    fz = acc[..., None] * dirs + dg
    ic = np.sum((wts * cz)[..., None] * fz, axis=-2)
    is_ = np.sum((wts * sz)[..., None] * fz, axis=-2)
    j = np.sum(wts * engine.thrust * pvn / (mz * mz), axis=-1)
    c, s = np.cos(w * h), np.sin(w * h)
    c3, s3, w3 = e(c), e(s), e(w)
    r1 = c3 * r + s3 * v / w3 + (s3 * ic - c3 * is_) / w3
    v1 = -w3 * s3 * r + c3 * v + c3 * ic + s3 * is_
    pv1 = c3 * pv - s3 * pr / w3
    pr1 = w3 * s3 * pv + c3 * pr
    return r1, v1, m - engine.q * h, pr1, pv1, j


def _rows(vecs, scalars):
    """Batch inputs as contiguous rows of one dtype (complex if any is): (B, 3) and (B,)."""
    vecs = [np.asarray(x) for x in vecs]
    scalars = [np.asarray(x) for x in scalars]
    shape = np.broadcast_shapes(*(x.shape[:-1] for x in vecs), *(x.shape for x in scalars))
    dtype = np.result_type(*vecs, *scalars, float)
    n = math.prod(shape)

    def row(x, tail):
        out = np.empty(shape + tail, dtype)
        out[...] = x
        return out.reshape((n,) + tail)
    return shape, [row(x, (3,)) for x in vecs], [row(x, ()) for x in scalars]


def burn_arc(r, v, m, pr, pv, duration, n_seg, engine):
    """A burn of `duration` as n_seg equal burn_segments (batched); also returns ∫ ṗ_m.
    Runs the compiled arc_kernels.burn_arc_kernel."""
    shape, (r, v, pr, pv), (m, d) = _rows((r, v, pr, pv), (m, duration))
    out = burn_arc_kernel(r, v, m, pr, pv, d, int(n_seg), engine.thrust, engine.q, engine.j2)
    return tuple(x.reshape(shape + x.shape[1:]) for x in out)


def coast_arc(r, v, pr, pv, duration):
    """Exact two-body coast of the state and the adjoint costate (batched; the compiled
    arc_kernels.coast_arc_kernel, equal to kepler.propagate + kepler.adjoint_costate)."""
    shape, vecs, (d,) = _rows((r, v, pr, pv), (duration,))
    out = coast_arc_kernel(*vecs, d)
    return tuple(x.reshape(shape + (3,)) for x in out)


def segments_for(duration_s: float, peak_turn_dps: float = 0.0) -> int:
    """Number of burn segments for a burn of about duration_s seconds whose thrust
    direction turns at most peak_turn_dps (deg/s): segments of at most BURN_SEGMENT_S and,
    where the primer passes near zero mid-burn, short enough that the direction turns at
    most TURN_SEGMENT_DEG in one (up to MAX_TURN_REFINE times more segments)."""
    if not math.isfinite(duration_s):
        raise ValueError(f"burn duration is not finite ({duration_s!r})")
    n = max(2, min(int(np.ceil(duration_s / BURN_SEGMENT_S)), MAX_SEGMENTS))
    if not math.isfinite(peak_turn_dps):            # a primer through zero: the direction jumps
        return min(MAX_TURN_REFINE * n, MAX_SEGMENTS)
    if peak_turn_dps > 0.0:
        n = min(max(n, int(np.ceil(min(duration_s * peak_turn_dps / TURN_SEGMENT_DEG, MAX_SEGMENTS)))),
                MAX_TURN_REFINE * n, MAX_SEGMENTS)
    return n


def peak_turn_rate(r, pr, pv, duration, samples=256):
    """Fastest turn of the thrust direction (rad per unit time) over a burn of `duration`
    from (r, p_r, p_V), by the linear-gravity primer (3.15) with ω at the burn start."""
    w = float(np.sqrt((r * r).sum())) ** -1.5
    t = np.linspace(0.0, duration, samples)
    c, s = np.cos(w * t)[:, None], np.sin(w * t)[:, None]
    p = c * pv - s / w * pr
    dp = -w * s * pv - c * pr
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = _norm(np.cross(p, dp)) / (p * p).sum(-1)
    return float(np.max(np.where(np.isnan(rate), np.inf, rate)))
