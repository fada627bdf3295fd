"""Plans from a state (thesis Sec. 3.4): the target point, the manual coast, the search of
the crossrange window (search.py) or of one opportunity (opportunities.py), the J2-aware
plan, degenerate final coasts (`--sequence auto` is auto.py)."""
from __future__ import annotations

import math
import time
from dataclasses import replace

from ..budget import Budget, BudgetExceeded
from ..config import GuidanceConfig
from ..errors import PlanError
from ..interfaces import require_state
from ..kepler import coast_si, eccentricity, orbital_period_s
from ..perturbed import coast_j2
from ..sequences import sequence
from ..site import closest_crossrange, plane_intersections
from ..solution import Plan
from .ei_window import (
    PIN_MARGIN_RAD,
    bound_for,
    boundary_plans,
    lengthen_final_coast,
    pin_j2,
    pin_value,
    pinnable,
    pinned_plans,
    slide_until,
)
from .opportunities import Opportunity, list_opportunities, ranked, search_span
from .search import (
    first_plan,
    refine_burn_start,
    search_circular,
    search_marching,
    seeded_first_plan,
    window_grid,
)
from .solver import Solver
from .validity import acceptable, usable_for_search

J2_CROSSRANGE_MARGIN_M = 5e3
J2_WINDOW_NEAR_RAD = 0.05   # a failed J2 solve of a free plan this near a window bound: try it held there
GRID_MARGIN_M = 500e3      # off a circle: the predicted crossrange window widened by this (its edges)
OTHER_POINT_RATIO = 1.1     # constrained / free burn above this: also search the other target point
N_RUNNERS_UP = 3            # the search's next-best plans kept for a J2-aware plan whose J2 solve fails
RUNNER_UP_SEPARATION_S = 120.0   # their ignitions this far from each other's and from the best's
RUNNER_UP_RATIO = 1.2       # and their burns at most this times the best's
OPPORTUNITY_HORIZON_S = 86400.0   # the opportunities a policy chooses among: EI within this
MAX_OPPORTUNITIES_TRIED = 3       # ranked opportunities planned in turn until one is usable


def choose_target(t_s, r_m, v_mps, config: GuidanceConfig, other: bool = False):
    """The targeted point 1_HAC (thesis selection rule) and its site-arrival time t_k."""
    mu = config.profile.mu_m3ps2
    p1, p2 = plane_intersections(r_m, v_mps, config.site, config.profile, t_s, mu)
    first = p1 if (p1.vehicle_time_s - t_s) < (p1.site_time_s - t_s) else p2
    if other:
        first = p2 if first is p1 else p1
    return first

def reachable_site(t_s, r, v, config: GuidanceConfig):
    """PlanError in one line when the landing site never comes within the crossrange limit
    of the orbit plane (orbit inclination too far below the site latitude)."""
    inc_deg, gap = closest_crossrange(r, v, config.site)
    closest_m = gap * config.profile.r_ref_m
    if closest_m > config.limits.crossrange_tol_m:
        raise PlanError(f"unreachable landing site: orbit inclination {inc_deg:.2f} deg, site {config.site.name} "
                        f"latitude {config.site.lat_deg:.2f} deg, closest crossrange {closest_m / 1e3:.0f} km "
                        f"> limit {config.limits.crossrange_tol_m / 1e3:.0f} km")


