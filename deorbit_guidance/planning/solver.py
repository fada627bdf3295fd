"""Solver: one burn sequence from a state in SI, cold or warm-started from a Plan.

CBC is solved as BC from the end of the initial coast, with the coast length found by
Newton on dBT/dc (coast_first.py): on circular orbits with fixed EI conditions the optimum
is a whole family in the coast length and S(τ1) is then redundant (docs/shooting.md), which
a simultaneous Newton cannot handle well. Public inputs and outputs are SI/ECI; the shooting
problem inside is nondimensional.
"""
from __future__ import annotations

import math
import time
from contextlib import contextmanager
from contextvars import ContextVar

import numpy as np

from ..budget import Budget, BudgetExceeded, watch_only
from ..config import GuidanceConfig
from ..errors import PlanError
from ..interfaces import FRAME_ID, check_state
from ..kepler import propagate
from ..sequences import sequence
from ..shooting import ShootingProblem
from ..shooting import solve as lm_solve
from ..solution import (
    Arc,
    Plan,
    SolvedProblem,
    assess_usability,
    ei_conditions,
    pack_z,
    target_is_ahead,
    unpack_z,
)
from ..targets import TerminalConditions
from ..units import Scales
from .coast_first import solve_coast_first
from .cold_start import solve_cold
from .continuation import continue_path
from .j2_offsets import j2_offsets
from .problem import Context, burn_start_tangent, engine_for
from .validity import min_radius_before_ei, plan_validity
from .warm_start import translate

LAST_BURN_RETARGET_S = 60.0   # a shorter last burn is not re-targeted when Newton fails
COLD_START_ITERATIONS = 400   # with guidance.cold_fallback: a costly cold start stopped after this
COLD_FALLBACK_SHARE = 0.5     # many iterations, or this share of the request's remaining ones
                              # (the rest is the fallback's): counts, so the choice is the same anywhere
PIN_NEWTON_RAD = 2e-3         # pin_range: Newton at the pinned Θ_EI directly when this near it
# the cold-start fallback of guidance.cold_fallback, fn(config, target_unit, ctx, seq, budget)
# -> (z0 | None, note): handed in by the caller (the convex one lives in a higher layer)
_COLD_FALLBACK: ContextVar = ContextVar("cold_fallback", default=None)


@contextmanager
def cold_fallback(fn):
    """Every Solver made inside uses `fn` as its cold-start fallback (None: none). The
    guidance enters it around its cycles (guidance.cold_fallback_for gives the function), so
    the outer loop's solvers get it without each call passing it on."""
    token = _COLD_FALLBACK.set(fn)
    try:
        yield
    finally:
        _COLD_FALLBACK.reset(token)


