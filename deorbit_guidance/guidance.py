"""Closed-loop guidance: the 1 Hz cycle around the planner (ROS-free).

`Guidance.update(state)` returns the thrust command for the next hold interval. The first
call runs the outer loop (target point, manual coast); after that each call re-solves the
part of the sequence still ahead, warm-started from the previous plan. After the last
burn the vehicle coasts to EI without further solves (thesis Sec. 7: the last command is
given at the end of the burn). A solve that fails keeps flying the last valid plan and
says so; with no valid plan the command is flagged invalid (engine off). A first plan that
fails is retried with a back-off, unless no retry can change the failure (permanent: the
planner's PlanError, or less propellant on board than reaching EI at all needs): then the
output says `infeasible` and the guidance does not plan again. A guidance given
a KeptPlan (`resume`, restart.py) resumes it at its first update instead of planning from
scratch.
"""
from __future__ import annotations

import math

import numpy as np

from .config import GuidanceConfig
from .errors import PlanError
from .guidance_protocol import GuidanceBase
from .interfaces import HOLD_S, GuidanceOutput, Phase, require_state
from .kepler import orbital_period_s
from .planning import Solver, plan_auto, plan_deorbit, remaining_sequence
from .planning.ei_window import bound_for, pin_value, pinnable
from .planning.outer_loop import in_opportunity
from .planning.solver import cold_fallback
from .restart import KeptPlan, resume_plan
from .sequences import is_auto, sequence
from .solution import Plan

FIRST_RETRY_S = 8.0           # a failed first plan is retried after this (simulated) time,
MAX_RETRY_S = 4096.0          # doubling up to this (most of an orbit): not the cold outer loop every cycle
MAX_RESUME_FAILURES = 3       # a kept plan that cannot be resumed this often: plan from scratch
RECOVER_AFTER = 5             # failed re-solves in a row before the rest of the plan is re-planned cold
FREE_RESOLVE_RANGE_TOL_RAD = 1e-3   # a free re-solve of a held plan must keep Θ_EI in the window
NEAR_BOUND_RAD = 5e-3               # a failed free re-solve of a plan this near a window bound: held there


