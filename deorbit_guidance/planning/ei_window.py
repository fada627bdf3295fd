"""The EI range window (ei_constraints.ei_range_min_rad/max_rad, docs/usable_ei.md): when the
least-burn plans of the search reach EI outside the window, the constrained optimum has Θ_EI
on the active bound, so plans near it are re-solved with Θ_EI held there (Solver.pin_range)."""
from __future__ import annotations

import math

from ..kepler import coast_si
from ..sequences import sequence
from ..solution import Plan
from .validity import usable_for_search

SLIDE_AIM_RAD = 5e-5       # slide the free plan to this far outside the bound (not across the kink)
PIN_MARGIN_RAD = 1e-3      # then hold Θ_EI this far inside (6.4 km): off the kink of the targeting
                           # functions at the bound, where Newton chatters at |F| ~ 1e-5 (closed loop)
PIN_LEAD_S = 120.0         # coast-first plans: their state this long before the slid burn start
N_PINNED = 3               # plans pinned per target point: the nearest to the window and the cheapest


def pin_value(bound: float, constraints) -> float:
    """Where Θ_EI is held for a violated window bound: PIN_MARGIN_RAD inside it."""
    return bound - PIN_MARGIN_RAD if bound >= constraints.ei_range_max_rad else bound + PIN_MARGIN_RAD


def pinnable(config) -> bool:
    return config.ei_constraints.window_active and config.targets.set.pinnable


def bound_for(theta_rad: float, constraints) -> float | None:
    """The window bound a plan's Θ_EI violates, or None."""
    c = constraints
    if not math.isfinite(theta_rad) or c.in_window(theta_rad):
        return None
    return c.ei_range_max_rad if theta_rad > c.ei_range_max_rad else c.ei_range_min_rad


def at_start(solver, prev, tb_s, t_s, r, v, mu, lead_s=0.0):
    """prev's solution moved (Solver.march) to burn start tb_s, solved as is (no leading-coast
    optimisation); with lead_s > 0 the plan's state is lead_s before tb_s. None on failure."""
    warm = solver.march(prev, tb_s)
    if warm is None:
        return None
    t0 = tb_s - lead_s
    rc, vc = coast_si(r, v, t0 - t_s, mu)
    q = solver.solve(t0, rc, vc, prev.mass_kg, warm=warm, quick=True, coast_steps=0)
    q.manual_coast_s = t0 - t_s
    return q if q.converged else None


def slide_until(solver, plan, value, target, t_s, r, v, mu, tol, max_iter=8, max_step_s=900.0, moved=None):
    """Move the burn start along the orbit (continuation, Solver.march) until
    value(plan) is within tol of target: secant on value(t_burn) from a 10-s probe. None
    when the path fails or does not get there. `moved(p, dt)`: the plan p moved by dt
    (default at_start from the state (t_s, r, v))."""
    if moved is None:
        def moved(p, dt):
            return at_start(solver, p, p._inner.t0_s + dt, t_s, r, v, mu)
    p = plan
    x = value(p)
    slope = None
    for _ in range(max_iter):
        if abs(x - target) < tol:
            return p
        if slope is None:
            probe = moved(p, 10.0)
            if probe is None:
                return None
            slope = (value(probe) - x) / 10.0
        if abs(slope) < 1e-12:
            return None
        dt = float(max(-max_step_s, min(max_step_s, (target - x) / slope)))
        for _h in range(4):           # shorter steps near a kink of the targeting functions
            q = moved(p, dt)
            if q is not None:
                break
            dt *= 0.5
        else:
            return None
        if abs(dt) > 1e-6:
            slope = (value(q) - x) / dt
        p, x = q, value(q)
    return p if abs(x - target) < tol else None


