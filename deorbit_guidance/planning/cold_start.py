"""Cold solves: the reduced guess and costate fit (guess.py), then the EI-speed continuation
from the speed the guess reaches to the target (docs/shooting.md, cold start)."""
from __future__ import annotations

import numpy as np

from .. import guess
from ..sequences import sequence
from ..shooting import solve as lm_solve
from .continuation import continue_path

KINK_BLEND_RAD = 0.05         # kinks of the targeting functions blended on a stopped continuation
CHEAP_JACOBIANS = 45          # a cheap cold solve's shooting from the guess: at most this many Jacobians
                              # (those that converge need far fewer than the 60-90 a failing one runs
                              # to: a development read of four J2-aware first plans, not a repo command)


def solve_cold(ctx, seq):
    """Cold solve from the reduced guess. Above the transfer-orbit apogee limit the
    guess meets only the flight-path angle; the solve then starts at the EI speed it
    reaches and is continued (pseudo-arclength) to the target speed. Near the limit,
    where the full reduced solution sits at a fork, the continuation is the fallback."""
    z, iters, reason = solve_cold_once(ctx, seq, False)
    for pitch in (sequence(seq).cold_pitches if not ctx.cheap else ()):
        if z is not None:
            break
        z, it2, _ = solve_cold_once(ctx, seq, True, pitch)
        iters += it2
    return z, iters, ("" if z is not None else reason)


def solve_cold_once(ctx, seq, fpa_only, pitch=0.0):
    traj = guess.reduced_plan(ctx.r, ctx.v, ctx.m0, ctx.eng, seq, ctx.term, fpa_only=fpa_only, pitch=pitch,
                                budget=ctx.budget)
    if traj is None:
        return None, 0, "no initial trajectory meets the EI conditions"
    _, out = traj
    lams = guess.fit_costate(out, seq, ctx.eng, ctx.term)
    nodes = [(np.r_[out["nodes"][a][0], out["nodes"][a][1]], lams[a]) for a in range(1, len(seq))]
    prob = ctx.problem(seq, np.asarray(out["durations"]))
    z0 = prob.pack(lams[0], nodes, out["durations"])
    term = ctx.term
    delta = term.offset_for(*out["end"][:2])
    if abs(delta) < 1e-9:
        delta = 0.0
    term.speed_offset = delta
    res = lm_solve(prob, z0, max_jacobians=CHEAP_JACOBIANS if ctx.cheap else None)
    iters = res.iterations
    if not res.converged:
        term.speed_offset = 0.0
        return None, iters, f"shooting did not converge ({res.reason}, |F| = {res.residual_norm:.1e})"
    z = res.z
    if delta != 0.0:
        z, ended = continue_speed(ctx, seq, z, delta)
        if z is not None and ended != seq:       # went on as its cold end (BC as B)
            ctx.solved_seq = ended
        seq = ended
    term.speed_offset = 0.0
    if z is None:
        return None, iters, "the EI-speed continuation did not reach the target speed"
    res = lm_solve(ctx.problem(seq, z), z)                # segments for the final lengths
    iters += res.iterations
    if not res.converged:
        return None, iters, f"shooting did not converge ({res.reason})"
    return res.z, iters, ""


def continue_speed(ctx, seq, z, delta):
    """Continue a solution at EI speed target + delta to the target: (z, seq) or (None, seq).

    Two events can stop the path of BC (costly solves only): a kink of the targeting
    functions, where the transversality conditions jump (the path is then followed with
    the kinks blended, KINK_BLEND_RAD, and the blend removed at the end), and the final
    coast shrinking to zero, past which no BC exists: the path goes on as B (burn to EI;
    the plan is BC's zero-coast bound, as `degenerate_final_coast` for BCBC)."""
    term = ctx.term

    def set_param(_prob, d):
        term.speed_offset = d
    z1 = continue_path(lambda zz: ctx.problem(seq, zz), set_param, z, delta, 0.0,
                       max_steps=25 if ctx.cheap else 150, restarts=0 if ctx.cheap else 2)
    end = sequence(seq).cold_end
    if z1 is not None or ctx.cheap or end is None or term.kink_blend_rad != 0.0:
        return z1, seq
    term.kink_blend_rad = KINK_BLEND_RAD
    try:
        last = {}
        z1 = continue_path(lambda zz: ctx.problem(seq, zz), set_param, z, delta, 0.0, last=last)
        if z1 is None and ctx.may_end_as_b and last and last["z"][-1] * ctx.sc.time_s < 1.0:
            seq = end
            zb = np.r_[last["z"][:6], last["z"][-2]]
            z1 = continue_path(lambda zz: ctx.problem(seq, zz), set_param, zb, last["p"], 0.0)
    finally:
        term.kink_blend_rad = 0.0
    if z1 is None:
        return None, seq
    term.speed_offset = 0.0
    res = lm_solve(ctx.problem(seq, z1), z1)
    if res.converged:                 # the final Θ lies outside the blend
        return res.z, seq

    def set_blend(_prob, w):          # else remove the blend by continuation
        term.kink_blend_rad = w
    z1 = continue_path(lambda zz: ctx.problem(seq, zz), set_blend, z1, KINK_BLEND_RAD, 0.0)
    term.kink_blend_rad = 0.0
    return z1, seq
