"""`--sequence auto`: every candidate sequence planned for one opportunity, the least
propellant among the usable ones (docs/usable_ei.md)."""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..budget import Budget, BudgetExceeded
from ..config import GuidanceConfig
from ..interfaces import require_state
from ..sequences import AUTO_CANDIDATES, sequence
from ..solution import Plan
from .opportunities import Opportunity
from .outer_loop import (
    degenerate_final_coast,
    plan_deorbit,
    ranked_opportunities,
    reachable_site,
    watchdog_fault,
)


def plan_auto(t_s, r_m, v_mps, mass_kg, config: GuidanceConfig, budget: Budget | None = None,
              opportunity: Opportunity | None = None) -> Plan:
    """`--sequence auto`: plan every candidate sequence, drop the invalid ones (not
    converged, below-floor pass, propellant) and those that break an operational EI
    constraint (ei_constraints: range window, minimum final coast, floor; crossrange),
    keep the least propellant. The returned plan carries every candidate's numbers in
    `candidates`, with `dropped` saying why a candidate was not chosen. When no candidate
    meets every constraint the least-propellant converged one is returned, not usable,
    with its reasons (and a note). The candidates share one budget
    (default: config.first_plan_budget() per candidate). Every candidate is planned for the
    same opportunity (`opportunity`, or the policy's ranked ones in turn until one has a
    usable candidate), so auto compares sequences, never passes. A sequence ending in a burn
    (which ends at EI) is not planned when a minimum final coast forbids it, nor is BCBC's
    zero-coast bound (BCB) then."""
    t_start = time.perf_counter()
    require_state(r_m, v_mps, mass_kg, config)
    r, v = np.asarray(r_m, float), np.asarray(v_mps, float)
    reachable_site(t_s, r, v, config)
    if budget is None:
        first = config.first_plan_budget()
        budget = Budget(first.wall_s * len(AUTO_CANDIDATES), first.max_iterations * len(AUTO_CANDIDATES),
                        "the first plan (auto)")
    try:
        opps, why = ([opportunity], "") if opportunity is not None else ranked_opportunities(t_s, r, v, mass_kg, config, budget)
    except BudgetExceeded as exc:
        return watchdog_fault(Plan(False, str(exc), "auto", config.targets.name, t_s), budget, t_start)
    best = None
    for opp in opps:
        best = _auto_at(t_s, r, v, mass_kg, config, budget, opp)
        if best.usable or budget.exceeded:
            break
    if best is None:
        best = Plan(False, why, "auto", config.targets.name, t_s)
    best.solve_time_ms = (time.perf_counter() - t_start) * 1e3
    return watchdog_fault(best, budget, t_start)


def _auto_at(t_s, r_m, v_mps, mass_kg, config, budget, opp) -> Plan:
    """plan_auto's candidates for one opportunity (None: the thesis's rule)."""
    cands: list[dict] = []
    best: Plan | None = None
    fallback: Plan | None = None
    plans: dict[str, Plan] = {}
    for seq in AUTO_CANDIDATES:
        p = None
        bound = sequence(seq).bound
        if sequence(seq).ends_with_burn and config.ei_constraints.min_final_coast_s > 0:
            # its last burn ends at EI, which the minimum final coast forbids: never usable
            p = Plan(False, f"{seq} ends its last burn at EI: engine off less than "
                     f"{config.ei_constraints.min_final_coast_s:.0f} s before EI (not planned)",
                     seq, config.targets.name, t_s, mass_kg=mass_kg)
        elif bound is not None and plans.get(bound) is not None and plans[bound].converged:
            # skip the costly BCBC search when the BCB optimum already rules out a final coast
            p = degenerate_final_coast(t_s, r_m, v_mps, mass_kg, config, seq, shorter=replace(plans[bound]),
                                       budget=budget)
        if p is None:
            p = plan_deorbit(t_s, r_m, v_mps, mass_kg, config, sequence=seq, budget=budget, opportunity=opp,
                             degenerate=config.ei_constraints.min_final_coast_s <= 0)
        plans[seq] = p
        if not p.converged:
            dropped = p.reason or "not converged"
        elif not p.usable:
            dropped = "; ".join(p.usability.reasons) if p.usability else "no usability verdict"
        else:
            dropped = ""
        cands.append({"sequence": seq, "converged": p.converged, "reason": p.reason,
                      "flown_as": p.sequence, "note": p.note, "usable": p.usable, "dropped": dropped,
                      "burn_time_s": p.burn_time_s, "propellant_kg": p.propellant_kg,
                      "delta_v_mps": p.delta_v_mps, "manual_coast_s": p.manual_coast_s,
                      "ei_range_rad": p.ei.range_angle_rad if p.ei is not None else float("nan"),
                      "solve_time_ms": p.solve_time_ms})
        if p.converged and (fallback is None or p.propellant_kg < fallback.propellant_kg):
            fallback = p
        if p.usable and (best is None or p.propellant_kg < best.propellant_kg):
            best = p
    if best is None and fallback is not None:
        best = fallback
        best.note = ((best.note + "; ") if best.note else "") + \
            "no candidate sequence meets every EI constraint: " + "; ".join(
                f"{c['sequence']}: {c['dropped']}" for c in cands)
    if best is None:
        why = "no candidate sequence gives a valid plan"
        if budget.exceeded:
            why += f" ({budget.exceeded})"
        best = Plan(False, why, "auto", config.targets.name, t_s)
    best.candidates = cands
    best.opportunity = opp
    return best