class Guidance(GuidanceBase):
    """One vehicle's optimal guidance state across cycles (guidance_protocol.GuidanceBase)."""

    can_resume = True

    def __init__(self, config: GuidanceConfig, fallback=None):
        """`fallback`: the planner's cold-start fallback for config.cold_fallback (default
        cold_fallback_for(config))."""
        super().__init__(config)
        self._fallback = fallback or cold_fallback_for(config)
        self.config: GuidanceConfig = config
        self.plan: Plan | None = None
        self.first_plan: Plan | None = None          # the outer-loop plan (for reports)
        self.manual_end_s = None
        self._solver: Solver | None = None
        self._last_dir = np.array([1.0, 0.0, 0.0])
        self.first_failures = 0                      # failed first plans so far
        self.retry_at_s = None                       # no first plan before this time
        self._first_reason = ""
        self.infeasible: str | None = None           # why no first plan can be made (not retried)
        self._kept: KeptPlan | None = None           # to resume at the first update (restart)
        self.resume_failures = 0
        self.resumed_from: int | None = None         # plan id of the kept plan resumed
        self._held: bool | None = None               # resumed: the kept first plan's _held_range()
        self.updated_s: float | None = None          # stamp of the last state updated on
        self.failed_in_row = 0                       # re-solves failed since the last converged one

    def resume(self, kept: KeptPlan | None):
        """Resume `kept` (a restarted guidance) at the next update instead of a first plan."""
        self._kept = kept

    def kept(self) -> KeptPlan | None:
        """What a restarted guidance needs to resume the current plan (None before a plan)."""
        if self.plan is None or not self.plan.converged or self.target_point is None:
            return None
        return KeptPlan.of(self.plan, self.target_point, self.sequence_flown or self.plan.sequence,
                           self.plan_id, self.config, self.manual_end_s, self._held_range(), self.updated_s,
                           self.committed, len(self.retargets))

    def _held_range(self) -> bool:
        """The outer loop's plan holds Θ_EI on a window bound (its re-solves keep it held)."""
        if self._held is not None:
            return self._held
        fp = self.first_plan
        return fp is not None and fp.range_pin_rad is not None

    def update(self, t_s, r_m, v_mps, mass_kg) -> GuidanceOutput:
        with cold_fallback(self._fallback):
            return self._update(t_s, r_m, v_mps, mass_kg)

    def _update(self, t_s, r_m, v_mps, mass_kg) -> GuidanceOutput:
        try:
            r, v = require_state(r_m, v_mps, mass_kg, self.config)
        except PlanError as exc:
            return GuidanceOutput(phase=Phase.FAULT, reason=str(exc), plan_id=self.plan_id,
                                  direction_eci=self._last_dir.copy())
        t_s = float(t_s)
        self.updated_s = t_s
        if self.plan is None:
            if self._kept is not None:
                return self._resume(t_s, r, v, mass_kg)
            return self._first(t_s, r, v, mass_kg)
        if self.manual_end_s is not None and t_s + 1e-9 < self.manual_end_s:
            return self._command(t_s, self.plan, Phase.MANUAL_COAST, solved=None)
        seq = remaining_sequence(self.plan, t_s)
        if not seq:
            out = self._command(t_s, self.plan, Phase.FINAL_COAST, solved=None)
            return out
        # in a coast before a burn only Newton from the warm start: a failure keeps the last
        # plan (its burn is still ahead) instead of a costly fallback every second. The
        # leading coast of CBC is optimised one step per cycle; a coast between burns is an
        # arc of the shooting problem, ended by the switching condition.
        assert self._solver is not None and self.first_plan is not None     # set with the first plan
        before_burn = sequence(seq).coast_first
        between = before_burn and len(seq) < len(self.sequence_flown or self.first_plan.sequence)
        # Θ_EI held inside the window bound (planning/ei_window.py) stays held. Where the held
        # system fails (at a shallow EI the J2 offset iteration does not converge with Θ_EI
        # held: the EI point is too sensitive) a free re-solve is taken instead, after the
        # first burn has started and only if its Θ_EI stays in the window (the held plan is
        # nearly the free plan whose Θ_EI is the bound; a free leading coast on the shallow
        # clamp would drift along its neutral family, and a free plan near the lower bound
        # can fall onto another branch)
        held = self._held_range()
        warm_pin = self.plan.range_pin_rad is not None
        new = self._solver.solve(t_s, r, v, mass_kg, warm=self.plan, sequence=seq, quick=before_burn,
                                 between_burns=between, budget=self.config.resolve_budget())   # held as the warm plan is
        first_coast = before_burn and not between
        if not new.converged and warm_pin and not first_coast:
            free = self._solver.solve(t_s, r, v, mass_kg, warm=self.plan, sequence=seq, quick=before_burn,
                                      between_burns=between, range_pin_rad=None,
                                      budget=self.config.resolve_budget())
            free.iterations += new.iterations
            new = free
        window = self.config.ei_constraints
        assert window is not None                       # set by GuidanceConfig from the profile
        bound = None if held or warm_pin or not pinnable(self.config) else self._window_bound(new)
        if bound is not None:
            new = self._hold_in_window(t_s, r, v, mass_kg, seq, before_burn, between, new, bound)
            held = self._held_range()
        if held and new.converged and new.solved.range_pin_rad is None and not (
                new.ei is not None and window.in_window(new.ei.range_angle_rad, FREE_RESOLVE_RANGE_TOL_RAD)):
            new.converged = False
            new.reason = (f"free re-solve left the EI range window (Θ_EI {new.ei.range_angle_rad:.4f} rad)"
                          if new.ei is not None else "free re-solve without EI")
        if new.converged:
            self.failed_in_row = 0
            self.plan = new
            self.plan_id += 1
            return self._command(t_s, new, None, solved=new)
        self.failed_in_row += 1
        if self.failed_in_row >= RECOVER_AFTER:
            rec = self._recover(t_s, r, v, mass_kg)
            if rec is not None:
                return rec
        out = self._command(t_s, self.plan, None, solved=new)
        self.stale_cycles += 1
        out.stale_s = t_s - self.plan.t0_s
        out.reason = (f"flying plan {self.plan_id} open loop, {out.stale_s:.0f} s old: the re-solve failed "
                      f"({new.reason or 'not converged'})")
        return out

    def _recover(self, t_s, r, v, mass_kg) -> GuidanceOutput | None:
        """After RECOVER_AFTER failed re-solves in a row: the rest of the current plan solved
        cold from this state toward the committed target point (restart.resume_plan, as a
        restarted guidance would), so the guidance does not fly a whole burn blind. None when
        that fails too (the stale plan is flown on; tried again after RECOVER_AFTER more)."""
        kept = self.kept()
        self.failed_in_row = 0
        if kept is None:
            return None
        plan, solver = resume_plan(self.config, kept, t_s, r, v, mass_kg, budget=self.config.resolve_budget())
        if plan is None or not plan.converged or not in_opportunity(plan, self.committed, self._period_s(r, v)):
            return None
        self.recoveries += 1
        self.plan, self._solver = plan, solver
        self.plan_id += 1
        out = self._command(t_s, plan, None, solved=plan)
        out.reason = f"recovered: the rest of the plan re-planned cold after {RECOVER_AFTER} failed re-solves"
        return out

    def _period_s(self, r, v) -> float:
        return orbital_period_s(r, v, self.config.profile.mu_m3ps2)

    def _window_bound(self, free: Plan) -> float | None:
        """The EI range window bound a free re-solve is to be held at: the one its Θ_EI leaves
        the window across (circular-24, Set 3, J2-J4 plant: the first plan's Θ_EI 1.1002 rad, the
        re-solve at ignition 0.073 rad, on the shallow clamp of the targeting functions), or, when
        it failed, the one the current plan lies within NEAR_BOUND_RAD of (circular-20: the free
        plan drifts to 1.1000 rad, the kink of the targeting functions, where Newton fails)."""
        window = self.config.ei_constraints
        assert window is not None                       # set by GuidanceConfig from the profile
        if free.converged:
            th = free.ei.range_angle_rad if free.ei is not None else float("nan")
            return None if window.in_window(th, FREE_RESOLVE_RANGE_TOL_RAD) else bound_for(th, window)
        th = self.plan.ei.range_angle_rad if self.plan is not None and self.plan.ei is not None else float("nan")
        for b in (window.ei_range_min_rad, window.ei_range_max_rad):
            if abs(th - b) < NEAR_BOUND_RAD:
                return b
        return None

    def _hold_in_window(self, t_s, r, v, mass_kg, seq, before_burn, between, free: Plan, bound: float) -> Plan:
        """The re-solve with Θ_EI held at `bound` (ei_window.pin_value), which from then on
        stays held; if that fails the last plan is kept."""
        window = self.config.ei_constraints
        assert self._solver is not None and window is not None
        pinned = self._solver.solve(t_s, r, v, mass_kg, warm=self.plan, sequence=seq, quick=before_burn,
                                    between_burns=between, range_pin_rad=pin_value(bound, window),
                                    budget=self.config.resolve_budget())
        pinned.iterations += free.iterations
        if pinned.converged:
            self._held = True
            why = (f"left the EI range window (Θ_EI {free.ei.range_angle_rad:.4f} rad)"
                   if free.converged and free.ei is not None else f"failed near its bound ({free.reason})")
            pinned.reason = f"Θ_EI held at {pin_value(bound, window):.4f} rad from now on: the free re-solve {why}"
            return pinned
        pinned.reason = f"{free.reason or 'free re-solve left the EI range window'}; held at its bound: {pinned.reason}"
        return pinned

    def will_solve(self, t_s) -> bool:
        """Whether update(t_s) would solve (a first plan, or a re-solve ahead of a burn or in
        one) rather than answer from the held plan: a node answers the held-plan cycles at once
        on its executor thread and runs only the solves off it."""
        t_s = float(t_s)
        if self.plan is None:
            return self.infeasible is None and (self.retry_at_s is None or t_s + 1e-9 >= self.retry_at_s)
        if self.manual_end_s is not None and t_s + 1e-9 < self.manual_end_s:
            return False
        return bool(remaining_sequence(self.plan, t_s))

    def hold_answer(self, t_s) -> GuidanceOutput:
        """The command for t_s from the current valid plan without solving (a node answers
        with it while a solve for an earlier state still runs); flagged in the reason."""
        plan = self.plan
        t_s = float(t_s)
        if plan is None or not plan.converged:
            return GuidanceOutput(phase=Phase.FAULT, plan_id=self.plan_id, direction_eci=self._last_dir.copy(),
                                  reason="no valid plan yet: the first plan is being solved")
        phase = Phase.MANUAL_COAST if self.manual_end_s is not None and t_s + 1e-9 < self.manual_end_s else None
        out = self._command(t_s, plan, phase, solved=None)
        out.reason = f"answered from the current plan {self.plan_id} while a solve runs"
        return out

    # ------------------------------------------------------------------------------------
    def _first(self, t_s, r, v, mass_kg):
        """The outer loop; a failure is retried after FIRST_RETRY_S, doubling to MAX_RETRY_S,
        unless it is permanent (Plan.permanent): then every later update answers `infeasible`."""
        if self.infeasible is not None:
            return GuidanceOutput(phase=Phase.FAULT, plan_id=self.plan_id, direction_eci=self._last_dir.copy(),
                                  reason=f"no first plan: {self.infeasible}", infeasible=True)
        if self.retry_at_s is not None and t_s + 1e-9 < self.retry_at_s:
            return GuidanceOutput(phase=Phase.FAULT, plan_id=self.plan_id, direction_eci=self._last_dir.copy(),
                                  reason=f"{self._first_reason}; first plan retried at t = {self.retry_at_s:.0f} s")
        try:
            plan = self._plan(t_s, r, v, mass_kg)
        except PlanError as exc:               # e.g. an unreachable landing site: geometry, not time
            plan = Plan(False, str(exc), self.config.sequence, self.config.targets.name, t_s, permanent=True)
        if not plan.converged and not plan.permanent:
            short_of = propellant_shortfall(r, v, mass_kg, self.config)
            if short_of:
                plan.permanent, plan.reason = True, f"{short_of} ({plan.reason})" if plan.reason else short_of
        if plan.permanent:
            self.infeasible = plan.reason
            return GuidanceOutput(phase=Phase.FAULT, reason=f"no first plan: {plan.reason}", infeasible=True,
                                  iterations=plan.iterations, solve_time_ms=plan.solve_time_ms,
                                  plan_id=self.plan_id, direction_eci=self._last_dir.copy())
        short = short_burn(plan, self.config.limits.burn_time_min_s) if plan.converged else None
        if not plan.converged or short is not None:
            reason = short or plan.reason
            wait = min(FIRST_RETRY_S * 2.0 ** self.first_failures, MAX_RETRY_S)
            self.first_failures += 1
            self.retry_at_s = t_s + wait
            self._first_reason = f"first plan failed ({reason})"
            return GuidanceOutput(phase=Phase.FAULT, reason=reason, iterations=plan.iterations,
                                  solve_time_ms=plan.solve_time_ms, plan_id=self.plan_id,
                                  direction_eci=self._last_dir.copy())
        self.retry_at_s = None
        self.committed = None if plan.opportunity is None else plan.opportunity.without_seed()
        self.plan = self.first_plan = plan
        self.sequence_flown = plan.sequence
        self.plan_id = 1
        self.target_point = plan.target_unit
        self.manual_end_s = t_s + plan.manual_coast_s
        self._solver = Solver(self.config, plan.sequence, plan.target_unit)
        phase = Phase.MANUAL_COAST if plan.manual_coast_s > 0 else None
        return self._command(t_s, plan, phase, solved=plan)

    def _plan(self, t_s, r, v, mass_kg) -> Plan:
        """The outer loop: for the committed opportunity once there is one (a plan from scratch
        after a restart stays on it); when that one has no usable plan any more, a re-target
        to the policy's choice from here, recorded in `retargets`."""
        fn = plan_auto if is_auto(self.config.sequence) else plan_deorbit
        if self.committed is None:
            return fn(t_s, r, v, mass_kg, self.config)
        plan = fn(t_s, r, v, mass_kg, self.config, opportunity=self.committed)
        if plan.usable:
            return plan
        other = fn(t_s, r, v, mass_kg, self.config)
        if not (other.converged and other.opportunity is not None):
            return plan
        self.retargets.append(f"t = {t_s:.0f} s: from {self.committed.label()} to {other.opportunity.label()} "
                              f"({plan.reason or 'its plan is not usable'})")
        other.note = ((other.note + "; ") if other.note else "") + "re-targeted: " + self.retargets[-1]
        return other

    def _resume(self, t_s, r, v, mass_kg):
        """The first update of a restarted guidance. With the kept plan's solved problem: that
        plan becomes the current one and this update re-solves from it as the dead guidance's
        next update would have (a failed re-solve flies the kept plan). Without it: the rest
        of the kept plan solved cold toward the kept target point (restart.resume_plan). After
        the last burn: coast to EI, nothing to solve."""
        kept = self._kept
        assert kept is not None
        made = kept.made_s
        stale = (f"it was kept at t = {made:.3f} s, after this state" if made is not None and t_s + 1e-6 < made else
                 f"mass {mass_kg:.3f} kg is above the plan's {kept.mass_kg:.3f} kg"
                 if kept.mass_kg > 0 and mass_kg > kept.mass_kg + 1e-6 else "")
        if stale:                             # not this flight's plan: plan from scratch
            self._kept = None
            out = self._first(t_s, r, v, mass_kg)
            out.reason = f"kept plan {kept.plan_id} not resumed ({stale}); {out.reason}".rstrip("; ")
            return out
        self.target_point = np.asarray(kept.target_unit, float)
        self.sequence_flown = kept.sequence
        self.committed = kept.committed()
        self.retargets = [f"(before the restart, {i + 1})" for i in range(kept.retargets)]
        warm = kept.plan(self.config)
        if warm is not None:
            self._kept = None
            self.resumed_from = kept.plan_id
            self.plan = self.first_plan = warm
            self.plan_id = kept.plan_id
            self.manual_end_s = kept.manual_end_s
            self._held = kept.held_range
            self._solver = Solver(self.config, kept.sequence, self.target_point)
            out = self._update(t_s, r, v, mass_kg)
            note = f"resumed plan {kept.plan_id} ({kept.remaining(t_s) or 'final coast'} ahead)"
            out.reason = f"{note}; {out.reason}" if out.reason else note
            return out
        plan, solver = resume_plan(self.config, kept, t_s, r, v, mass_kg)
        if plan is None:                      # the last burn is over: coast to EI, nothing to solve
            return GuidanceOutput(engine_on=False, direction_eci=self._last_dir.copy(), valid=True,
                                  phase=Phase.FINAL_COAST, converged=True, plan_id=kept.plan_id,
                                  reason=f"restarted after the last burn of plan {kept.plan_id}: coasting to EI")
        if not plan.converged:
            self.resume_failures += 1
            if self.resume_failures >= MAX_RESUME_FAILURES:
                self._kept = None             # the next update plans from scratch
            return GuidanceOutput(phase=Phase.FAULT, iterations=plan.iterations, solve_time_ms=plan.solve_time_ms,
                                  plan_id=kept.plan_id, direction_eci=self._last_dir.copy(),
                                  reason=f"resuming plan {kept.plan_id} failed ({plan.reason})")
        self._kept = None
        self.resumed_from = kept.plan_id
        self.plan = self.first_plan = plan
        self.plan_id = kept.plan_id + 1
        self.manual_end_s = None
        self._solver = solver
        out = self._command(t_s, plan, None, solved=plan)
        out.reason = f"resumed plan {kept.plan_id} ({kept.remaining(t_s)} ahead)"
        return out

    def _command(self, t_s, plan: Plan, phase, solved: Plan | None) -> GuidanceOutput:
        """Command for [t_s, t_s + HOLD_S) from `plan` (made at plan.t0_s <= t_s)."""
        dt = t_s - plan.t0_s
        arcs = [(a.kind, a.start_s - dt, a.duration_s) for a in plan.arcs
                if a.start_s + a.duration_s > dt + 1e-9]
        on, switch, direction = False, -1.0, None
        if arcs:
            kind, start, dur = arcs[0]
            if start > 1e-9:                        # before the plan's first arc (manual coast)
                if kind == "burn" and start < HOLD_S:
                    switch = start                  # ignition within this interval
                    direction = plan.direction_at(dt + start + 1e-9)
            elif kind == "burn":
                on = True
                direction = plan.direction_at(dt + min(0.5 * HOLD_S, 0.5 * (start + dur)))
                if start + dur < HOLD_S:
                    switch = max(start + dur, 0.0)
            elif len(arcs) > 1 and start + dur < HOLD_S:
                switch = max(start + dur, 0.0)      # ignition within this interval
                direction = plan.direction_at(dt + start + dur + 1e-9)
        if direction is not None:
            self._last_dir = direction
        if phase is None:
            phase = Phase.BURN if on else (Phase.COAST if "burn" in [a[0] for a in arcs] else Phase.FINAL_COAST)
        burn_to_go = sum(max(0.0, d + min(s, 0.0)) for k, s, d in arcs if k == "burn")
        ei = plan.ei.shifted(dt) if plan.ei is not None else None
        src = solved if solved is not None else plan
        return GuidanceOutput(
            engine_on=on, direction_eci=self._last_dir.copy(), switch_after_s=switch,
            valid=plan.converged, phase=phase, converged=src.converged if solved is not None else True,
            reason=src.reason if solved is not None else "", iterations=src.iterations if solved is not None else 0,
            solve_time_ms=src.solve_time_ms if solved is not None else 0.0, plan_id=self.plan_id,
            arcs=arcs, ei=ei, burn_time_to_go_s=burn_to_go,
            propellant_to_go_kg=burn_to_go * self.config.vehicle.mass_flow_kgps)


