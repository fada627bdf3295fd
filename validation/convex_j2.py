"""The convex method with J2 guidance gravity against an independent J2 flight (issue 19 item
3): on circular-15 (Set 5 and Set 3) the indirect J2-aware plan (planning.plan_deorbit,
guidance.gravity j2) fixes the state, the targeted point and the ignition time; from there the
convex plan with Kepler and with J2 gravity (the leading coast held), and each of the three
burns (indirect J2, convex Kepler, convex J2) flown open loop by scipy's DOP853 (rtol 1e-12)
in J2 gravity to the EI radius: the EI flight-path angle and speed it reaches against the set.
Also the Set 5 target conic's apogee against the orbit (the transfer-apogee limit).

    nice -n 10 .venv/bin/python -m validation.convex_j2 [--sets set5,set3]
"""
from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np
from scipy.integrate import solve_ivp

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import J2, R_EQ_J2_M
from deorbit_guidance.convex import solve_convex
from deorbit_guidance.perturbed import coast_j2
from deorbit_guidance.planning import plan_deorbit
from deorbit_guidance.targets import TargetSpec


def _acc_j2(r, mu):
    x, y, z = r
    rn = np.linalg.norm(r)
    k = 1.5 * J2 * (R_EQ_J2_M / rn) ** 2
    q = 5.0 * z * z / rn ** 2
    return -mu / rn ** 3 * np.array([x * (1 - k * (q - 1)), y * (1 - k * (q - 1)), z * (1 - k * (q - 3))])


def fly_j2(cfg, direction, burn_s, r_ig, v_ig, m0):
    """DOP853 flight in J2 gravity: full thrust along direction(t) for burn_s, then the coast
    to the descending EI crossing; (fpa_deg, speed_mps, range-independent) at EI."""
    mu, T, mdot = cfg.profile.mu_m3ps2, cfg.vehicle.thrust_n, cfg.vehicle.mass_flow_kgps
    r_ei = cfg.profile.r_ref_m + cfg.targets.ei_altitude_m

    def burn(t, s):
        return np.r_[s[3:6], _acc_j2(s[:3], mu) + T / s[6] * direction(min(t, burn_s - 1e-9)), -mdot]

    s1 = solve_ivp(burn, (0.0, burn_s), np.r_[r_ig, v_ig, m0], method="DOP853", rtol=1e-12, atol=1e-6)

    def hit(t, s):
        return np.linalg.norm(s[:3]) - r_ei
    hit.terminal, hit.direction = True, -1
    s2 = solve_ivp(lambda t, s: np.r_[s[3:], _acc_j2(s[:3], mu)], (0.0, 3e4), s1.y[:6, -1], method="DOP853",
                   rtol=1e-12, atol=1e-6, events=hit)
    r, v = s2.y_events[0][0][:3], s2.y_events[0][0][3:]
    return math.degrees(math.asin(r @ v / (np.linalg.norm(r) * np.linalg.norm(v)))), float(np.linalg.norm(v))


def row(set_name):
    cfg = GuidanceConfig(targets=TargetSpec(name=set_name), gravity="j2")
    mu, m0 = cfg.profile.mu_m3ps2, cfg.vehicle.mass_kg
    r, v = get_case("circular-15").state(mu)
    ind = plan_deorbit(0.0, r, v, m0, cfg)
    lead = [a for a in ind.arcs if a.kind == "burn"][0].start_s
    rc, vc = coast_j2(r, v, ind.manual_coast_s, mu)
    r_ig, v_ig = coast_j2(rc, vc, lead, mu)
    kep = solve_convex(ind.t0_s, rc, vc, m0, replace(cfg, gravity="kepler"), ind.target_unit, "CBC", coast_s=lead,
                       budget_s=60)
    cj2 = solve_convex(ind.t0_s, rc, vc, m0, cfg, ind.target_unit, "CBC", coast_s=lead, budget_s=120)
    fpa, speed = cfg.targets.ideal(ind.ei["range_angle_rad"])
    out = [f"{set_name}: ignition {ind.manual_coast_s + lead:.1f} s after the case state, altitude "
           f"{(np.linalg.norm(r_ig) - cfg.profile.r_ref_m) / 1e3:.2f} km; target γ {fpa:+.4f}°, V {speed:.3f} m/s"]
    for name, plan, d in (("indirect J2-aware", ind, lambda t: ind.direction_at(lead + t)),
                          ("convex, Kepler", kep, lambda t: kep.direction_at(kep.ignition_s + t)),
                          ("convex, J2", cj2, lambda t: cj2.direction_at(cj2.ignition_s + t))):
        if not plan.converged:
            out.append(f"  {name}: not converged ({plan.reason})")
            continue
        g, s = fly_j2(cfg, d, plan.burn_time_s, r_ig, v_ig, m0)
        if name.startswith("convex"):
            fpa, speed = cfg.targets.ideal(plan.ei["range_angle_rad"])
        out.append(f"  {name}: burn {plan.burn_time_s:.2f} s, {plan.propellant_kg:.1f} kg; DOP853 J2 flight: "
                   f"Δγ {g - fpa:+.5f}°, ΔV {s - speed:+.3f} m/s")
    if set_name == "set5":
        t = cfg.targets
        V, gam, r_ei = t.speed_mps, math.radians(t.fpa_deg), cfg.profile.r_ref_m + t.ei_altitude_m
        a = 1.0 / (2.0 / r_ei - V * V / mu)
        e = math.sqrt(1.0 - (r_ei * V * math.cos(gam)) ** 2 / (mu * a))
        out.append(f"  Set 5 target conic (Kepler): apogee altitude {(a * (1 + e) - cfg.profile.r_ref_m) / 1e3:.2f} km "
                   f"against the 340-km orbit (transfer-apogee limit, thesis Sec. 4.1)")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", default="set5,set3")
    a = ap.parse_args(argv)
    for s in a.sets.split(","):
        print(row(s), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
