"""The nondimensional problem of one solve: the state, engine and terminal conditions in
solver units, and the shooting problem for a sequence with its burn segments."""
from __future__ import annotations

import math

import numpy as np

from ..arcs import peak_turn_rate, segments_for
from ..config import GuidanceConfig
from ..kepler import propagate
from ..perturbed import j2_nondimensional
from ..sequences import sequence
from ..shooting import ArcCache, ShootingProblem
from ..solution import z_size
from ..units import Engine, Scales


def engine_for(config: GuidanceConfig, scales: Scales) -> Engine:
    """The vehicle's engine in solver units (with J2 on burns for J2-aware guidance)."""
    j2 = j2_nondimensional(scales.length_m) if config.gravity == "j2" else 0.0
    return Engine.from_vehicle(config.vehicle, scales, j2)


class Context:
    """Nondimensional problem data for one solve."""

    def __init__(self, r, v, m0, eng, term, sc, cheap=False, budget=None):
        self.r, self.v, self.m0, self.eng, self.term, self.sc = r, v, m0, eng, term, sc
        self.budget = budget               # the request's compute budget (budget.py), or None
        self.cheap = cheap                 # cold solves: short continuation, no fallbacks
        self.may_end_as_b = False          # a burn-first BC solve (not CBC's inner BC)
        self.solved_seq = None             # set when such a solve ended as B
        self.coast_gradient = None         # dBT/dc at the last leading-coast solution
        self.cache = ArcCache()            # the last real arc evaluation, shared by this solve's problems

    def coasted(self, c):
        if c <= 0:
            return self
        rc, vc, _ = propagate(self.r, self.v, c, want_stm=False)
        sub = Context(rc, vc, self.m0, self.eng, self.term, self.sc, self.cheap, self.budget)
        sub.cache = self.cache
        return sub

    def problem(self, seq, z_or_d):
        """The shooting problem with burn segments for z's durations and, when z is a
        full solution vector, the fastest turn of each burn's primer."""
        z = np.real(np.asarray(z_or_d))
        d = z[-len(seq):]
        full = z.size == z_size(len(seq))
        nseg = []
        for a, (di, burn) in enumerate(zip(d, sequence(seq).burns, strict=True)):
            if not burn:
                nseg.append(1)
                continue
            turn_dps = 0.0
            if full:
                o = 6 + 12 * (a - 1)
                r, lam = (self.r, z[:6]) if a == 0 else (z[o:o + 3], z[o + 6:o + 12])
                turn_dps = math.degrees(peak_turn_rate(r, lam[:3], lam[3:], di)) / self.sc.time_s
            nseg.append(segments_for(di * self.sc.time_s, turn_dps))
        return ShootingProblem(self.r, self.v, self.m0, self.eng, seq, self.term, nseg, self.cache, self.budget)


def burn_start_tangent(ctx, seq, z):
    """dz/dc: how the solution from (ctx.r, ctx.v) moves when the start slides along the
    Keplerian orbit (dr/dc = v, dv/dc = -r/|r|³), by the implicit-function theorem."""
    prob = ctx.problem(seq, z)
    _, J = prob.jacobian(z)
    h = 1e-30
    a = -ctx.r / np.linalg.norm(ctx.r) ** 3
    pc = ShootingProblem(ctx.r + 1j * h * ctx.v, ctx.v + 1j * h * a, ctx.m0, ctx.eng, seq, ctx.term, prob.n_seg)
    return np.linalg.solve(J, -pc.residual(z.astype(complex)).imag / h)