def plan_deorbit(t_s, r_m, v_mps, mass_kg, config: GuidanceConfig, sequence: str | None = None,
                 budget: Budget | None = None, opportunity: Opportunity | None = None,
                 degenerate: bool = True) -> Plan:
    """Full plan from a state (thesis Sec. 3.4, improved): pick the target point by the
    thesis rule and start from its manual coast (whole orbits); then, instead of taking
    the first 5-s search step that meets the crossrange tolerance, solve on a grid of
    burn-start times across the whole window in which the EI crossrange is within
    tolerance (each warm-started from its neighbour rotated along the orbit) and keep the
    least burn time. If none is acceptable try the other point, then wider burn-time
    bounds; the other point is also tried when the EI constraints made the first point's
    plan OTHER_POINT_RATIO costlier than its free optimum (the cheaper is kept). With the EI
    constraints (docs/usable_ei.md) plans outside the range window are moved onto its bound,
    short final coasts lengthened, and off a circle the crossrange boundary searched. Returns
    the plan from the state at the end of the manual coast.

    Raises PlanError for a state check_state rejects and for a geometry that cannot reach
    the site (reachable_site); every other failure is a not-converged plan with its reason.
    All solves share `budget` (default: config.first_plan_budget()); when it runs out the
    plan is not converged with reason "budget exceeded: ...".

    With an opportunity policy other than `thesis` (guidance.opportunity) the search covers
    one opportunity (planning/opportunities.py): `opportunity`, or else those the policy
    ranks, in turn until one gives a usable plan (Plan.opportunity says which).

    `degenerate`: a …BCBC request with no positive final coast may return its zero-coast
    bound (degenerate_final_coast); plan_auto turns that off when a minimum final coast
    makes the bound unusable.
    """
    r, v = require_state(r_m, v_mps, mass_kg, config)
    t_start = time.perf_counter()
    seq = sequence or config.sequence
    reachable_site(t_s, r, v, config)
    if budget is None:
        budget = config.first_plan_budget()
    try:
        opps, why = ([opportunity], "") if opportunity is not None else ranked_opportunities(t_s, r, v, mass_kg, config, budget)
        plan = None
        for opp in opps:
            if config.gravity == "j2":
                plan = plan_j2(t_s, r, v, mass_kg, config, seq, t_start, budget, opp, degenerate)
            else:
                plan = _plan_kepler(t_s, r, v, mass_kg, config, seq, t_start, budget, opp, degenerate)
            plan.opportunity = opp
            if plan.usable or opp is None:
                break
        if plan is None:
            plan = Plan(False, why, seq, config.targets.name, t_s, mass_kg=mass_kg)
    except BudgetExceeded as exc:
        plan = Plan(False, str(exc), seq, config.targets.name, t_s, mass_kg=mass_kg)
    return watchdog_fault(plan, budget, t_start)


def ranked_opportunities(t_s, r, v, mass_kg, config, budget):
    """The opportunities the policy would fly, in its order ([None]: the thesis's rule), and
    when there is none, why."""
    policy = config.opportunity_policy
    if policy.kind == "thesis":
        return [None], ""
    every = list_opportunities(t_s, r, v, mass_kg, config, OPPORTUNITY_HORIZON_S, budget)
    out = ranked(every, policy)[:MAX_OPPORTUNITIES_TRIED]
    if out:
        return out, ""
    reasons = sorted({o.reason for o in every if o.reason})
    return [], (f"no usable opportunity for guidance.opportunity {config.opportunity} within "
                f"{OPPORTUNITY_HORIZON_S / 3600:.0f} h ({len(every)} listed"
                + (": " + "; ".join(reasons) if reasons else "") + ")")


def watchdog_fault(plan: Plan, budget: Budget, t_start: float) -> Plan:
    """`plan`, or when the request's watchdog fired anywhere in it (even inside a solve the
    search then passed over) a failed plan saying so: what the search had found by then
    depends on the machine's load, so it is never returned (budget.py)."""
    if budget.watchdog_fired:
        plan = Plan(False, budget.exceeded, plan.sequence, plan.targets, plan.t0_s, mass_kg=plan.mass_kg,
                    candidates=plan.candidates, watchdog=True)
    if plan.reason.startswith("budget exceeded") or plan.watchdog:
        plan.iterations = budget.iterations
        plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
    return plan


