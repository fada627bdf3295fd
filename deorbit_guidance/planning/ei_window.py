"""The EI range window (ei_constraints.ei_range_min_rad/max_rad, docs/usable_ei.md): when the
least-burn plans of the search reach EI outside the window, the constrained optimum has Θ_EI
on the active bound, so plans near it are re-solved with Θ_EI held there (Solver.pin_range)."""
from __future__ import annotations

import math

from ..kepler import coast_si

PIN_MARGIN_RAD = 1e-3      # pin this far inside the bound (6.4 km): closed-loop EI misses stay inside
N_PINNED = 3               # plans pinned per target point: the nearest to the window and the cheapest


def pinnable(config) -> bool:
    return config.ei_constraints.window_active and config.targets.name not in ("set2", "set4")


def bound_for(theta_rad: float, constraints) -> float | None:
    """The window bound a plan's Θ_EI violates (pinned PIN_MARGIN_RAD inside), or None."""
    c = constraints
    if not math.isfinite(theta_rad) or c.in_window(theta_rad):
        return None
    if theta_rad > c.ei_range_max_rad:
        return c.ei_range_max_rad - PIN_MARGIN_RAD
    return c.ei_range_min_rad + PIN_MARGIN_RAD


def pinned_plans(solver, plans, t_s, r, v, mu):
    """Pinned re-solves of the converged out-of-window plans nearest the window and of the
    cheapest one (at most N_PINNED); the converged ones in the window are returned."""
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
    found = []
    for p in picks:
        rc, vc = coast_si(r, v, p.t0_s - t_s, mu)
        q = solver.pin_range(p, bound_for(p.ei.range_angle_rad, c), rc, vc)
        if q.converged and c.in_window(q.ei.range_angle_rad, 1e-6):
            found.append(q)
    return found
