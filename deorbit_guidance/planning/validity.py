"""Which solutions are plans: propellant, burn-time bounds, the path constraint (no pass
below EI before EI) and the crossrange tolerance. (Which states can be planned for:
interfaces.check_state.)"""
from __future__ import annotations

import numpy as np

from ..kepler import propagate, time_to_radius
from ..sequences import sequence


def plan_validity(plan, prob, starts, ends, d, term, cfg, lead, r, v):
    if np.any(d < -1e-9) or lead < 0:
        return "negative arc duration"
    if plan.mass_kg - plan.propellant_kg < cfg.vehicle.dry_mass_kg:
        return f"needs {plan.propellant_kg:.0f} kg of propellant, only {plan.mass_kg - cfg.vehicle.dry_mass_kg:.0f} kg on board"
    lim = cfg.limits
    if plan.burn_time_s > lim.burn_time_max_s:
        return f"burn time {plan.burn_time_s:.0f} s above the {lim.burn_time_max_s:.0f} s bound"
    r_ei = term.r_ei
    # path constraint: no pass below the floor (default the EI radius) before EI, and the
    # final coast ends at the first descending EI crossing
    r_floor = floor_radius(cfg, term)
    seq = prob.seq
    for a, burn in enumerate(sequence(seq).burns):
        s, e = starts[a], ends[a]
        if not burn:
            if a == len(seq) - 1:
                tof = time_to_radius(np.real(s.r), np.real(s.v), r_ei, descending=True)
                if not np.isfinite(tof) or abs(tof - d[a]) > 1e-6:
                    return "trajectory passes below EI altitude before the EI crossing"
            elif min_radius(s.r, s.v, d[a]) < r_floor:
                return "intermediate coast passes below the floor before EI"
        elif min(np.linalg.norm(s.r), np.linalg.norm(e.r)) < r_floor - 1e-9 and a != len(seq) - 1:
            return "burn passes below the floor before EI"
    if lead > 0 and min_radius(r, v, lead) < r_floor:
        return "initial coast passes below the floor before EI"
    return ""


def floor_radius(cfg, term):
    """The floor of the path constraint in solver units (ei_constraints.floor_altitude_m)."""
    return (cfg.profile.r_ref_m + cfg.ei_constraints.floor_altitude_m) / cfg.profile.r_ref_m


def min_radius_before_ei(prob, starts, ends, d, lead, r, v):
    """Lowest radius (solver units) before the final arc: the state, the leading coast,
    every arc but the last (coasts sampled, burns at both ends) and the final arc's start.
    (The final arc descends to its first EI crossing, which plan_validity checks.)"""
    out = float(np.linalg.norm(np.real(r)))
    if lead > 0:
        out = min(out, min_radius(np.real(r), np.real(v), lead))
    for a, burn in enumerate(sequence(prob.seq).burns):
        s, e = starts[a], ends[a]
        out = min(out, float(np.linalg.norm(np.real(s.r))))
        if a == len(prob.seq) - 1:
            break
        if not burn:
            out = min(out, min_radius(np.real(s.r), np.real(s.v), float(np.real(d[a]))))
        else:
            out = min(out, float(np.linalg.norm(np.real(e.r))))
    return out

def min_radius(r, v, dt):
    """Smallest radius on a two-body coast of length dt (nondimensional)."""
    ts = np.linspace(0.0, float(dt), 33)
    rr, _, _ = propagate(np.broadcast_to(r, (33, 3)), np.broadcast_to(v, (33, 3)), ts, want_stm=False)
    return float(np.min(np.linalg.norm(rr, axis=1)))

def acceptable(plan, lim, bmax):
    return plan.converged and plan.ei["crossrange_km"] * 1e3 <= lim.crossrange_tol_m and plan.burn_time_s <= bmax


def usable_for_search(plan, cfg, tol_rad=1e-6) -> bool:
    """The search's own filter: EI range inside the window with the target point ahead, the
    floor met, and for a sequence ending in a coast the minimum final coast (a burn to EI is
    a property of the sequence, judged by plan_auto)."""
    u = plan.usability
    if u is None:
        return False
    c = cfg.ei_constraints
    th = plan.ei.range_angle_rad
    coast_ok = sequence(plan.sequence).ends_with_burn or c.min_final_coast_s <= 0 or u.final_coast_s >= c.min_final_coast_s
    return (not c.window_active or not np.isfinite(th) or c.in_window(th, tol_rad)) and coast_ok and \
        (u.target_ahead or not c.window_active) and not (u.min_altitude_before_ei_m < c.floor_altitude_m - 1.0)