def _plan_kepler(t_s, r, v, mass_kg, config, seq, t_start, budget, opp: Opportunity | None = None,
                 degenerate: bool = True):
    """plan_deorbit with Keplerian guidance (the search; see plan_deorbit): over both target
    points' first windows (the thesis's rule), or over the burn starts of one opportunity."""
    mu = config.profile.mu_m3ps2
    lim = config.limits
    P = orbital_period_s(r, v, mu)
    last, total_iters = None, 0
    circular = eccentricity(r, v, mu) < 1e-4
    searched: dict[bool, tuple] = {}                   # per target point: (solver, plans); bmax only filters them
    held = None                     # the first point's constrained plan while the other is tried
    others = (False, True) if opp is None else (False,)
    for widen in (1.0, 1.5, 2.5):
        bmax = lim.burn_time_max_s * widen
        for other in others:
            budget.check()
            if other and circular and not searched[False][1]:
                searched[True] = searched[False]     # on a circle no start converged for either point
            if other not in searched:
                end = None
                if opp is None:
                    pt = choose_target(t_s, r, v, config, other)
                    t_k = pt.site_time_s - t_s
                    c0 = max((math.floor(t_k / P) - 1) * P, 0.0)
                else:
                    pt = plane_intersections(r, v, config.site, config.profile, t_s, mu)[opp.point]
                    c0, end = search_span(opp, t_s, P)
                solver = Solver(config, seq, pt.unit, budget=budget)
                seed = seeded_first_plan(solver, opp, t_s, r, v, mass_kg) if opp is not None and not circular else None
                seeded = seed is not None and seed.converged
                first = seed if seed is not None and seeded else first_plan(solver, t_s, r, v, mass_kg, c0, P, circular)
                total_iters += first.iterations
                last = first
                plans = []
                if first.converged:
                    # off a circle the search only seeds each revolution's local optimum:
                    # the leading coast (CBC) or the burn start (refined after) is optimised
                    grid = window_grid(first, c0, t_s, config, pt.unit, P, spacing_s=150.0 if circular else P / 8,
                                       margin_m=0.0 if circular else GRID_MARGIN_M, end_s=end)
                    if circular:
                        plans = search_circular(solver, first, grid, t_s, r, v, mass_kg, mu)
                    else:
                        plans = search_marching(solver, first, grid, t_s, r, v, mass_kg, mu, seq, seeded=seeded)
                    total_iters += sum(p.iterations for p in plans)
                    if pinnable(config):
                        # the window's active bound: plans near it re-solved with Θ_EI held there
                        pinned = pinned_plans(solver, [p for p in plans if acceptable(p, lim, lim.burn_time_max_s * 2.5)],
                                              t_s, r, v, mu)
                        total_iters += sum(p.iterations for p in pinned)
                        plans = plans + pinned
                    ok = _search_filter(config, lim.burn_time_max_s * 2.5)
                    longer = lengthen_final_coast(solver, plans, ok, t_s, r, v, mu)
                    total_iters += sum(p.iterations for p in longer)
                    plans = plans + longer
                    if not circular:
                        # a coarse grid: the optimum on the crossrange (or window) boundary
                        edge = boundary_plans(solver, plans, ok, t_s, r, v, mu)
                        total_iters += sum(p.iterations for p in edge)
                        plans = plans + edge
                if opp is not None:
                    plans = [p for p in plans if in_opportunity(p, opp, P)]
                searched[other] = (solver, plans)
            solver, plans = searched[other]
            best = None
            for plan in plans:
                if acceptable(plan, lim, bmax) and usable_for_search(plan, config) and (
                        best is None or plan.burn_time_s < best.burn_time_s - 1e-6):
                    best = plan
            pinned_best = best is not None and best._inner is not None and best._inner.range_pin_rad is not None
            if best is not None and (not circular or pinned_best) and sequence(seq).starts_with_burn:
                # (a pinned EI breaks a circle's symmetry: the burn start matters again)
                ref = refine_burn_start(solver, best, t_s, r, v, mass_kg, mu)
                total_iters += ref.iterations
                if acceptable(ref, lim, bmax) and usable_for_search(ref, config) and ref.burn_time_s < best.burn_time_s \
                        and in_opportunity(ref, opp, P):
                    best = ref
            if best is not None and sequence(seq).coast_first:
                # the grid took one coast step per point: finish the coast optimisation
                rc, vc = coast_si(r, v, best.manual_coast_s, mu)
                pol = solver.solve(best.t0_s, rc, vc, mass_kg, warm=best, coast_steps=15)
                total_iters += pol.iterations
                if acceptable(pol, lim, bmax) and usable_for_search(pol, config) and \
                        pol.burn_time_s <= best.burn_time_s + 1e-9 and in_opportunity(pol, opp, P):
                    pol.manual_coast_s = best.manual_coast_s
                    best = pol
            if best is not None:
                best.iterations = total_iters
                best.runners_up = runners_up(best, plans, _search_filter(config, bmax))
                best.solve_time_ms = (time.perf_counter() - t_start) * 1e3
                if best.sequence != seq and not best.note:
                    best.note = (f"{seq} has no solution with a positive final coast: its zero-coast bound "
                                 f"{best.sequence} (S/q at EI = {solver.end_switching(best):+.4f})")
                free = min((p.burn_time_s for p in plans if acceptable(p, lim, bmax)), default=math.inf)
                if not other and held is None and pinnable(config) and best.burn_time_s > OTHER_POINT_RATIO * free:
                    # the EI constraints made this opportunity costly: the other target point's
                    # geometry may put the window where this one's cheap burn is
                    held = best
                    continue
                if held is not None and held.burn_time_s <= best.burn_time_s:
                    best = held
                return best
        if held is not None:
            return held
    if sequence(seq).bound is not None and degenerate:
        deg = degenerate_final_coast(t_s, r, v, mass_kg, config, seq, budget=budget, opportunity=opp)
        if deg is not None:
            deg.solve_time_ms = (time.perf_counter() - t_start) * 1e3
            return deg
    budget.check()       # a nested plan that ran out of budget: say so, not "no plan meets ..."
    if last is None:
        last = Plan(False, "no plan", seq, config.targets.name, t_s)
    # the cheapest plan that met the crossrange tolerance and burn-time bounds but an EI
    # constraint not: say which (e.g. a final coast the EI conditions fix below the minimum)
    near = [p for _, plans in searched.values() for p in plans
            if acceptable(p, lim, lim.burn_time_max_s * 2.5) and not usable_for_search(p, config)]
    if near:
        cheapest = min(near, key=lambda p: (len(p.usability.reasons), p.burn_time_s))
        cheapest.converged = False
        cheapest.reason = ("no plan meets every EI constraint; the least-burn plan that meets the crossrange "
                           f"tolerance ({cheapest.burn_time_s:.1f} s) breaks: "
                           + "; ".join(cheapest.usability.reasons))
        cheapest.solve_time_ms = (time.perf_counter() - t_start) * 1e3
        return cheapest
    last.converged = False
    last.reason = (last.reason + "; " if last.reason else "") + \
        ("no plan meets the crossrange tolerance, burn-time bounds and EI range window"
         if pinnable(config) else "no plan meets the crossrange tolerance and burn-time bounds")
    last.solve_time_ms = (time.perf_counter() - t_start) * 1e3
    return last

