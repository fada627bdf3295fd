"""Which solutions are plans: propellant, burn-time bounds, the path constraint (no pass
below EI before EI) and the crossrange tolerance. (Which states can be planned for:
interfaces.check_state.)"""
from __future__ import annotations

import numpy as np

from ..kepler import propagate, time_to_radius


def plan_validity(plan, prob, starts, ends, d, term, cfg, lead, r, v):
    if np.any(d < -1e-9) or lead < 0:
        return "negative arc duration"
    if plan.mass_kg - plan.propellant_kg < cfg.vehicle.dry_mass_kg:
        return f"needs {plan.propellant_kg:.0f} kg of propellant, only {plan.mass_kg - cfg.vehicle.dry_mass_kg:.0f} kg on board"
    lim = cfg.limits
    if plan.burn_time_s > lim.burn_time_max_s:
        return f"burn time {plan.burn_time_s:.0f} s above the {lim.burn_time_max_s:.0f} s bound"
    r_ei = term.r_ei
    # path constraint: no pass below the EI radius before EI
    seq = prob.seq
    for a, c in enumerate(seq):
        s, e = starts[a], ends[a]
        if c == "C":
            if a == len(seq) - 1:
                tof = time_to_radius(np.real(s.r), np.real(s.v), r_ei, descending=True)
                if not np.isfinite(tof) or abs(tof - d[a]) > 1e-6:
                    return "trajectory passes below EI altitude before the EI crossing"
            elif min_radius(s.r, s.v, d[a]) < r_ei:
                return "intermediate coast passes below EI altitude"
        elif min(np.linalg.norm(s.r), np.linalg.norm(e.r)) < r_ei - 1e-9 and a != len(seq) - 1:
            return "burn passes below EI altitude"
    if lead > 0 and min_radius(r, v, lead) < r_ei:
        return "initial coast passes below EI altitude"
    return ""

def min_radius(r, v, dt):
    """Smallest radius on a two-body coast of length dt (nondimensional)."""
    ts = np.linspace(0.0, float(dt), 33)
    rr, _, _ = propagate(np.broadcast_to(r, (33, 3)), np.broadcast_to(v, (33, 3)), ts, want_stm=False)
    return float(np.min(np.linalg.norm(rr, axis=1)))

def acceptable(plan, lim, bmax):
    return plan.converged and plan.ei["crossrange_km"] * 1e3 <= lim.crossrange_tol_m and plan.burn_time_s <= bmax
