"""Open-loop EI miss against burn length: the thesis's one-arc burn model vs ours.

    .venv/bin/python -m validation.long_burns [--jobs 2] [--out docs/long_burns.md]

For each plan (solved by the guidance with its own arc model) the same initial state and
costate are propagated through the burn by two models, each followed by the exact Kepler
coast to the EI radius (the model's predicted EI):

* thesis: one linear-gravity arc per burn, ω at the burn's initial radius, Boole's rule
  over the whole burn, no correction (3.14-3.21 with the digest's errata);
* ours (`arcs.burn_arc`): segments of at most 40 s (shorter on fast turns), ω at the predicted mid-segment
  radius, first-order perturbation correction.

Each model's own steering law (its primer vector) is then flown through DOP853 with
inverse-square gravity, and the coast from its end by deorbit_guidance/open_loop.py; the miss is
flown EI minus predicted EI.
This is what the plan would miss open loop had it been solved with that model.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from deorbit_guidance.arcs import _BOOLE, burn_arc
from deorbit_guidance.cases import get_case
from deorbit_guidance.cli.validate_md import git_commit
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import PROFILES
from deorbit_guidance.kepler import coast_si, propagate, time_to_radius
from deorbit_guidance.open_loop import fly_open_loop
from deorbit_guidance.planning import Arc, ei_conditions, plan_deorbit
from deorbit_guidance.targets import TargetSpec

ROOT = Path(__file__).resolve().parents[1]
# (case, sequence, profile): burns from 145 s to 1,860 s (circular-25: a primer near zero mid-burn)
JOBS = [("circular-15", "CBC", "standard"), ("elliptic-10", "BC", "standard"),
        ("circular-21", "BC", "thesis"), ("circular-24", "BC", "thesis"), ("circular-25", "BC", "thesis"),
        ("circular-27", "BC", "thesis")]
TURN_SAMPLE_S = 0.25          # sampling of the steering for its fastest turn


def thesis_burn(r, v, m, pr, pv, h, eng):
    """The printed single-arc rule: ω = |r0|^-1.5, Boole's rule over the whole arc."""
    w = np.linalg.norm(r) ** -1.5
    zeta = h * np.linspace(0.0, 1.0, 5)
    cz, sz = np.cos(w * zeta), np.sin(w * zeta)
    pvz = cz[:, None] * pv - (sz / w)[:, None] * pr
    acc = eng.thrust / (m - eng.q * zeta)
    f = acc[:, None] * pvz / np.linalg.norm(pvz, axis=1)[:, None]
    ic = (h * _BOOLE * cz) @ f
    is_ = (h * _BOOLE * sz) @ f
    c, s = math.cos(w * h), math.sin(w * h)
    r1 = c * r + s * v / w + (s * ic - c * is_) / w
    v1 = -w * s * r + c * v + c * ic + s * is_
    return r1, v1, w


class _CoastToEI:
    """A duck-typed plan for fly_open_loop: the coast from a burn's end to EI."""

    def __init__(self, t0_s, target_unit):
        self.arcs = [Arc("coast", 0.0, 1.0e5)]
        self.t0_s, self.target_unit = t0_s, target_unit


def _burn_end(r_m, v_mps, m_kg, burn_s, direction, cfg):
    """Burn-end state and mass flown by DOP853 with the given steering (SI)."""
    mu, veh = cfg.profile.mu_m3ps2, cfg.vehicle

    def rhs(t, y):
        d = direction(min(max(t, 1e-9), burn_s - 1e-9))
        a = -mu * y[:3] / np.linalg.norm(y[:3]) ** 3 + veh.thrust_n / y[6] * d
        return np.r_[y[3:6], a, -veh.mass_flow_kgps]
    sol = solve_ivp(rhs, (0.0, burn_s), np.r_[r_m, v_mps, m_kg], method="DOP853", rtol=1e-12, atol=1e-6,
                    max_step=20.0)
    return sol.y[:3, -1], sol.y[3:6, -1], sol.y[6, -1]


def _predicted_ei(r1, v1, t_burn_s, sc, cfg, t0_s, target_unit):
    r_ei = (sc.length_m + cfg.targets.ei_altitude_m) / sc.length_m
    tof = time_to_radius(r1, v1, r_ei, descending=True)
    if not np.isfinite(tof):
        return None
    re, ve, _ = propagate(r1, v1, tof, want_stm=False)
    t = t_burn_s + tof * sc.time_s
    return ei_conditions(re * sc.length_m, ve * sc.velocity_mps, t, t0_s + t, cfg, target_unit)


