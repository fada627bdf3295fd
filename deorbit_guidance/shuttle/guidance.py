"""Closed-loop Shuttle-style guidance: the same interface as deorbit_guidance.guidance.Guidance.

Flight logic (shuttle-targeting-baseline.md Sec. 9.4):

* first update: Section 1 + Section 2 targeting (targeting.py) from the state -> ignition
  time t_ig, EI target vector, ω_F, the predicted burn;
* coast: engine off, attitude held at the ignition thrust direction; the targeting
  (Section 2, same opportunity) is repeated from the current state at the times
  `retarget_before_ignition_s` before t_ig (Tempelman Sec. 6: retarget in the revolution
  before the deorbit); ignition inside a hold interval is commanded by switch_after_s;
* burn: every guidance cycle (1 s) the PEG-4 predictor-corrector is re-run from the current
  state to the fixed EI target vector on the target line with the targeted ω_F (UPFG-style
  closed loop: the burn length comes from the predictor, not from the pre-burn plan); the
  command is the constant-turning-rate direction at the middle of the hold interval; below
  `freeze_tgo_s` the steering is frozen and the cutoff scheduled at t + t_go;
* after cutoff: coast to EI, no further solves.
"""
from __future__ import annotations

import time

import numpy as np

from ..config import GuidanceConfig
from ..errors import PlanError
from ..guidance_protocol import GuidanceBase
from ..interfaces import HOLD_S, GuidanceOutput, Phase, require_state
from ..kepler import coast_si
from ..solution import Arc, EIConditions, Plan, ei_conditions
from .predictor import BurnPrediction, predict_burn, predict_burn_j2
from .targeting import (
    Opportunity,
    ShuttleSettings,
    ShuttleTarget,
    TargetingError,
    shuttle_target,
    target_burn,
)