def in_opportunity(plan, opp: Opportunity | None, period_s: float) -> bool:
    """The plan's EI is in the opportunity's revolution (within half a period of its estimate)."""
    if opp is None:
        return True
    return plan.converged and plan.ei is not None and abs(plan.t0_s + plan.ei.time_s - opp.ei_time_s) < 0.5 * period_s


def _ignition_s(plan):
    return plan.t0_s + next((a.start_s for a in plan.arcs if a.kind == "burn"), 0.0)


def runners_up(best, plans, ok):
    """The search's next-best plans that `ok` accepts, at other burn starts (ignitions
    RUNNER_UP_SEPARATION_S apart, burns within RUNNER_UP_RATIO of the best's), cheapest
    first, at most N_RUNNERS_UP: what plan_j2 makes J2-aware when the best's J2 solve fails."""
    out = []
    taken = [_ignition_s(best)]
    for p in sorted((p for p in plans if p.converged and p.arcs and ok(p)), key=lambda p: p.burn_time_s):
        if len(out) == N_RUNNERS_UP or p.burn_time_s > RUNNER_UP_RATIO * best.burn_time_s:
            break
        ti = _ignition_s(p)
        if all(abs(ti - t) > RUNNER_UP_SEPARATION_S for t in taken):
            out.append(p)
            taken.append(ti)
    return out


def _search_filter(config, bmax):
    """Plans the search accepts: crossrange, burn-time bound and the EI constraints."""
    def ok(p):
        return acceptable(p, config.limits, bmax) and usable_for_search(p, config)
    return ok


