"""The outer loop's search over burn-start times across the crossrange window (thesis Sec.
3.4, improved): a first converged plan, the window grid, warm chains along it, and the
burn-start refinement."""
from __future__ import annotations

import math

import numpy as np

from ..kepler import coast_si, time_to_periapsis_s
from ..sequences import sequence
from ..site import site_crossrange_rad
from ..solution import Plan
from .warm_start import shifted


def _check(solver):
    """Stop the search (BudgetExceeded, caught by plan_deorbit) once its budget is spent."""
    if solver.budget is not None:
        solver.budget.check()


def first_plan(solver, t_s, r, v, mass_kg, c0, period, circular):
    """A first converged plan from a burn start at or after c0 (some starts do not
    converge cold). On an elliptic orbit the starts are tried nearest the periapsis first
    (with the EI speed constrained the optimal deorbit point is near perigee, thesis
    Sec. 5.3), all with cheap cold solves before four with the costly continuation."""
    mu = solver.config.profile.mu_m3ps2
    ks = list(range(8))
    if not circular:
        rc, vc = coast_si(r, v, c0, mu)
        t_peri = time_to_periapsis_s(rc, vc, mu, period)
        ks.sort(key=lambda k: abs(((k * period / 8 - t_peri + 0.5 * period) % period) - 0.5 * period + period / 16))
    first = None
    for cheap, tries in ((True, ks), (False, ks[:4])):
        for k in tries:
            _check(solver)
            c1 = c0 + k * period / 8
            rc, vc = coast_si(r, v, c1, mu)
            plan = solver.solve(t_s + c1, rc, vc, mass_kg, cheap=cheap)
            plan.manual_coast_s = c1
            if first is not None:
                plan.iterations += first.iterations
            first = plan
            if plan.converged:
                return first
    return first

def seeded_first_plan(solver, opp, t_s, r, v, mass_kg):
    """The search's first plan from the opportunity's template (Opportunity.seed, the exact
    Keplerian BC plan of this revolution from the listing's state): solved warm there, free,
    for BC and CBC (whose inner part is a BC), instead of the cold solves of
    first_plan. None without a seed, for other sequences or a seed before t_s.
    Used off a circle (search_marching follows the seed's branch out from its optimum);
    on a circle the warm chain of search_circular from a seed follows another branch than
    from the cold first plan and found dearer plans (circular-1, Set 3; docs/opportunities.md)."""
    seed = opp.seed
    if seed is None or not sequence(solver.sequence).seeded or seed.t0_s < t_s:
        return None
    c = seed.t0_s - t_s
    rc, vc = coast_si(r, v, c, solver.config.profile.mu_m3ps2)
    plan = solver.solve(t_s + c, rc, vc, mass_kg, warm=seed, quick=True, range_pin_rad=None, final_coast_s=None)
    plan.manual_coast_s = c
    return plan

COLD_EVERY = 4          # the circular search's cold solves: every this many grid points
SAME_BRANCH_RATIO = 1e-4    # a cold plan this close in burn time to the chain's is the same plan