def run(job):
    case, seq, profile = job
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence=seq, profile=PROFILES[profile])
    r, v = get_case(case).state(cfg.profile.mu_m3ps2)
    m = cfg.vehicle.mass_kg
    t0 = time.perf_counter()
    plan = plan_deorbit(0.0, r, v, m, cfg)
    out = {"case": case, "sequence": seq, "profile": profile, "converged": plan.converged,
           "solve_s": time.perf_counter() - t0}
    if not plan.converged:
        return out
    inner, sc = plan._inner, plan._inner.scales
    k = inner.seq.index("B")
    burn_s = float(inner.z[-len(inner.seq) + k] * sc.time_s)
    lead_s = inner.lead * sc.time_s
    # the state and costate at the start of the burn (after any coast of the plan)
    rc, vc = coast_si(r, v, plan.manual_coast_s + lead_s, cfg.profile.mu_m3ps2)
    r0, v0 = rc / sc.length_m, vc / sc.velocity_mps
    p0 = inner.z[:6]
    eng, m0 = inner.eng, inner.m0
    h = burn_s / sc.time_s
    out["burn_s"] = burn_s
    # ours
    r1, v1, _, _, _, _ = burn_arc(r0, v0, m0, p0[:3], p0[3:], h, inner.n_seg[k], eng)
    t_burn0 = plan.t0_s + lead_s
    pred = {"ours": _predicted_ei(r1, v1, burn_s, sc, cfg, t_burn0, plan.target_unit)}

    def ours_dir(dt):
        return plan.direction_at(lead_s + dt)
    # the steering's fastest turn: where the primer passes near zero the thrust direction
    # turns over within seconds, which the burn model's 40-s segments do not resolve
    ts = np.arange(0.0, burn_s, TURN_SAMPLE_S)
    dirs = np.array([ours_dir(t) for t in ts])
    cos = np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1.0, 1.0)
    out["max_turn_dps"] = float(np.degrees(np.arccos(cos)).max() / TURN_SAMPLE_S)
    # thesis
    r1t, v1t, w = thesis_burn(r0, v0, m0, p0[:3], p0[3:], h, eng)
    pred["thesis"] = _predicted_ei(r1t, v1t, burn_s, sc, cfg, t_burn0, plan.target_unit)

    def thesis_dir(dt):
        tau = dt / sc.time_s
        pv = math.cos(w * tau) * p0[3:] - math.sin(w * tau) / w * p0[:3]
        return pv / np.linalg.norm(pv)
    ends = {"ours": (r1, v1), "thesis": (r1t, v1t)}
    for name, fn in (("ours", ours_dir), ("thesis", thesis_dir)):
        rf, vf, mf = _burn_end(rc, vc, m, burn_s, fn, cfg)
        flown = fly_open_loop(_CoastToEI(t_burn0 + burn_s, plan.target_unit), rf, vf, mf, cfg)
        p = pred[name]
        if flown is None or p is None:
            out[name] = None
            continue
        rm, vm = ends[name]
        out[name] = {"burn_end_pos_err_m": float(np.linalg.norm(rf - rm * sc.length_m)),
                     "burn_end_vel_err_mps": float(np.linalg.norm(vf - vm * sc.velocity_mps)),
                     "fpa_miss_deg": flown["fpa_deg"] - p["fpa_deg"],
                     "speed_miss_mps": flown["speed_mps"] - p["speed_mps"],
                     "range_miss_km": (flown["range_angle_rad"] - p["range_angle_rad"]) * cfg.profile.r_ref_m / 1e3}
    return out


def render(rows, commit=None):
    lines = ["# Long burns: open-loop EI miss against burn length", "",
             f"`python -m validation.long_burns` (this file is generated; commit {commit or 'unknown'}). "
             "Each plan's burn (initial state and",
             "costate from the guidance's solution) is propagated by the thesis's single-arc linear-gravity model and by",
             "ours (segments of at most 40 s, mid-segment ω, perturbation correction); each model's steering is flown through",
             "DOP853 (inverse-square gravity, rtol 1e-12) and compared with the EI that model predicts after the exact",
             "coast. Miss = flown − predicted.", "",
             "Burn end: |Δr| m, |Δv| m/s of the model's burn-end state against the flown one. Turn: the fastest",
             "turn of our steering (°/s, sampled every 0.25 s). Where the primer passes near zero mid-burn the thrust",
             "direction turns over within seconds, and our burns then get segments short enough that it turns at most",
             "100° in one (`arcs.segments_for`, at most 4 times the 40-s rule; such BC plans need 2.5-3 times the",
             "propellant of the same case's BCB, which `--sequence auto` chooses).", "",
             "| case | seq | profile | burn s | turn °/s | thesis: burn end \\|Δr\\| m | \\|Δv\\| m/s | EI Δγ deg | ΔV m/s | Δrange km "
             "| ours: burn end \\|Δr\\| m | \\|Δv\\| m/s | EI Δγ deg | ΔV m/s | Δrange km |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in sorted((r for r in rows if r.get("burn_s")), key=lambda r: r["burn_s"]):
        cells = []
        for name in ("thesis", "ours"):
            x = r.get(name)
            cells += ["no EI"] * 5 if x is None else [
                f"{x['burn_end_pos_err_m']:.1f}", f"{x['burn_end_vel_err_mps']:.3f}", f"{x['fpa_miss_deg']:+.4f}",
                f"{x['speed_miss_mps']:+.3f}", f"{x['range_miss_km']:+.2f}"]
        lines.append(f"| {r['case']} | {r['sequence']} | {r['profile']} | {r['burn_s']:.0f} | "
                     f"{r.get('max_turn_dps', float('nan')):.2f} | " + " | ".join(cells) + " |")
    for r in rows:
        if not r.get("converged"):
            lines.append(f"\n{r['case']} {r['sequence']}: the plan did not converge.")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "docs" / "long_burns.md"))
    a = ap.parse_args(argv)
    with ProcessPoolExecutor(a.jobs) as ex:
        rows = list(ex.map(run, JOBS))
    text = render(rows, git_commit())
    Path(a.out).write_text(text)
    Path(a.out).with_suffix(".json").write_text(json.dumps(rows, indent=1, default=float))
    print(text)


if __name__ == "__main__":
    main()