class Solver:
    """Solves a burn sequence from states in SI, cold or warm-started from a Plan."""

    def __init__(self, config: GuidanceConfig, sequence: str, target_unit, scan_coast: bool = False,
                 budget: Budget | None = None, fallback=None):
        self.config = config
        self.budget = budget                # shared by every solve of an outer-loop search
        self.sequence = sequence
        self.scan_coast = scan_coast        # cold CBC: look over one orbit of leading coast
        self.target_unit = None if target_unit is None else np.asarray(target_unit, float)
        self.cold_fallback = None
        if config.cold_fallback != "none":
            self.cold_fallback = fallback or _COLD_FALLBACK.get()
            if self.cold_fallback is None:
                raise PlanError(f"guidance.cold_fallback {config.cold_fallback!r} needs its fallback handed in: "
                                "make the guidance with make_guidance(config), or plan inside "
                                "planning.cold_fallback(guidance.cold_fallback_for(config))")

    def solve(self, t_s, r_m, v_mps, mass_kg, warm: Plan | None = None, sequence: str | None = None,
              quick: bool = False, coast_steps: int | None = None, cheap: bool = False,
              between_burns: bool = False, budget: Budget | None = None, range_pin_rad="warm",
              final_coast_s="warm") -> Plan:
        """Plan `sequence` (default: the solver's) from the state at t_s. `quick`: only
        Newton from the warm start (no fallback solvers, no cold start). `coast_steps`:
        Newton steps on a leading coast (default 15 cold, 1 warm: amortised at 1 Hz).
        `cheap`: a cold solve with a short continuation and no fallbacks (for searches).
        `between_burns`: the leading coast follows a burn, so it is a shooting arc ended
        by the switching condition S = 0 (Appendix C) rather than the outer coast search;
        this keeps the next burn's timing free to absorb disturbances.
        `budget`: the compute budget (default: the solver's, else a fresh one from the
        limits, first-plan sized for a cold solve); when it runs out the plan comes back
        not converged with reason "budget exceeded: ...". A state check_state rejects is
        returned as a not-converged plan at once, before any solve.
        `range_pin_rad`: hold the EI range angle there (None: free; default: as the warm
        start, else free). `final_coast_s`: hold the final coast at this duration, the last
        cutoff then set by it instead of its switching condition (the minimum final coast
        when active, Solver.hold_final_coast; None: free; default: as the warm start)."""
        t_start = time.perf_counter()
        cfg = self.config
        seq = sequence or self.sequence
        if budget is None:
            budget = self.budget
        if budget is None:
            budget = cfg.first_plan_budget() if warm is None else cfg.resolve_budget()
        bad = check_state(FRAME_ID, r_m, v_mps, mass_kg, cfg)
        if bad is not None:
            plan = Plan(False, bad, seq, cfg.targets.name, float(t_s), target_unit=self.target_unit)
            plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
            return plan
        try:
            budget.check()
            return self._solve(t_start, t_s, r_m, v_mps, mass_kg, warm, seq, quick, coast_steps, cheap,
                               between_burns, budget, range_pin_rad, final_coast_s)
        except BudgetExceeded as exc:
            plan = Plan(False, str(exc), seq, cfg.targets.name, t_s, target_unit=self.target_unit, mass_kg=mass_kg,
                        watchdog=budget.watchdog_fired)
            plan.iterations = budget.iterations
            plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
            return plan

    def _solve(self, t_start, t_s, r_m, v_mps, mass_kg, warm, seq, quick, coast_steps, cheap, between_burns,
               budget, range_pin_rad, final_coast_s="warm") -> Plan:
        cfg = self.config
        sc = Scales(cfg.profile.mu_m3ps2, cfg.vehicle.mass_kg, cfg.profile.r_ref_m)
        ctx = Context(np.asarray(r_m, float) / sc.length_m, np.asarray(v_mps, float) / sc.velocity_mps,
                       mass_kg / sc.mass_kg, engine_for(cfg, sc),
                       TerminalConditions(cfg.targets, sc.velocity_mps, self.target_unit, sc.length_m), sc,
                       budget=budget)
        ctx.cheap = cheap
        entry = sequence(seq)
        ctx.may_end_as_b = entry.cold_end is not None
        direct = between_burns and entry.coast_first
        start = translate(warm, t_s, seq, direct) if warm is not None else None
        warm_inner = None if warm is None else warm._inner
        if range_pin_rad == "warm":
            range_pin_rad = None if warm_inner is None else warm_inner.range_pin_rad
        ctx.term.range_pin = range_pin_rad
        if final_coast_s == "warm":
            ctx.term.final_coast_pin = None if warm_inner is None else warm_inner.final_coast_pin
        else:
            ctx.term.final_coast_pin = None if final_coast_s is None else float(final_coast_s) / sc.time_s
        if cfg.gravity == "j2" and warm_inner is not None and warm_inner.j2_offset is not None:
            ctx.term.state_offset = warm_inner.j2_offset.copy()
            ctx.term.time_offset_s = warm_inner.j2_time_offset_s
        try:
            with np.errstate(all="ignore"):          # trial points may overflow; judged by |F|
                if quick and start is None:
                    z, reason, iters, lead = None, "no warm start", 0, 0.0
                elif entry.coast_first and not direct:
                    z, reason, iters, lead = solve_coast_first(
                        ctx, entry.inner, start, self._solve_direct, scan=self.scan_coast, quick=quick,
                        coast_steps=coast_steps,
                        warm_gradient=None if warm_inner is None else warm_inner.coast_gradient)
                else:
                    # near its cutoff the last burn can no longer steer all the terminal
                    # conditions (pitch and duration act alike, the costate grows without
                    # bound and Newton fails): a short one keeps the last plan, made while its
                    # ignition time was still free, instead of the costly fallbacks
                    short_last = (start is not None and entry.starts_with_burn and entry.n_burns == 1
                                  and start[1][-len(seq)] * sc.time_s < LAST_BURN_RETARGET_S)
                    z, reason, iters = self._solve_direct(ctx, seq, None if start is None else start[1],
                                                          quick or short_last)
                    if z is None and short_last:
                        reason = f"last burn too short to re-target ({reason})"
                    lead = 0.0
        except (ArithmeticError, np.linalg.LinAlgError, ValueError) as exc:
            z, reason, iters, lead = None, f"numerical failure: {exc}", 0, 0.0
        fresh = start is None or ctx.term.state_offset is None       # no offset to start from
        if z is not None and cfg.gravity == "j2" and (start is None or entry.starts_with_burn):
            # (during a leading coast the offset of the last plan is held; it is updated
            # from the first burn on, when the final coast it describes is near; a plan warm
            # from a Keplerian one gets its whole offset, outer_loop.j2_aware)
            with np.errstate(all="ignore"):      # its re-solves' trial points, as above
                z, it2 = j2_offsets(ctx, seq, z, lead, max_iter=12 if fresh else 3)
            iters += it2
            if z is None:
                reason = "J2 offset iteration did not converge"
        note = ""
        if z is not None and ctx.solved_seq not in (None, seq):
            # BC ended as B: no BC with a positive final coast; later solves continue as B
            seq = self.sequence = ctx.solved_seq
            note = "BC has no solution with a positive final coast here: its zero-coast bound, B (burn to EI)"
        plan = Plan(False, reason, seq, cfg.targets.name, t_s, target_unit=self.target_unit, mass_kg=mass_kg,
                    note=note)
        plan.iterations = iters
        if z is not None:
            self._finish(plan, ctx, z, lead, seq, direct)
            solved = plan.solved
            solved.j2_offset = None if ctx.term.state_offset is None else ctx.term.state_offset.copy()
            solved.j2_time_offset_s = ctx.term.time_offset_s
            solved.coast_gradient = ctx.coast_gradient
            solved.range_pin_rad = ctx.term.range_pin
            solved.final_coast_pin = ctx.term.final_coast_pin
        plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
        return plan

    def march(self, prev: Plan, t_s: float, max_halvings: int = 3):
        """Warm start for burning at t_s instead of at the start of `prev`'s first burn:
        continuation of prev's solution in the burn-start time along the orbit, with the
        tangent dz/dc from the implicit-function theorem and step halving. Exact to
        first order for any orbit (the rotation of `shifted` is exact only on circles)."""
        inner = prev._inner
        if inner is None or not prev.converged:
            return None
        sc, seq = inner.scales, inner.seq
        term = TerminalConditions(self.config.targets, sc.velocity_mps, self.target_unit, sc.length_m)
        if self.config.gravity == "j2" and inner.j2_offset is not None:
            term.state_offset = inner.j2_offset.copy()
        term.range_pin = inner.range_pin_rad
        term.final_coast_pin = inner.final_coast_pin
        r, v, z = inner.r0, inner.v0, inner.z
        left = (t_s - inner.t0_s) / sc.time_s
        step, halvings = abs(left), 0
        with np.errstate(all="ignore"):
            while abs(left) > 1e-12:
                step = math.copysign(min(abs(step), abs(left)), left)
                ctx = Context(r, v, inner.m0, inner.eng, term, sc, budget=self.budget)
                try:
                    zp = z + step * burn_start_tangent(ctx, seq, z)
                    rn, vn, _ = propagate(r, v, step, want_stm=False)
                    res = lm_solve(Context(rn, vn, inner.m0, inner.eng, term, sc, budget=self.budget)
                                   .problem(seq, zp), zp, quick=True)
                except (FloatingPointError, np.linalg.LinAlgError, ValueError):
                    res = None
                if res is not None and res.converged:
                    r, v, z, left = rn, vn, res.z, left - step
                    step *= 1.5
                else:
                    halvings += 1
                    if halvings > max_halvings:
                        return None
                    step *= 0.5
        new = Plan(True, "", prev.sequence, prev.targets, t_s, arcs=prev.arcs)
        new._inner = SolvedProblem(seq, z, 0.0, r, v, inner.m0, sc, inner.n_seg, t_s, inner.eng, inner.j2_offset,
                                   inner.j2_time_offset_s, range_pin_rad=inner.range_pin_rad,
                                   final_coast_pin=inner.final_coast_pin)
        return new

    def pin_range(self, plan: Plan, theta_rad: float, r_m, v_mps, max_steps: int = 60) -> Plan:
        """The plan re-solved with its EI range angle held at theta_rad (the active bound of
        the EI range window): pseudo-arclength continuation of its solved problem in the
        pinned value from the plan's own Θ_EI (where the pinned system is solved by the
        plan: λ_f ∈ range(G) for the smaller set too), then a re-solve from the plan's state
        (r_m, v_mps at plan.t0_s) with its leading coast kept."""
        inner = plan._inner
        if inner is None or not plan.converged or plan.ei is None or self.target_unit is None:
            return Plan(False, "no converged plan to pin", plan.sequence, plan.targets, plan.t0_s)
        sc, seq = inner.scales, inner.seq
        term = TerminalConditions(self.config.targets, sc.velocity_mps, self.target_unit, sc.length_m)
        if inner.j2_offset is not None:
            term.state_offset = inner.j2_offset.copy()
            term.time_offset_s = inner.j2_time_offset_s
        theta0 = float(plan.ei.range_angle_rad)
        term.range_pin = theta0
        term.final_coast_pin = inner.final_coast_pin
        ctx = Context(inner.r0, inner.v0, inner.m0, inner.eng, term, sc,
                      budget=watch_only(self.budget))    # watchdog only: not counted

        def set_pin(_prob, th):
            term.range_pin = th

        with np.errstate(all="ignore"):
            z = None
            if abs(theta_rad - theta0) <= PIN_NEWTON_RAD:
                # a short way (the search's plans are slid to the bound first): Newton at the
                # pinned value directly, the continuation only when that fails
                term.range_pin = float(theta_rad)
                try:
                    res = lm_solve(ctx.problem(seq, inner.z), inner.z, quick=True)
                    z = res.z if res.converged else None
                except (FloatingPointError, np.linalg.LinAlgError, ValueError):
                    z = None
                term.range_pin = theta0
            if z is None:
                try:
                    z = continue_path(lambda zz: ctx.problem(seq, zz), set_pin, inner.z, theta0, float(theta_rad),
                                      max_steps=max_steps)
                except (FloatingPointError, np.linalg.LinAlgError, ValueError):
                    z = None
        if z is None:
            return Plan(False, f"EI range continuation to {theta_rad:.4f} rad failed", plan.sequence,
                        plan.targets, plan.t0_s)
        warm = Plan(True, "", plan.sequence, plan.targets, plan.t0_s, arcs=plan.arcs)
        warm._inner = SolvedProblem(seq, z, inner.lead, inner.r0, inner.v0, inner.m0, sc, inner.n_seg, inner.t0_s,
                                    inner.eng, inner.j2_offset, inner.j2_time_offset_s,
                                    range_pin_rad=float(theta_rad), final_coast_pin=inner.final_coast_pin)
        out = self.solve(plan.t0_s, r_m, v_mps, plan.mass_kg, warm=warm, quick=True, coast_steps=0)
        out.manual_coast_s = plan.manual_coast_s
        return out

    def hold_final_coast(self, plan: Plan, coast_s: float, max_steps: int = 60) -> Plan:
        """The burn-first plan with its final coast held at coast_s: continuation in the held
        coast from the plan's own (…C: its final coast, where its solution solves the held
        system; …B: a final coast of 0 appended, where the held system is the plan's own,
        shooting.residual), then a re-solve from the plan's state. The minimum final coast's
        constrained optimum at the plan's burn start. Plan not converged on failure."""
        inner = plan._inner
        seq = sequence(plan.sequence).with_final_coast
        if inner is None or not plan.converged or inner.lead > 0 or not sequence(inner.seq).starts_with_burn:
            return Plan(False, "no converged burn-first plan", seq, plan.targets, plan.t0_s)
        sc = inner.scales
        term = TerminalConditions(self.config.targets, sc.velocity_mps, self.target_unit, sc.length_m)
        if inner.j2_offset is not None:
            term.state_offset = inner.j2_offset.copy()
            term.time_offset_s = inner.j2_time_offset_s
        term.range_pin = inner.range_pin_rad
        ctx = Context(inner.r0, inner.v0, inner.m0, inner.eng, term, sc,
                      budget=watch_only(self.budget))    # watchdog only: not counted
        p0, nodes, d = unpack_z(inner.z, len(inner.seq))
        if sequence(inner.seq).ends_with_coast:
            z0, c0, n_seg = inner.z, float(d[-1]), list(inner.n_seg)
        else:
            end = ShootingProblem(inner.r0, inner.v0, inner.m0, inner.eng, inner.seq, term,
                                  inner.n_seg).arcs(inner.z)[1][-1]
            node = (np.real(np.r_[end.r, end.v]), np.real(np.r_[end.pr, end.pv]))
            z0, c0, n_seg = pack_z(p0, list(nodes) + [node], np.r_[d, 0.0]), 0.0, list(inner.n_seg) + [1]
        term.final_coast_pin = c0

        def set_hold(_prob, c):
            term.final_coast_pin = c

        reached: dict = {}

        with np.errstate(all="ignore"):
            try:
                z = continue_path(lambda zz: ctx.problem(seq, zz), set_hold, z0, c0, coast_s / sc.time_s,
                                  max_steps=max_steps, last=reached)
            except (FloatingPointError, np.linalg.LinAlgError, ValueError):
                z = None
        if z is None:
            at = f" (stopped at {reached['p'] * sc.time_s:.0f} s)" if "p" in reached else ""
            return Plan(False, f"final-coast continuation to {coast_s:.0f} s failed{at}", seq, plan.targets,
                        plan.t0_s)
        warm = Plan(True, "", seq, plan.targets, plan.t0_s, arcs=plan.arcs)
        warm._inner = SolvedProblem(seq, z, 0.0, inner.r0, inner.v0, inner.m0, sc, n_seg, inner.t0_s,
                                    inner.eng, inner.j2_offset, inner.j2_time_offset_s,
                                    range_pin_rad=inner.range_pin_rad, final_coast_pin=coast_s / sc.time_s)
        rs, vs = inner.r0 * sc.length_m, inner.v0 * sc.velocity_mps
        out = self.solve(plan.t0_s, rs, vs, plan.mass_kg, warm=warm, sequence=seq, quick=True)
        out.manual_coast_s = plan.manual_coast_s
        return out

    def end_switching(self, plan: Plan) -> float:
        """S/q at EI of a plan ending in a burn: T|p_V|/(m q) - 1 (p_m = 0 there). At or
        above 0 the engine should still be on at EI, so no final coast can be optimal."""
        inner = plan.solved
        sc = inner.scales
        term = TerminalConditions(self.config.targets, sc.velocity_mps, self.target_unit, sc.length_m)
        term.range_pin = inner.range_pin_rad
        term.final_coast_pin = inner.final_coast_pin
        prob = ShootingProblem(inner.r0, inner.v0, inner.m0, inner.eng, inner.seq, term, inner.n_seg)
        f = prob.arcs(inner.z)[1][-1]
        return float(inner.eng.thrust * np.linalg.norm(np.real(f.pv)) / (np.real(f.m) * inner.eng.q) - 1.0)

    def burn_time_slope(self, plan: Plan) -> float:
        """d(total burn time)/d(burn start) of a burn-first plan (s per s)."""
        inner = plan.solved
        sc = inner.scales
        term = TerminalConditions(self.config.targets, sc.velocity_mps, self.target_unit, sc.length_m)
        if inner.j2_offset is not None:
            term.state_offset = inner.j2_offset.copy()
        term.range_pin = inner.range_pin_rad
        term.final_coast_pin = inner.final_coast_pin
        ctx = Context(inner.r0, inner.v0, inner.m0, inner.eng, term, sc,
                      budget=watch_only(self.budget))    # watchdog only: not counted
        burns = np.array(sequence(inner.seq).burns)
        with np.errstate(all="ignore"):
            dz = burn_start_tangent(ctx, inner.seq, inner.z)
        return float(dz[-len(inner.seq):][burns].sum())

    def _solve_direct(self, ctx, seq, z0, quick=False):
        iters = 0
        if z0 is not None:
            res = lm_solve(ctx.problem(seq, z0), z0, quick=quick)
            iters += res.iterations
            if res.converged or quick:
                return (res.z if res.converged else None), res.reason, iters
        if self.cold_fallback is None or ctx.cheap or not sequence(seq).cold_fallback:
            z, it, reason = solve_cold(ctx, seq)
            return z, reason, iters + it
        z, it, reason = self._cold_limited(ctx, seq)
        iters += it
        if z is not None:
            return z, reason, iters
        # the cold start failed or ran past its share: start from the other method's plan
        z0, note = self.cold_fallback(self.config, self.target_unit, ctx, seq, ctx.budget)
        if z0 is None:
            return None, f"{reason}; {note}", iters
        res = lm_solve(ctx.problem(seq, z0), z0)
        iters += res.iterations
        if not res.converged:
            return None, f"{reason}; from the {self.config.cold_fallback} plan: shooting did not converge", iters
        return res.z, "", iters

    def _cold_limited(self, ctx, seq):
        """solve_cold under a sub-budget of COLD_START_ITERATIONS (at most COLD_FALLBACK_SHARE
        of the request's remaining iterations; the watchdog stays the request's): running past
        it is a failure the fallback answers, the request's own limits are raised."""
        parent = ctx.budget
        if parent is None:
            return solve_cold(ctx, seq)
        left = max(min(COLD_START_ITERATIONS, COLD_FALLBACK_SHARE * parent.remaining_iterations()), 1.0)
        ctx.budget = Budget(max(parent.remaining_s(), 1e-3), left, "the indirect cold start", clock=parent.clock)
        try:
            return solve_cold(ctx, seq)
        except BudgetExceeded as exc:
            ctx.term.speed_offset, ctx.term.kink_blend_rad = 0.0, 0.0     # left set by the stopped solve
            parent.check()            # the sub-budget's watchdog is the request's: raised as its fault
            return None, 0, str(exc)
        finally:
            parent.iterations += ctx.budget.iterations
            ctx.budget = parent

    def _finish(self, plan, ctx, z, lead, seq, direct=False):
        cfg, sc = self.config, ctx.sc
        lead_arc = sequence(seq).coast_first and not direct      # a leading coast outside the shooting
        inner_seq = sequence(seq).inner if lead_arc else seq
        sub = ctx.coasted(lead)
        prob = sub.problem(inner_seq, z)
        starts, ends, js = prob.arcs(z)
        d = z[-len(inner_seq):]
        arcs, t = [], 0.0
        if lead_arc:
            arcs.append(Arc("coast", 0.0, lead * sc.time_s))
            t = lead * sc.time_s
        for di, kind in zip(d, sequence(inner_seq).kinds, strict=True):
            arcs.append(Arc(kind, t, di * sc.time_s))
            t += di * sc.time_s
        plan.arcs = arcs
        plan._inner = SolvedProblem(inner_seq, z, lead, sub.r, sub.v, sub.m0, sc, prob.n_seg,
                                    plan.t0_s + lead * sc.time_s, ctx.eng)
        burn_s = sum(a.duration_s for a in arcs if a.kind == "burn")
        plan.burn_time_s = burn_s
        plan.propellant_kg = burn_s * cfg.vehicle.mass_flow_kgps
        m_end = plan.mass_kg - plan.propellant_kg
        plan.delta_v_mps = cfg.vehicle.delta_v_mps(plan.mass_kg, m_end) if m_end > 0 else float("inf")
        r_ei, v_ei = ctx.term.shifted(ends[-1].r, ends[-1].v)    # J2-aware: the J2-predicted EI state
        if ctx.term.state_offset is not None:
            t += ctx.term.time_offset_s
        plan.ei = ei_conditions(r_ei * sc.length_m, v_ei * sc.velocity_mps, t, plan.t0_s + t, cfg, self.target_unit)
        reason = plan_validity(plan, prob, starts, ends, d, ctx.term, cfg, lead, ctx.r, ctx.v)
        plan.converged = reason == ""
        plan.reason = reason
        final_coast_s = arcs[-1].duration_s if arcs[-1].kind == "coast" else 0.0
        if ctx.term.state_offset is not None and final_coast_s > 0:
            final_coast_s += ctx.term.time_offset_s
        r_min = min_radius_before_ei(prob, starts, ends, d, lead, ctx.r, ctx.v)
        ahead = self.target_unit is None or target_is_ahead(r_ei, v_ei, self.target_unit)
        plan.usability = assess_usability(plan.ei, final_coast_s, r_min * sc.length_m - cfg.profile.r_ref_m,
                                          cfg.ei_constraints, cfg.limits.crossrange_tol_m, target_ahead=ahead)