def search_circular(solver, first, grid, t_s, r, v, mass_kg, mu):
    """Plans at each burn start of the grid, each warm-started from its neighbour rotated
    along the orbit (exact on a circular orbit), one coast step each; where that fails
    (a kink of the targeting functions in between), by continuation, then a cheap cold
    solve. The warm chain follows one branch of solutions, and where the targeting
    functions allow a steep and a shallow EI the two branches differ by up to 45 % in burn
    time (circular-1, Set 3, thesis profile: 378 s against 261 s), so every COLD_EVERY-th
    point (and the last) also gets a cheap cold solve; both are candidates, and when the
    cold plan is another, shorter branch the chain goes on from it and that branch is
    followed back (warm) to the previous cold point, so its cheap stretch between the
    samples is not missed; so is a cold plan where the chain broke (a new regime). (Only
    sets 1 and 3 have EI conditions that depend on the range angle.)"""
    two_branches = solver.config.targets.set.two_branches
    plans, prev = [], first
    last_cold = -1

    def warm_at(p, c):
        rc, vc = coast_si(r, v, c, mu)
        q = solver.solve(t_s + c, rc, vc, mass_kg, warm=shifted(p, t_s + c - p.t0_s), quick=True)
        if not q.converged:
            w = solver.march(p, t_s + c)
            if w is not None:
                q = solver.solve(t_s + c, rc, vc, mass_kg, warm=w, quick=True)
        q.manual_coast_s = c
        return q

    def back_from(p, i):
        """p's branch followed back over the points since the previous cold solve."""
        for j in range(i - 1, max(i - COLD_EVERY, -1), -1):
            _check(solver)
            q = warm_at(p, grid[j])
            if not q.converged:
                break
            plans.append(q)
            p = q

    for i, c in enumerate(grid):
        _check(solver)
        plan = warm_at(prev, c)
        sample = two_branches and (i - last_cold >= COLD_EVERY or i == len(grid) - 1)
        cold = plan
        if sample or not plan.converged:
            rc, vc = coast_si(r, v, c, mu)
            cold = solver.solve(t_s + c, rc, vc, mass_kg, cheap=True)
            cold.manual_coast_s = c
            last_cold = i
        if cold is not plan and cold.converged and plan.converged:
            if abs(cold.burn_time_s - plan.burn_time_s) > SAME_BRANCH_RATIO * plan.burn_time_s:
                if cold.burn_time_s < plan.burn_time_s:
                    plans.append(plan)
                    plan = cold
                    back_from(cold, i)          # the new, shorter branch
                else:
                    plans.append(cold)
        elif not plan.converged:                # a regime change in between: start afresh
            plan = cold
            if cold.converged:
                back_from(cold, i)              # and the new regime followed back
        plan.manual_coast_s = c
        if plan.converged:
            plans.append(plan)
            prev = plan
    # in burn-start order (the branches followed back were found late): the outer loop keeps
    # the first of equal burns, i.e. the earliest (a circle without a range window has many)
    return sorted(plans, key=lambda p: p.t0_s)