def pin_j2(solver, free, pin, t_s, r, v, mu, coast_j2):
    """A J2-aware plan with Θ_EI held at `pin` from the free J2-aware plan `free`: its
    manual coast (flown with J2, coast_j2) is moved until its free Θ_EI is at the bound,
    then Θ_EI is pinned there (as slide_to_bound, for J2-aware guidance)."""
    def moved(p, dt):
        m2 = p.manual_coast_s + dt
        if m2 < 0:
            return None
        warm = solver.march(p, p._inner.t0_s + dt)
        if warm is None:
            return None
        rc, vc = coast_j2(r, v, m2, mu)
        q = solver.solve(t_s + m2, rc, vc, p.mass_kg, warm=warm, quick=True, coast_steps=0, range_pin_rad=None)
        q.manual_coast_s = m2
        return q if q.converged else None

    side = 1.0 if free.ei.range_angle_rad > pin else -1.0
    c = solver.config.ei_constraints
    bound = bound_for(free.ei.range_angle_rad, c)
    if bound is None or abs(pin_value(bound, c) - pin) > 1e-9:
        # J2 took the free plan inside the window or past the other bound (another branch)
        return Plan(False, "J2-aware free plan not outside the pinned bound", free.sequence, free.targets, free.t0_s)
    near = slide_until(solver, free, lambda p: p.ei.range_angle_rad, bound + side * SLIDE_AIM_RAD, t_s, r, v, mu,
                       SLIDE_AIM_RAD, max_iter=14, max_step_s=100.0, moved=moved) or free
    rc, vc = coast_j2(r, v, near.manual_coast_s, mu)
    out = solver.pin_range(near, pin, rc, vc)
    out.manual_coast_s = near.manual_coast_s
    return out


def slide_to_bound(solver, plan, bound, t_s, r, v, mu):
    """The free plan moved along the orbit until its Θ_EI is at `bound`: on the shallow
    clamp of the targeting functions Θ_EI moves with the burn start at about the mean
    motion while the burn barely changes, which holding Θ at a fixed burn start does not
    allow (it changes the transfer instead: circular-5, Set 3, +66 s of burn for 0.006 rad).
    Aimed SLIDE_AIM_RAD outside the bound so the path does not cross the functions' kink.
    On a circle the free plan whose Θ_EI is the bound is the constrained optimum over the
    burn start (its burn time is that of every free plan, a lower bound of the pinned ones)."""
    side = 1.0 if plan.ei.range_angle_rad > bound else -1.0
    return slide_until(solver, plan, lambda p: p.ei.range_angle_rad, bound + side * SLIDE_AIM_RAD,
                       t_s, r, v, mu, SLIDE_AIM_RAD)


def pinned_plans(solver, plans, t_s, r, v, mu):
    """Plans with Θ_EI held at the window's violated bound, from the converged out-of-window
    plans nearest the window and the cheapest one (at most N_PINNED): each is slid along the
    orbit until its Θ_EI is near the bound, then pinned there (Solver.pin_range), its state
    PIN_LEAD_S before the burn so a leading coast is optimised again. Returns those that
    converged with Θ_EI in the window."""
    c = solver.config.ei_constraints
    out_of = [p for p in plans if p.converged and bound_for(p.ei.range_angle_rad, c) is not None]
    if not out_of:
        return []

    def gap(p):
        th = p.ei.range_angle_rad
        return max(th - c.ei_range_max_rad, c.ei_range_min_rad - th)

    picks = sorted(out_of, key=gap)[:N_PINNED - 1]
    cheapest = min(out_of, key=lambda p: p.burn_time_s)
    if cheapest not in picks:
        picks.append(cheapest)
    coast_first = sequence(solver.sequence).coast_first
    found = []
    for p in picks:
        bound = bound_for(p.ei.range_angle_rad, c)
        near = slide_to_bound(solver, p, bound, t_s, r, v, mu)
        if near is None:
            near = p
        rc, vc = coast_si(r, v, near.t0_s - t_s, mu)
        q = solver.pin_range(near, pin_value(bound, c), rc, vc)
        if not (q.converged and c.in_window(q.ei.range_angle_rad, 1e-6)):
            continue
        if coast_first:     # from a state before the burn the leading coast is free again
            tb = q._inner.t0_s
            lead = min(PIN_LEAD_S, tb - t_s)
            if lead > 0:
                rl, vl = coast_si(r, v, tb - lead - t_s, mu)
                o = solver.solve(tb - lead, rl, vl, q.mass_kg, warm=q, quick=True, coast_steps=15)
                o.manual_coast_s = tb - lead - t_s
                if o.converged and usable_for_search(o, solver.config) and o.burn_time_s < q.burn_time_s:
                    q = o
        found.append(q)
    return found