def short_burn(plan: Plan, burn_time_min_s: float) -> str | None:
    """Why `plan` is refused under limits.burn_time_min_s (a burn arc shorter than the
    shortest burn the engine can give), or None. Checked on the outer loop's plan: later
    re-solves shorten the burn in progress by design."""
    for a in plan.arcs:
        if a.kind == "burn" and a.duration_s < burn_time_min_s:
            return (f"planned burn of {a.duration_s:.3f} s is shorter than "
                    f"limits.burn_time_min_s = {burn_time_min_s:g} s")
    return None


def propellant_shortfall(r_m, v_mps, mass_kg, config: GuidanceConfig) -> str:
    """Why the propellant on board cannot reach EI from this orbit at all, or "": a lower bound
    that no burn start, target point or later state of the flight can beat - the retrograde
    impulse at apoapsis that lowers the periapsis to the EI radius (the cheapest way down to it;
    a finite burn, and the targets' descending flight-path angle, need more), with the plant's
    exhaust speed thrust / mass flow."""
    mu = config.profile.mu_m3ps2
    r, v = np.asarray(r_m, float), np.asarray(v_mps, float)
    rn, vn = float(np.linalg.norm(r)), float(np.linalg.norm(v))
    energy = 0.5 * vn * vn - mu / rn
    if energy >= 0.0:
        return ""
    a = -mu / (2.0 * energy)
    h = float(np.linalg.norm(np.cross(r, v)))
    e = math.sqrt(max(0.0, 1.0 - h * h / (mu * a)))
    r_a, r_p = a * (1.0 + e), a * (1.0 - e)
    r_ei = config.profile.r_ref_m + config.targets.ei_altitude_m
    if r_p <= r_ei:
        return ""
    dv = math.sqrt(mu * (2.0 / r_a - 1.0 / a)) - math.sqrt(mu * (2.0 / r_a - 2.0 / (r_a + r_ei)))
    veh = config.vehicle
    need = float(mass_kg) * (1.0 - math.exp(-dv / (veh.thrust_n / veh.mass_flow_kgps)))
    on_board = float(mass_kg) - veh.dry_mass_kg
    if need <= on_board:
        return ""
    return (f"reaching the EI altitude at all needs at least {need:.0f} kg of propellant "
            f"({dv:.1f} m/s at apoapsis), only {on_board:.0f} kg on board")


def cold_fallback_for(config: GuidanceConfig):
    """The planner's cold-start fallback that config.cold_fallback names, or None (imported
    only when asked for: the convex method loads cvxpy)."""
    if config.cold_fallback == "none":
        return None
    from .convex.fallback import cold_fallback_for as convex_fallback
    return convex_fallback(config)


def make_guidance(config: GuidanceConfig) -> GuidanceBase:
    """The guidance for config.mode and config.method: Guidance (optimal, indirect, with the
    cold-start fallback config.cold_fallback names), ConvexGuidance or ShuttleGuidance."""
    if config.mode == "shuttle":
        from .shuttle import ShuttleGuidance
        return ShuttleGuidance(config)
    if config.method == "convex":
        from .convex import ConvexGuidance
        return ConvexGuidance(config)
    return Guidance(config, cold_fallback_for(config))