def search_marching(solver, first, grid, t_s, r, v, mass_kg, mu, seq, fill_s=None, seeded=False):
    """Plans across the grid on a non-circular orbit: continuation in the burn-start time
    outwards from the first plan in both directions (Solver.march), the leading coast of
    CBC optimised at each point, so that points a plan coasts past are the same plan and
    skipped. Where the continuation fails (a fold of the solution branch) one cheap cold
    solve is tried; where neither works the gap from the previous grid point is filled with
    points fill_s apart (default grid spacing / 4), each continued or solved cold likewise:
    a branch of solutions can live between two grid points (elliptic-15, Set 3, thesis
    profile: converged plans only for burn starts 24,150-24,540 s, the cheapest in the
    window, 753 s, between the grid points 23,978 and 24,710 s). Points where nothing
    converges are left out. `seeded` (the first plan is the opportunity's template, the optimum
    of its branch, search.seeded_first_plan): the seed's branch is followed by continuation
    only, no cold solves, and a direction ends at the first grid point where the continuation
    fails, there and in the gap before it. Beyond the branch's end a burn start has no plan to
    this pass, and the cold solves that found none there were most of a seeded search's cost:
    dropping them cut the shooting residuals of the J2-aware `auto` first plans on 26 of the 58
    catalogue cases, by up to 4.1x, with the same plans but one (elliptic-4, 0.013 % dearer;
    docs/first_plans.md at afa7996 against 7b2f168)."""
    coast_first = sequence(seq).coast_first
    c_first = first.t0_s - t_s
    i0 = int(np.searchsorted(grid, c_first))
    if fill_s is None:
        fill_s = (grid[-1] - grid[0]) / max(len(grid) - 1, 1) / 4.0 if len(grid) > 1 else 0.0
    plans = [first]

    def at(prev, c):
        rc, vc = coast_si(r, v, c, mu)
        warm = solver.march(prev, t_s + c)
        plan = None
        if warm is not None:
            plan = solver.solve(t_s + c, rc, vc, mass_kg, warm=warm, quick=True, coast_steps=15)
        if (plan is None or not plan.converged) and not seeded:
            plan = solver.solve(t_s + c, rc, vc, mass_kg, cheap=True)
        if plan is None:
            plan = Plan(False, "the continuation did not reach this burn start", seq, solver.config.targets.name,
                        t_s + c, mass_kg=mass_kg)
        plan.manual_coast_s = c
        return plan

    for order in (range(i0, len(grid)), range(i0 - 1, -1, -1)):
        prev = first
        c_prev = c_first
        for i in order:
            _check(solver)
            c = grid[i]
            if coast_first and prev._inner.t0_s > t_s + c + 1e-6 and c > prev.t0_s - t_s:
                c_prev = c
                continue                # the last plan coasts past this burn start: same plan
            plan = at(prev, c)
            if not plan.converged and fill_s > 0:
                n = int(abs(c - c_prev) // fill_s)
                filled = False
                for k in range(1, n + 1):
                    _check(solver)
                    cf = c_prev + (c - c_prev) * k / (n + 1)
                    if coast_first and prev._inner.t0_s > t_s + cf + 1e-6 and cf > prev.t0_s - t_s:
                        continue
                    q = at(prev, cf)
                    if q.converged:
                        plans.append(q)
                        prev, filled = q, True
                if filled:
                    plan = at(prev, c)
                elif seeded:
                    break
            c_prev = c
            if plan.converged:
                plans.append(plan)
                prev = plan
    return plans

def refine_burn_start(solver, plan, t_s, r, v, mass_kg, mu, max_iter=12, tol_s=1e-3):
    """Least burn time over the burn start of a burn-first plan: Newton on
    g(c) = dBT/dc (exact from the implicit-function theorem, Solver.burn_time_slope) with
    a secant second derivative (a 5-s probe, then the iterates), each step by continuation
    (Solver.march), until the Newton step is below tol_s."""
    h = 5.0

    def at(p, dt):
        c = p.t0_s + dt - t_s
        if c < 0:
            return None
        warm = solver.march(p, p.t0_s + dt)
        if warm is None:
            return None
        rc, vc = coast_si(r, v, c, mu)
        q = solver.solve(t_s + c, rc, vc, mass_kg, warm=warm, quick=True)
        q.manual_coast_s = c
        return q if q.converged else None

    g = solver.burn_time_slope(plan)
    gp = None
    limit = 600.0                   # step bound: twice the last step the continuation managed
    iters = 0
    for _ in range(max_iter):
        _check(solver)
        if gp is None:              # the curvature from a probe; after that secant on the iterates
            ph = at(plan, h)
            if ph is None:
                break
            gp = (solver.burn_time_slope(ph) - g) / h
        full = -g / gp if gp > 0 else -math.copysign(120.0, g)
        if gp > 0 and abs(full) < tol_s:
            break                   # the Newton step is below the tolerance: converged
        step = float(np.clip(full, -limit, limit))
        for _h in range(5):
            pn = at(plan, step)
            if pn is not None and pn.burn_time_s <= plan.burn_time_s + 1e-9:
                break
            step *= 0.5
        else:
            break
        limit = min(600.0, 2.0 * abs(step)) if _h else 600.0
        iters += pn.iterations
        g_new = solver.burn_time_slope(pn)
        gp = (g_new - g) / step if abs(step) > 1e-6 else gp
        if gp is not None and gp <= 0:
            gp = None               # not convex between the iterates: probe again
        plan, g = pn, g_new
        if abs(g) < 1e-9:
            break
    plan.iterations = iters
    return plan

def window_grid(plan, c0, t_s, config, target_unit, period, n_max=40, spacing_s=150.0, margin_m=0.0,
                end_s=None):
    """Burn-start coasts (from t_s) across the first window, at or after c0 (and at or
    before end_s: one opportunity's span), in which the predicted EI crossrange is within
    tolerance + margin_m (predicted with this plan's EI delay; off a circle the delay changes
    with the burn start, so the window's edges are predicted loosely and the acceptance
    judges the real crossrange)."""
    inner = plan._inner
    normal = np.cross(inner.r0, inner.v0)
    normal = normal / np.linalg.norm(normal)
    step = config.limits.search_step_s
    cs = c0 + np.arange(0.0, (3 * period + 86400.0) if end_s is None else max(end_s - c0, 0.0) + step, step)
    cr = site_crossrange_rad(t_s + cs + plan.ei["time_s"], config, target_unit, normal)
    ok = cr * config.profile.r_ref_m <= config.limits.crossrange_tol_m + margin_m
    if not ok.any():
        return []
    i0 = int(np.argmax(ok))
    i1 = i0 + int(np.argmin(ok[i0:])) if not ok[i0:].all() else len(cs)
    lo, hi = cs[i0], cs[i1 - 1]
    n = int(min(n_max, max(2, math.ceil((hi - lo) / spacing_s) + 1)))
    grid = np.linspace(lo, hi, n)
    return [float(step * round(c / step)) if c > lo else float(lo) for c in grid]
