"""Closed-loop guidance with the convex method: the same contract as guidance.Guidance.

The first update fixes the targeted point and the ignition window: the opportunity the
indirect guidance's policy picks (planning/opportunities.py: both methods fly the same pass),
or by the thesis's rule (planning.choose_target, manual coast (⌊t_k/P⌋ − 1)·P, the next
orbit); then it finds the ignition time by the convex CBC search over that window (bounded
Brent on the propellant). After that: no solves on the long coast; in
the last RESOLVE_BEFORE_S before ignition the burn is re-solved with the ignition time held;
during the burn every cycle re-solves the rest of the burn from the current state (BC,
ignition now), warm-started from the last plan at the same absolute times; the last
LAST_BURN_HOLD_S of the burn and the final coast fly the last plan. A failed solve keeps the
last valid plan and says so; with none the command is flagged invalid.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..budget import Budget, BudgetExceeded
from ..config import GuidanceConfig
from ..errors import PlanError
from ..guidance_protocol import GuidanceBase
from ..interfaces import HOLD_S, GuidanceOutput, Phase, require_state
from ..planning.solver import cold_fallback
from .fallback import cold_fallback_for
from .solver import ConvexPlan, solve_convex

RESOLVE_BEFORE_S = 5.0
LAST_BURN_HOLD_S = 3.0
FIRST_BUDGET_S = 120.0
CYCLE_BUDGET_S = 10.0


class ConvexGuidance(GuidanceBase):
    """One vehicle's convex guidance state across cycles (guidance_protocol.GuidanceBase); it
    does not resume across a restart."""

    def __init__(self, config: GuidanceConfig):
        super().__init__(config)
        self.config: GuidanceConfig = config
        self.plan: ConvexPlan | None = None
        self.first_plan: ConvexPlan | None = None
        self._ignition_abs = math.inf         # absolute ignition and cutoff of the current plan
        self._cutoff_abs = math.inf
        self._last_dir = np.array([1.0, 0.0, 0.0])
        self.cycle_times_ms: list = []
        self._why_none = ""                   # why the policy ranked no opportunity

    # ------------------------------------------------------------------------------------
    def update(self, t_s, r_m, v_mps, mass_kg) -> GuidanceOutput:
        with cold_fallback(cold_fallback_for(self.config)):     # the opportunity listing's solvers
            return self._update(t_s, r_m, v_mps, mass_kg)

    def _update(self, t_s, r_m, v_mps, mass_kg) -> GuidanceOutput:
        try:
            r, v = require_state(r_m, v_mps, float(mass_kg), self.config)
        except PlanError as exc:
            return GuidanceOutput(phase=Phase.FAULT, reason=str(exc), plan_id=self.plan_id,
                                  direction_eci=self._last_dir.copy())
        t_s = float(t_s)
        if self.plan is None:
            return self._first(t_s, r, v, float(mass_kg))
        solved = None
        if t_s < self._ignition_abs:
            if self._ignition_abs - t_s <= RESOLVE_BEFORE_S:
                solved = solve_convex(t_s, r, v, mass_kg, self.config, self.target_point, "CBC", warm=self.plan,
                                      budget_s=CYCLE_BUDGET_S, coast_s=self._ignition_abs - t_s)
        elif t_s < self._cutoff_abs - LAST_BURN_HOLD_S:
            solved = solve_convex(t_s, r, v, mass_kg, self.config, self.target_point, "BC", warm=self.plan,
                                  budget_s=CYCLE_BUDGET_S)
        if solved is not None:
            self.cycle_times_ms.append(solved.solve_time_ms)
            if solved.converged:
                self._adopt(solved)
        return self._command(t_s, solved)

    def hold_answer(self, t_s) -> GuidanceOutput:
        """The command for t_s from the current plan without solving (the guidance node
        answers with it while the update for an earlier state still runs), as
        guidance.Guidance.hold_answer; flagged in the reason."""
        if self.plan is None:
            return GuidanceOutput(phase=Phase.FAULT, plan_id=self.plan_id, direction_eci=self._last_dir.copy(),
                                  reason="no valid plan yet: the first plan is being solved")
        out = self._command(float(t_s), None)
        out.reason = f"answered from the current plan {self.plan_id} while a solve runs"
        return out

    # ------------------------------------------------------------------------------------
    def _passes(self, t_s, r, v, mass_kg, period):
        """(target point, ignition-search coasts from t_s, opportunity) to try: the opportunity
        the indirect guidance's policy picks (planning/opportunities.py, the same pass for both
        methods), or by the thesis's rule each target point's next revolution."""
        from ..planning import choose_target
        from ..planning.outer_loop import ranked_opportunities
        from ..site import plane_intersections
        cfg = self.config
        if cfg.opportunity_policy.kind != "thesis":
            try:
                opps, self._why_none = ranked_opportunities(t_s, r, v, mass_kg, cfg,
                                               Budget(FIRST_BUDGET_S, cfg.limits.first_plan_max_iterations,
                                                      "the convex first plan's opportunities"))
            except BudgetExceeded:
                return              # _first says the budget ran out
            pts = plane_intersections(r, v, cfg.site, cfg.profile, t_s, cfg.profile.mu_m3ps2)
            for o in opps:
                lo, hi = o.burn_start_window_s
                yield pts[o.point], (max(lo - t_s, 0.0), hi - t_s), o
            return
        for other in (False, True):
            pt = choose_target(t_s, r, v, cfg, other)
            c0 = max((math.floor((pt.site_time_s - t_s) / period) - 1) * period, 0.0)
            yield pt, (c0, c0 + period), None

    def _first(self, t_s, r, v, mass_kg):
        cfg = self.config
        mu = cfg.profile.mu_m3ps2
        a = 1.0 / (2.0 / np.linalg.norm(r) - (v @ v) / mu)
        period = 2 * math.pi * math.sqrt(a ** 3 / mu)
        plan = None
        t0 = time.perf_counter()
        for pt, bounds, opp in self._passes(t_s, r, v, mass_kg, period):
            # one budget for the whole first plan; when it runs out that is the answer (a
            # fault), not another pass
            left = FIRST_BUDGET_S - (time.perf_counter() - t0)
            if left <= 0:
                break
            cand = solve_convex(t_s, r, v, mass_kg, cfg, pt.unit, "CBC", budget_s=left,
                                coast_bounds_s=bounds)
            cand.manual_coast_s = bounds[0]
            if cand.converged and cand.ei["crossrange_km"] * 1e3 > cfg.limits.crossrange_tol_m:
                cand.converged = False
                cand.reason = f"EI crossrange {cand.ei['crossrange_km']:.0f} km above the tolerance"
            if plan is None or cand.converged or cand.reason.startswith("budget exceeded"):
                plan = cand
            if cand.converged:
                self.target_point = pt.unit
                self.committed = opp
                break
            if cand.reason.startswith("budget exceeded"):
                cand.reason = (f"budget exceeded: the convex first plan stopped at its {FIRST_BUDGET_S:g}-s budget "
                               f"({time.perf_counter() - t0:.1f} s, {cand.socp_solves} SOCP solves in the last pass)")
                break
        if plan is None:
            took = time.perf_counter() - t0
            why = (f"budget exceeded: the convex first plan stopped at its {FIRST_BUDGET_S:g}-s budget "
                   f"({took:.1f} s) before any pass was solved" if took >= FIRST_BUDGET_S else
                   self._why_none or "no opportunity to plan for")
            return GuidanceOutput(phase=Phase.FAULT, reason=why)
        self.cycle_times_ms.append(plan.solve_time_ms)
        if not plan.converged:
            return GuidanceOutput(phase=Phase.FAULT, reason=plan.reason, iterations=plan.iterations,
                                  solve_time_ms=plan.solve_time_ms)
        self.first_plan = plan
        self.sequence_flown = plan.sequence
        self._adopt(plan)
        return self._command(t_s, plan)

    def _adopt(self, plan):
        self.plan = plan
        self.plan_id += 1
        self._ignition_abs = plan.t0_s + plan.ignition_s
        self._cutoff_abs = plan.t0_s + plan.cutoff_s

    def _command(self, t_s, solved) -> GuidanceOutput:
        """Command for [t_s, t_s + HOLD_S) from the current plan."""
        plan = self.plan
        assert plan is not None                 # commands follow the first plan
        dt = t_s - plan.t0_s
        ig, co = self._ignition_abs - t_s, self._cutoff_abs - t_s
        on, switch, direction = False, -1.0, None
        if ig > 1e-9:
            phase = Phase.MANUAL_COAST if t_s < plan.t0_s + plan.manual_coast_s else Phase.COAST
            if ig < HOLD_S:
                switch = ig
                direction = plan.direction_at(plan.ignition_s + 1e-9)
        elif co > 1e-9:
            on, phase = True, Phase.BURN
            direction = plan.direction_at(dt + min(0.5 * HOLD_S, 0.5 * co))
            if co < HOLD_S:
                switch = co
        else:
            phase = Phase.FINAL_COAST
        if direction is not None:
            self._last_dir = direction
        arcs = [(a.kind, a.start_s - dt, a.duration_s) for a in plan.arcs if a.start_s + a.duration_s > dt + 1e-9]
        arcs = [(k, max(s, 0.0), d + min(s, 0.0)) for k, s, d in arcs]
        ei = plan.ei.shifted(dt) if plan.ei is not None else None
        burn_to_go = max(0.0, co - max(ig, 0.0))
        src = solved if solved is not None else plan
        return GuidanceOutput(
            engine_on=on, direction_eci=self._last_dir.copy(), switch_after_s=switch, valid=True, phase=phase,
            converged=src.converged, reason=src.reason if solved is not None else "",
            iterations=src.iterations if solved is not None else 0,
            solve_time_ms=src.solve_time_ms if solved is not None else 0.0, plan_id=self.plan_id,
            arcs=arcs, ei=ei, burn_time_to_go_s=burn_to_go,
            propellant_to_go_kg=burn_to_go * self.config.vehicle.mass_flow_kgps)
