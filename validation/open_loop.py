"""Fly a plan open loop through an independent high-accuracy integrator.

Inverse-square gravity (or the plant's zonal model, `gravity=`), DOP853 at rtol 1e-12, the
plan's thrust direction (primer vector) sampled from `Plan.direction_at`, exact switching
times, EI by event location. Nothing here uses the solver's arc models, so the miss
measures their accuracy.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from deorbit_guidance.planning import ei_conditions
from sim_node.gravity import acceleration


def fly_open_loop(plan, r_m, v_mps, mass_kg, config, max_coast_s=2.0e5, gravity="point"):
    """EI conditions reached by flying `plan` from its state; dict or None (no EI).
    `gravity`: "point" (inverse square) or a plant model ("j2", "j2j3j4")."""
    mu = config.profile.mu_m3ps2
    veh = config.vehicle
    r_ei = config.profile.r_ref_m + config.targets.ei_altitude_m
    y = np.r_[np.asarray(r_m, float), np.asarray(v_mps, float), mass_kg]
    t = 0.0

    def rhs(tt, yy, burn, t0, t1):
        r = yy[:3]
        a = -mu * r / (r @ r) ** 1.5 if gravity == "point" else acceleration(gravity, r, mu)
        if burn:
            d = plan.direction_at(min(max(tt, t0 + 1e-9), t1 - 1e-9))
            a = a + veh.thrust_n / yy[6] * d
            return np.r_[yy[3:6], a, -veh.mass_flow_kgps]
        return np.r_[yy[3:6], a, 0.0]

    def ei_event(tt, yy, burn, t0, t1):
        return np.linalg.norm(yy[:3]) - r_ei
    ei_event.terminal = True
    ei_event.direction = -1

    arcs = plan.arcs
    for i, arc in enumerate(arcs):
        last = i == len(arcs) - 1
        t_end = t + arc.duration_s if not (last and arc.kind == "coast") else t + max_coast_s
        if t_end <= t:
            continue
        sol = solve_ivp(rhs, (t, t_end), y, method="DOP853", rtol=1e-12, atol=1e-6,
                        args=(arc.kind == "burn", t, t_end), events=ei_event, max_step=20.0 if arc.kind == "burn" else np.inf)
        if sol.t_events[0].size:
            te, ye = sol.t_events[0][0], sol.y_events[0][0]
            return ei_conditions(ye[:3], ye[3:6], te, plan.t0_s + te, config, plan.target_unit).as_dict() | {"mass_kg": float(ye[6])}
        y = sol.y[:, -1]
        t = t_end
    if arcs and arcs[-1].kind == "burn":
        return ei_conditions(y[:3], y[3:6], t, plan.t0_s + t, config, plan.target_unit).as_dict() | {"mass_kg": float(y[6])}
    return None