def plan_j2(t_s, r, v, mass_kg, config, seq, t_start, budget=None, opp: Opportunity | None = None,
            degenerate: bool = True):
    """J2-aware outer loop: search with the Keplerian model, fly its manual coast with J2
    and make the chosen plan J2-aware from there. The Keplerian search does not see the
    nodal regression over the manual coast, so when the J2 plan's EI crossrange exceeds the
    tolerance the search is repeated with the tolerance tightened by J2's change of the
    crossrange (and a margin), at most three times. When the best plan's J2 solve fails,
    the search's runners-up (other burn starts) are made J2-aware in turn."""
    tol = config.limits.crossrange_tol_m
    kcfg = replace(config, gravity="kepler")
    iters = 0
    for _ in range(4):
        kep = plan_deorbit(t_s, r, v, mass_kg, kcfg, seq, budget=budget, opportunity=opp, degenerate=degenerate)
        iters += kep.iterations
        if not kep.converged:
            kep.iterations = iters
            return kep
        plan, src = j2_aware(t_s, r, v, mass_kg, config, kcfg, kep, budget), kep
        iters += plan.iterations
        for runner in ([] if plan.converged else kep.runners_up):
            # the best's J2 solve failed (circular-17, BC: the J2 offset moves its EI out of
            # the window, onto the clamp of the targeting functions): the next-best burn starts
            budget.check()
            alt = j2_aware(t_s, r, v, mass_kg, config, kcfg, runner, budget)
            iters += alt.iterations
            if alt.usable:
                plan, src = alt, runner
                break
        plan.note = kep.note
        plan.iterations = iters
        plan.solve_time_ms = (time.perf_counter() - t_start) * 1e3
        if not plan.converged or plan.ei["crossrange_km"] * 1e3 <= tol:
            return plan
        assert plan.ei is not None and src.ei is not None        # converged plans
        shift = (plan.ei["crossrange_km"] - src.ei["crossrange_km"]) * 1e3     # J2's change of the crossrange
        tighter = min(kcfg.limits.crossrange_tol_m, tol - shift) - J2_CROSSRANGE_MARGIN_M
        if tighter <= 0:
            break
        kcfg = replace(kcfg, limits=replace(kcfg.limits, crossrange_tol_m=tighter))
    plan.converged = False
    plan.reason = (f"J2 EI crossrange {plan.ei['crossrange_km']:.1f} km exceeds the tolerance "
                   f"{tol / 1e3:.0f} km after re-searching with a tightened tolerance")
    return plan

def j2_aware(t_s, r, v, mass_kg, config, kcfg, kep, budget):
    """The Keplerian plan `kep` made J2-aware: its manual coast flown with J2 and the plan
    solved warm from it; held on the window bound when J2 moves its EI out of the window
    or the free J2 solve fails near a bound (j2_window_pin, j2_pinned)."""
    mu = config.profile.mu_m3ps2
    seq, manual = j2_sequence(kep.sequence), kep.manual_coast_s
    if seq != kep.sequence and kep._inner is not None:
        manual = kep._inner.t0_s - t_s          # the leading coast too, flown with J2
    rc, vc = coast_j2(r, v, manual, mu)
    solver = Solver(config, seq, kep.target_unit, budget=budget)
    plan = solver.solve(t_s + manual, rc, vc, mass_kg, warm=kep)
    budget.check()
    plan.manual_coast_s = manual
    pin = kep._inner.range_pin_rad if kep._inner is not None else None
    if pin is None:
        pin = j2_window_pin(config, kep, plan)
    if pin is not None:
        alt = j2_pinned(t_s, r, v, mass_kg, config, kcfg, kep, pin)
        plan.iterations += alt.iterations
        edge = on_window_edge(plan, config)
        if alt.converged and (not plan.converged or edge or _j2_rank(alt, config) < _j2_rank(plan, config)):
            alt.iterations = plan.iterations
            plan = alt
    return plan


def j2_sequence(seq: str) -> str:
    """The sequence a J2-aware plan is solved as: a coast-first one (CBC) without its leading
    coast, which the Keplerian search optimised and which is then flown with J2 as part of
    the manual coast, so that the plan starts at ignition with its J2 offset and predicts
    the burn that is flown (a CBC plan whose leading coast was a Keplerian arc got its J2
    correction only at ignition: circular-14, J2-J4 plant, 148.9 s planned, 194.5 s flown)."""
    return sequence(seq).inner


def _j2_rank(plan, config):
    """Order of the J2-aware alternatives: Θ_EI in the window (1e-6 rad) first, then burn time."""
    inside = plan.ei is not None and config.ei_constraints.in_window(plan.ei.range_angle_rad, 1e-6)
    return (not inside, plan.burn_time_s)


def on_window_edge(plan, config):
    """The window bound a free converged plan's Θ_EI lies within PIN_MARGIN_RAD of (inside),
    or None: on the kink of the targeting functions there (they clamp at the window's
    bounds), where the closed loop's re-solves chatter and can fall onto the other side
    (circular-11, J2-J4 plant: free at 1.39989 rad, 207.7 s planned, 657 s flown); such a
    plan is held PIN_MARGIN_RAD inside instead, as a plan outside the window is."""
    if not (pinnable(config) and plan.converged and plan.ei is not None and plan._inner is not None
            and plan._inner.range_pin_rad is None):
        return None
    c, th = config.ei_constraints, plan.ei.range_angle_rad
    for bound in (c.ei_range_max_rad, c.ei_range_min_rad):
        if abs(th - bound) < PIN_MARGIN_RAD and c.in_window(th):
            return bound
    return None


