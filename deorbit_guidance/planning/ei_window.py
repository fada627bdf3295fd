"""The EI range window (ei_constraints.ei_range_min_rad/max_rad, docs/usable_ei.md): when the
least-burn plans of the search reach EI outside the window, the constrained optimum has Θ_EI
on the active bound, so plans near it are re-solved with Θ_EI held there (Solver.pin_range)."""
from __future__ import annotations

import math

from ..kepler import coast_si

SLIDE_AIM_RAD = 5e-5       # slide the free plan to this far outside the bound (not across the kink)
PIN_LEAD_S = 120.0         # coast-first plans: their state this long before the slid burn start
N_PINNED = 3               # plans pinned per target point: the nearest to the window and the cheapest


def pinnable(config) -> bool:
    return config.ei_constraints.window_active and config.targets.name not in ("set2", "set4")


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


def slide_to_bound(solver, plan, bound, t_s, r, v, mu, max_iter=8, tol_rad=SLIDE_AIM_RAD):
    """Move the burn start along the orbit (continuation, Solver.march) until the free
    plan's Θ_EI is within tol_rad of `bound`: on the shallow clamp of the targeting
    functions Θ_EI moves with the burn start at about the mean motion while the burn barely
    changes, which holding Θ at a fixed burn start does not allow (it changes the transfer
    instead: circular-5, Set 3, +66 s of burn for 0.006 rad). Secant on Θ(t_burn), aimed
    SLIDE_AIM_RAD outside the bound so the path does not cross the functions' kink there.
    On a circle the free plan whose Θ_EI is the bound is the constrained optimum over the
    burn start (its burn time is that of every free plan, a lower bound of the pinned ones)."""
    side = 1.0 if plan.ei.range_angle_rad > bound else -1.0
    bound = bound + side * SLIDE_AIM_RAD
    p = plan
    tb = p._inner.t0_s
    th = p.ei.range_angle_rad
    slope = None
    for _ in range(max_iter):
        if abs(th - bound) < tol_rad:
            return p
        if slope is None:
            probe = at_start(solver, p, tb + 10.0, t_s, r, v, mu)
            if probe is None:
                return None
            slope = (probe.ei.range_angle_rad - th) / 10.0
        if abs(slope) < 1e-7:
            return None
        dt = float(max(-900.0, min(900.0, (bound - th) / slope)))
        q = at_start(solver, p, tb + dt, t_s, r, v, mu)
        if q is None:
            return None
        slope = (q.ei.range_angle_rad - th) / dt if abs(dt) > 1e-6 else slope
        p, tb, th = q, tb + dt, q.ei.range_angle_rad
    return p if abs(th - bound) < tol_rad else None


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
    coast_first = solver.sequence[0] == "C" and len(solver.sequence) > 1
    found = []
    for p in picks:
        bound = bound_for(p.ei.range_angle_rad, c)
        near = slide_to_bound(solver, p, bound, t_s, r, v, mu)
        if near is None:
            near = p
        rc, vc = coast_si(r, v, near.t0_s - t_s, mu)
        q = solver.pin_range(near, bound, rc, vc)
        if not (q.converged and c.in_window(q.ei.range_angle_rad, 1e-6)):
            continue
        if coast_first:     # from a state before the burn the leading coast is free again
            tb = q._inner.t0_s
            lead = min(PIN_LEAD_S, tb - t_s)
            if lead > 0:
                rl, vl = coast_si(r, v, tb - lead - t_s, mu)
                o = solver.solve(tb - lead, rl, vl, q.mass_kg, warm=q, quick=True, coast_steps=15)
                o.manual_coast_s = tb - lead - t_s
                if o.converged and c.in_window(o.ei.range_angle_rad, 1e-6) and o.burn_time_s < q.burn_time_s:
                    q = o
        found.append(q)
    return found