class ShuttleGuidance(GuidanceBase):
    """One vehicle's Shuttle-style guidance state across cycles (guidance_protocol.GuidanceBase).
    Its plan is the targeting, not a drawable Plan (`plan` stays None); it does not resume
    across a restart (the targeting is redone from the state)."""

    def __init__(self, config: GuidanceConfig, settings: ShuttleSettings | None = None):
        super().__init__(config)
        self.config: GuidanceConfig = config
        self.settings = settings or ShuttleSettings()
        self.target: ShuttleTarget | None = None     # latest targeting (Section 2)
        self.first_target: ShuttleTarget | None = None
        self.first_plan: Plan | None = None          # the first targeting as a Plan (for reports)
        self._retarget_at: list = []
        self._pred: BurnPrediction | None = None     # latest in-flight prediction
        self._pred_state = None                      # (t, r, v) it was made from
        self._frozen_t = None                        # time the steering was frozen
        self._cutoff_s = None                        # absolute cutoff time once frozen
        self._ignited = False
        self._burn_over = False
        self._last_dir = np.array([1.0, 0.0, 0.0])
        self._ei_abs: EIConditions | None = None     # predicted EI, absolute time
        self._offset = (0.0, 0.0)                    # J2 offset targeting (guidance gravity 'j2')

    # --- public ---------------------------------------------------------------------------
    @property
    def has_plan(self) -> bool:
        return self.target is not None

    def update(self, t_s, r_m, v_mps, mass_kg) -> GuidanceOutput:
        try:
            r, v = require_state(r_m, v_mps, mass_kg, self.config)
        except PlanError as exc:
            return GuidanceOutput(phase=Phase.FAULT, reason=str(exc), plan_id=self.plan_id,
                                  direction_eci=self._last_dir.copy())
        t_s, m = float(t_s), float(mass_kg)
        if self.target is None:
            return self._first(t_s, r, v, m)
        if self._burn_over:
            return self._output(t_s, Phase.FINAL_COAST, on=False)
        if not self._ignited and t_s + 1e-9 < self.target.t_ig_s:
            return self._coast(t_s, r, v, m)
        self._ignited = True
        return self._burn(t_s, r, v, m)

    # --- phases ---------------------------------------------------------------------------
    def _first(self, t_s, r, v, m):
        t0 = time.perf_counter()
        try:
            tgt = shuttle_target(t_s, r, v, m, self.config, self.settings)
        except TargetingError as exc:
            return GuidanceOutput(phase=Phase.FAULT, reason=str(exc),
                                  solve_time_ms=(time.perf_counter() - t0) * 1e3)
        ms = (time.perf_counter() - t0) * 1e3
        self._adopt(tgt, t_s)
        self.first_target = tgt
        self.target_point = tgt.site_unit.copy()
        self.first_plan = self._plan(tgt, t_s, ms)
        self.sequence_flown = self.first_plan.sequence
        self._retarget_at = sorted(tgt.t_ig_s - d for d in self.settings.retarget_before_ignition_s
                                   if tgt.t_ig_s - d > t_s + HOLD_S)
        out = self._coast(t_s, r, v, m, solved=(True, "", tgt.iterations, ms))
        return out

    def _adopt(self, tgt: ShuttleTarget, t_s):
        self.target = tgt
        self._offset = tgt.offset
        self.plan_id += 1
        self._set_ei(tgt.prediction, tgt.t_ig_s)
        self._last_dir = tgt.prediction.direction(0.0)

    def _coast(self, t_s, r, v, m, solved=None):
        if self._retarget_at and t_s + 1e-9 >= self._retarget_at[0]:
            while self._retarget_at and t_s + 1e-9 >= self._retarget_at[0]:
                self._retarget_at.pop(0)
            solved = self._retarget(t_s, r, v, m)
        tgt = self.target
        dt_ig = tgt.t_ig_s - t_s
        switch = dt_ig if dt_ig < HOLD_S else -1.0
        self._last_dir = tgt.prediction.direction(0.0)       # attitude: thrust direction at ignition
        return self._output(t_s, Phase.COAST, on=False, switch=switch, solved=solved,
                            arcs=[("burn", dt_ig, tgt.prediction.t_go_s),
                                  ("coast", dt_ig + tgt.prediction.t_go_s, tgt.prediction.coast_s)],
                            burn_to_go=tgt.prediction.t_go_s)

    def _retarget(self, t_s, r, v, m):
        """Section 2 again from the current state (same opportunity and landing time)."""
        t0 = time.perf_counter()
        old = self.target
        opp = old.opportunity
        opp = Opportunity(opp.t_pls_s, old.t_land_s, old.site_unit, opp.i_h, opp.crossrange_m,
                          opp.revolutions, opp.d_acr_m, opp.time_bias_s)
        try:
            new = target_burn(t_s, r, v, m, self.config, self.settings, opp, t_d_guess=old.t_ig_s)
        except TargetingError as exc:
            return (False, f"re-targeting failed (keeping the last target): {exc}", 0,
                    (time.perf_counter() - t0) * 1e3)
        ms = (time.perf_counter() - t0) * 1e3
        if not new.converged:
            return (False, f"re-targeting failed (keeping the last target): {new.reason}", new.iterations, ms)
        self._adopt(new, t_s)
        return (True, "", new.iterations, ms)

    def _burn(self, t_s, r, v, m):
        cfg, tgt, veh = self.config, self.target, self.config.vehicle
        solved = None
        if self._frozen_t is None:
            t0 = time.perf_counter()
            warm = None
            if self._pred is not None:
                tp, rp, vp = self._pred_state
                _, vc = coast_si(rp, vp, t_s - tp, cfg.profile.mu_m3ps2)
                warm = self._pred.vgo_mps - (v - vc)          # v_go minus the sensed Δv
            try:
                args = (r, v, m, veh.thrust_n, veh.mass_flow_kgps, cfg.profile.mu_m3ps2, tgt.r_ei_target_m,
                        cfg.targets.line_c1_mps, cfg.targets.line_c2, tgt.omega_f)
                if cfg.gravity == "j2":
                    pred, self._offset = predict_burn_j2(*args, vgo0=warm, i_h=tgt.prediction.i_h,
                                                         offset=self._offset, iters=2)
                else:
                    pred = predict_burn(*args, vgo0=warm, i_h=tgt.prediction.i_h)
                ok, reason = pred.converged, ("" if pred.converged else
                                              f"predictor not converged (miss {pred.miss_mps:.2e} m/s)")
            except ValueError as exc:
                pred, ok, reason = None, False, f"predictor failed: {exc}"
            ms = (time.perf_counter() - t0) * 1e3
            if pred is None:
                if self._pred is None:
                    return GuidanceOutput(phase=Phase.FAULT, reason=reason, plan_id=self.plan_id,
                                          direction_eci=self._last_dir.copy())
                # keep flying the last prediction, frozen
                self._frozen_t = self._pred_state[0]
                self._cutoff_s = self._pred_state[0] + self._pred.t_go_s
            else:
                self._pred, self._pred_state = pred, (t_s, r.copy(), v.copy())
                self.plan_id += 1
                self._set_ei(pred, t_s)
                if pred.t_go_s <= self.settings.freeze_tgo_s:
                    self._frozen_t, self._cutoff_s = t_s, t_s + pred.t_go_s
            solved = (ok, reason, 0 if pred is None else pred.iterations, ms)
        pred, (tp, _, _) = self._pred, self._pred_state
        remaining = (self._cutoff_s - t_s) if self._frozen_t is not None else pred.t_go_s
        if m - veh.mass_flow_kgps * max(remaining, 0.0) < veh.dry_mass_kg:
            remaining = max(0.0, (m - veh.dry_mass_kg) / veh.mass_flow_kgps)
        if remaining <= 1e-9:
            self._burn_over = True
            return self._output(t_s, Phase.FINAL_COAST, on=False, solved=solved)
        dt = min(HOLD_S, remaining)
        self._last_dir = pred.direction(t_s - tp + 0.5 * dt)
        if remaining <= HOLD_S:
            self._burn_over = True       # the cutoff happens inside this interval
        return self._output(t_s, Phase.BURN, on=True, switch=(remaining if remaining <= HOLD_S else -1.0),
                            solved=solved, arcs=[("burn", 0.0, remaining),
                                                 ("coast", remaining, pred.coast_s)],
                            burn_to_go=remaining)

    # --- outputs --------------------------------------------------------------------------
    def _set_ei(self, pred: BurnPrediction, t_burn_start_s):
        assert self.target is not None                 # predictions follow a targeting
        t_ei = t_burn_start_s + pred.t_go_s + pred.coast_s
        self._ei_abs = ei_conditions(pred.r_ei_m, pred.v_ei_mps, t_ei, t_ei, self.config, self.target.site_unit)

    def _output(self, t_s, phase, on, switch=-1.0, solved=None, arcs=(), burn_to_go=0.0):
        ei = self._ei_abs.shifted(t_s) if self._ei_abs is not None else None
        ok, reason, iters, ms = solved if solved is not None else (True, "", 0, 0.0)
        return GuidanceOutput(
            engine_on=on, direction_eci=self._last_dir.copy(), switch_after_s=float(switch), valid=True,
            phase=phase, converged=ok, reason=reason, iterations=iters, solve_time_ms=ms, plan_id=self.plan_id,
            arcs=list(arcs), ei=ei, burn_time_to_go_s=burn_to_go,
            propellant_to_go_kg=burn_to_go * self.config.vehicle.mass_flow_kgps)

    def _plan(self, tgt: ShuttleTarget, t_s, ms) -> Plan:
        """The first targeting as a planning.Plan (coast, burn, coast) for reports."""
        veh, p = self.config.vehicle, tgt.prediction
        lead = tgt.t_ig_s - t_s
        plan = Plan(tgt.converged, tgt.reason, "CBC", "line", t_s,
                    arcs=[Arc("coast", 0.0, lead), Arc("burn", lead, p.t_go_s),
                          Arc("coast", lead + p.t_go_s, p.coast_s)],
                    burn_time_s=p.t_go_s, propellant_kg=p.t_go_s * veh.mass_flow_kgps,
                    iterations=tgt.iterations, solve_time_ms=ms, manual_coast_s=0.0,
                    target_unit=tgt.site_unit.copy(), mass_kg=tgt.mass_kg)
        plan.delta_v_mps = veh.delta_v_mps(tgt.mass_kg, tgt.mass_kg - plan.propellant_kg)
        plan.ei = None if self._ei_abs is None else self._ei_abs.shifted(t_s)
        return plan