def j2_window_pin(config, kep, plan):
    """Where to hold Θ_EI when the Keplerian plan is free inside the window but J2 moves the
    EI out of it, or the J2-aware solve of the plan does not converge while its Keplerian
    Θ_EI is within J2_WINDOW_NEAR_RAD of a bound (circular-3, Set 3, standard: Kepler 1.397 rad,
    J2 1.412 rad; its BC's J2 solve fails): the violated (or nearest) bound's pin value, or None."""
    if not pinnable(config) or kep.ei is None:
        return None
    c = config.ei_constraints
    if plan.converged:
        bound = bound_for(plan.ei.range_angle_rad, c) or on_window_edge(plan, config)
    else:
        th = kep.ei.range_angle_rad
        gaps = ((c.ei_range_max_rad - th, c.ei_range_max_rad), (th - c.ei_range_min_rad, c.ei_range_min_rad))
        gap, bound = min(gaps)
        if not (math.isfinite(th) and gap < J2_WINDOW_NEAR_RAD):
            bound = None
    return None if bound is None else pin_value(bound, c)


def j2_pinned(t_s, r, v, mass_kg, config, kcfg, kep, pin):
    """A J2-aware plan with Θ_EI at the window bound `pin` from the pinned Keplerian plan
    `kep`. J2 moves the EI, and holding Θ_EI at a fixed burn start is costly (see
    ei_window.slide_to_bound), while a J2-aware free solve started at the bound may fall
    onto the other branch of the targeting functions. So the free Keplerian plan is slid
    to Θ_EI = pin + offset outside the window, made J2-aware there (free), slid back along
    its manual coast until its Θ_EI is at the bound, and pinned (ei_window.pin_j2)."""
    mu = config.profile.mu_m3ps2
    ksolver = Solver(kcfg, kep.sequence, kep.target_unit)
    solver = Solver(config, j2_sequence(kep.sequence), kep.target_unit)
    c = config.ei_constraints
    bound = c.ei_range_max_rad if pin > 0.5 * (c.ei_range_min_rad + c.ei_range_max_rad) else c.ei_range_min_rad
    side = 1.0 if bound == c.ei_range_max_rad else -1.0
    rk, vk = coast_si(r, v, kep.manual_coast_s, mu)
    kfree = ksolver.solve(t_s + kep.manual_coast_s, rk, vk, mass_kg, warm=kep, quick=True, coast_steps=0,
                          range_pin_rad=None)
    last = Plan(False, "no J2-aware plan on the window bound", kep.sequence, config.targets.name, t_s)
    if not kfree.converged:
        return last
    kfree.manual_coast_s = kep.manual_coast_s
    for off in (0.05, 0.2):
        k2 = slide_until(ksolver, kfree, lambda p: p.ei.range_angle_rad, bound + side * off, t_s, r, v, mu, 0.01)
        if k2 is None:
            continue
        m_k = k2.t0_s - t_s
        rc, vc = coast_j2(r, v, m_k, mu)
        free = solver.solve(t_s + m_k, rc, vc, mass_kg, warm=k2, range_pin_rad=None)
        if not free.converged:
            continue
        free.manual_coast_s = m_k
        out = pin_j2(solver, free, pin, t_s, r, v, mu, coast_j2)
        if out.converged:
            return out
        last = out
    return last


def degenerate_final_coast(t_s, r, v, mass_kg, config, seq="BCBC", shorter: Plan | None = None,
                           budget: Budget | None = None, opportunity: Opportunity | None = None):
    """When `seq` (…BC) has no solution with a positive final coast: its optimum lies on
    the bound of a zero final coast, i.e. it is the plan without that coast (BCB), if the
    switching function there says the engine should still be on at EI. Returns that plan
    with a note, or None."""
    short = sequence(seq).bound
    if short is None:
        raise ValueError(f"{seq} has no zero-final-coast bound")
    if shorter is None:
        shorter = plan_deorbit(t_s, r, v, mass_kg, config, short, budget=budget, opportunity=opportunity)
    if not shorter.converged:
        return None
    s_f = Solver(config, short, shorter.target_unit).end_switching(shorter)
    if s_f < 0:
        return None
    shorter.note = (f"{seq}: no solution with a positive final coast; its optimum is the bound of a zero "
                    f"final coast, the {short} plan (S/q at EI = {s_f:+.3g} >= 0: the engine should still be on)")
    return shorter