def boundary_plans(solver, plans, ok, t_s, r, v, mu, max_pairs=3, tol_s=2.0):
    """The search's grid is coarse off a circle (P/8), and where the least-burn plans lie
    just outside the crossrange tolerance (or the EI range window) the constrained optimum
    is on that boundary, between a grid plan that `ok` accepts and a cheaper neighbour it
    drops (elliptic-1, Set 3, thesis profile: 212 s at 1,010 km dropped, 439 s kept; the
    boundary plan burns ~215 s). Bisect the burn start between such pairs, each point
    continued (Solver.march) from the accepted side; returns the accepted plans found."""
    conv = sorted((p for p in plans if p.converged and p._inner is not None), key=lambda p: p._inner.t0_s)
    pairs = []
    for a, b in zip(conv, conv[1:], strict=False):
        for good, bad in ((a, b), (b, a)):
            if ok(good) and not ok(bad) and bad.burn_time_s < good.burn_time_s - 1e-6:
                pairs.append((good.burn_time_s - bad.burn_time_s, good, bad))
    pairs.sort(key=lambda x: -x[0])
    found = []
    for _, good, bad in pairs[:max_pairs]:
        tg, tb = good._inner.t0_s, bad._inner.t0_s
        best = None
        for _ in range(12):
            if abs(tg - tb) < tol_s:
                break
            tm = 0.5 * (tg + tb)
            q = at_start(solver, good, tm, t_s, r, v, mu)
            if q is None:
                break
            if ok(q):
                good, tg = q, tm
                if best is None or q.burn_time_s < best.burn_time_s:
                    best = q
            else:
                tb = tm
        if best is not None:
            found.append(best)
    # plans dropped by the crossrange alone and cheaper than every accepted one, with no
    # accepted neighbour to bisect towards (elliptic-15, Set 3, thesis profile: 725 s at
    # 1,046 km, the rest of the window without a valid plan): slide to the tolerance
    accepted = [p for p in conv if ok(p)] + found
    floor_bt = min((p.burn_time_s for p in accepted), default=math.inf)
    tol_km = solver.config.limits.crossrange_tol_m / 1e3
    only_cr = [p for p in conv if not ok(p) and p.burn_time_s < floor_bt - 1e-6 and p.ei.crossrange_km > tol_km
               and ok(_with_crossrange(p, 0.0))]
    for p in sorted(only_cr, key=lambda p: p.burn_time_s)[:2]:
        q = slide_until(solver, p, lambda x: x.ei.crossrange_km, tol_km - 1.0, t_s, r, v, mu, 0.9)
        if q is not None and ok(q):
            found.append(q)
    return found


def _with_crossrange(plan, cr_km):
    """A shallow copy of the plan with another EI crossrange (to ask `ok` about the rest)."""
    from copy import copy
    from dataclasses import replace
    q = copy(plan)
    q.ei = replace(plan.ei, crossrange_km=cr_km)
    return q


def lengthen_final_coast(solver, plans, ok, t_s, r, v, mu, n=2):
    """Plans whose only fault is a final coast shorter than ei_constraints.min_final_coast_s
    (low orbits: circular-1, Set 3, the optimal cutoff is 455 s before EI): the burn start is
    moved (Θ_EI held where it was held) until the final coast is 1 s above the minimum, the
    constrained optimum when that bound is active. From the n cheapest such plans; returns
    those that `ok` accepts."""
    c = solver.config.ei_constraints
    if c.min_final_coast_s <= 0 or sequence(solver.sequence).ends_with_burn:
        return []
    short = [p for p in plans if p.converged and p.usability is not None and not ok(p)
             and p.usability.final_coast_s < c.min_final_coast_s and ok(_with_coast(p, c.min_final_coast_s))]
    found = []
    for p in sorted(short, key=lambda p: p.burn_time_s)[:n]:
        if p.solved.range_pin_rad is None and solver.target_unit is not None and \
                solver.config.targets.set.pinnable:
            # with Θ_EI free, moving the burn start of a symmetric problem (a circle, fixed EI
            # conditions) moves the whole plan and keeps its coast: hold Θ_EI where it is first
            rc, vc = coast_si(r, v, p.t0_s - t_s, mu)
            held = solver.solve(p.t0_s, rc, vc, p.mass_kg, warm=p, quick=True, coast_steps=0,
                                range_pin_rad=float(p.ei.range_angle_rad))
            if not held.converged:
                continue
            held.manual_coast_s = p.manual_coast_s
            p = held
        q = slide_until(solver, p, lambda x: x.usability.final_coast_s, c.min_final_coast_s + 1.0, t_s, r, v, mu,
                        0.9, max_iter=12, max_step_s=120.0)
        if q is not None and ok(q):
            found.append(q)
    return found


def _with_coast(plan, coast_s):
    """A shallow copy of the plan whose verdict has another final coast (to ask `ok`)."""
    from copy import copy
    from dataclasses import replace
    q = copy(plan)
    q.usability = replace(plan.usability, final_coast_s=coast_s)
    return q
