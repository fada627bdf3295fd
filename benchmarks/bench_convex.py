"""Convex method speed on this machine: compile, cold and warm solves, and optionally the
closed loop with ConvexGuidance and the plant.

    nice -n 10 .venv/bin/python benchmarks/bench_convex.py [--case circular-15] [--targets set3]
        [--repeat 5] [--warm-cycles 50] [--closed-loop] [--json out.json]

compile: the first solve_convex in the process (cvxpy builds and compiles the DPP problem once
         per node count; later solves only update its Parameters)
cold:    solve_convex from the indirect plan's ignition state, no warm start (fitted steered-burn
         guess, then successive convexification)
warm:    the re-solves of the burn's first --warm-cycles guidance cycles (1 s apart), each from
         the state the last plan flies to, warm-started from that plan (what ConvexGuidance
         does every second of the burn): median, p99 (the cli bench's rank rule) and max
closed loop: ConvexGuidance + sim_node.plant.Plant via closed_loop.fly; the EI miss and the
         guidance cycle times (first update = target point + ignition search)
dds:     `deorbit sim --method convex` over real DDS (sim and guidance nodes as processes, the
         recorder with --bag): the EI miss and the solve times the guidance node reported in its
         GuidanceStatus (cold: the first plan; warm: the re-solves in the burn), from the bag
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.convex import ConvexGuidance, solve_convex
from deorbit_guidance.convex.dynamics import coast, propagate_burn
from deorbit_guidance.planning import plan_deorbit
from deorbit_guidance.targets import TargetSpec
from deorbit_guidance.units import Scales


def stats(xs):
    xs = sorted(xs)
    return {"n": len(xs), "median_ms": statistics.median(xs), "p99_ms": xs[min(len(xs) - 1, int(0.99 * len(xs)))],
            "max_ms": xs[-1], "min_ms": xs[0]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", default="circular-15")
    ap.add_argument("--targets", default="set3")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--warm-cycles", type=int, default=50, help="warm re-solves along the burn, 1 s apart")
    ap.add_argument("--closed-loop", action="store_true")
    ap.add_argument("--dds", action="store_true", help="also `deorbit sim --method convex` over DDS")
    ap.add_argument("--domain-id", type=int, default=53, help="ROS_DOMAIN_ID of the --dds run")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    cfg = GuidanceConfig(targets=TargetSpec(name=a.targets))
    r, v = get_case(a.case).state(cfg.profile.mu_m3ps2)
    m0 = cfg.vehicle.mass_kg
    ind = plan_deorbit(0.0, r, v, m0, cfg)
    lead = [x for x in ind.arcs if x.kind == "burn"][0].start_s
    sc = Scales(cfg.profile.mu_m3ps2, m0, cfg.profile.r_ref_m)
    rc, vc = coast(r / sc.length_m, v / sc.velocity_mps, (ind.manual_coast_s + lead) / sc.time_s, 0.0)
    rc, vc = rc * sc.length_m, vc * sc.velocity_mps
    t_ig = ind.t0_s + lead
    out = {"case": a.case, "targets": a.targets}

    t = time.perf_counter()
    first = solve_convex(t_ig, rc, vc, m0, cfg, ind.target_unit, "BC")
    out["compile_and_cold_ms"] = (time.perf_counter() - t) * 1e3
    cold = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        p = solve_convex(t_ig, rc, vc, m0, cfg, ind.target_unit, "BC")
        cold.append((time.perf_counter() - t) * 1e3)
    out["cold"] = stats(cold)
    out["cold_socp_solves"] = p.socp_solves
    out["propellant_kg"] = {"convex": p.propellant_kg, "indirect": ind.propellant_kg,
                            "diff_pct": 100 * (p.propellant_kg / ind.propellant_kg - 1)}
    # the burn's guidance cycles: fly 1 s exactly along the last plan, re-solve from there warm
    c_nd = cfg.vehicle.thrust_n / cfg.vehicle.mass_flow_kgps / sc.velocity_mps
    x = (rc / sc.length_m, vc / sc.velocity_mps)
    plan, t_k, m_k = p, t_ig, m0
    warm, socps, props = [], [], []
    for _ in range(min(a.warm_cycles, int(p.burn_time_s) - 4)):
        tt = np.linspace(0.0, 1.0, 3)
        acc = cfg.vehicle.thrust_n / (m_k - cfg.vehicle.mass_flow_kgps * tt) / sc.accel_mps2
        u = np.array([plan.direction_at(t_k - plan.t0_s + dt) for dt in tt]) * acc[:, None]
        r1, v1, _ = propagate_burn(x[0], x[1], tt / sc.time_s, u, np.linalg.norm(u, axis=1), c_nd, 0.0)
        x, t_k, m_k = (r1[-1], v1[-1]), t_k + 1.0, m_k - cfg.vehicle.mass_flow_kgps
        t = time.perf_counter()
        w = solve_convex(t_k, x[0] * sc.length_m, x[1] * sc.velocity_mps, m_k, cfg, ind.target_unit, "BC", warm=plan)
        warm.append((time.perf_counter() - t) * 1e3)
        socps.append(w.socp_solves)
        if not w.converged:
            break
        plan = w
        props.append(m0 - m_k + w.propellant_kg)
    out["warm"] = stats(warm)
    out["warm_socp_solves"] = {"median": statistics.median(socps), "max": max(socps)}
    out["warm_converged"] = bool(w.converged)
    out["warm_cutoff_change_s"] = (plan.t0_s + plan.burn_time_s) - (t_ig + p.burn_time_s)
    out["warm_propellant_kg"] = {"first": props[0], "last": props[-1], "max_diff_pct": 100 * max(
        abs(q / p.propellant_kg - 1) for q in props)}
    assert first.converged and p.converged
    if a.closed_loop:
        from deorbit_guidance.closed_loop import fly
        g = ConvexGuidance(cfg)
        t = time.perf_counter()
        rep = fly(cfg, r, v, m0, guidance=g, case_name=a.case)
        fpa, speed = cfg.targets.ideal(rep["range_angle_rad"])
        ct = g.cycle_times_ms
        out["closed_loop"] = {"wall_s": time.perf_counter() - t, "reached": rep["reached"],
                              "fpa_miss_deg": rep["fpa_deg"] - fpa, "speed_miss_mps": rep["speed_mps"] - speed,
                              "propellant_kg": rep["propellant_kg"], "first_update_ms": ct[0],
                              "cycles_solved": len(ct) - 1, "cycle": stats(ct[1:]) if len(ct) > 1 else None}
    if a.dds:
        out["dds"] = dds_run(a.case, a.targets, a.domain_id)
    print(json.dumps(out, indent=1, default=float))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1, default=float)
    return 0


def dds_run(case, targets, domain_id, timeout_s=1500.0):
    """`deorbit sim --method convex` over DDS with a bag; the report and the solve times."""
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from deorbit_guidance.interfaces import PHASE_NAMES, STATUS_TOPIC, Phase
    from deorbit_guidance.recording.reader import read_bag
    with tempfile.TemporaryDirectory(prefix="bench_convex_dds_") as tmp:
        env = dict(os.environ, ROS_LOG_DIR=str(Path(tmp) / "ros"))
        t = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "sim", "--method", "convex", "--case", case,
                            "--targets", targets, "--domain-id", str(domain_id), "--json", "--quiet",
                            "--bag", str(Path(tmp) / "bag"), "--run-dir", str(Path(tmp) / "run"),
                            "--timeout-s", str(timeout_s)], capture_output=True, text=True, env=env,
                           timeout=timeout_s + 120)
        wall = time.perf_counter() - t
        if not p.stdout.strip().startswith("{"):
            return {"ok": False, "returncode": p.returncode, "stderr": p.stderr[-2000:]}
        rep = json.loads(p.stdout)
        solves = []                     # (phase, solve_time_ms) of the answers that solved
        for m in read_bag(Path(tmp) / "bag"):
            if m.topic.endswith(STATUS_TOPIC) and m.message.solve_time_ms > 0:
                solves.append((int(m.message.phase), float(m.message.solve_time_ms)))
    burn = [ms for ph, ms in solves[1:] if ph == int(Phase.BURN)]
    return {"ok": rep["ok"], "reached": rep["reached"], "wall_s": wall, "returncode": p.returncode,
            "fpa_err_deg": rep["verdict"]["fpa_err_deg"], "speed_err_mps": rep["verdict"]["speed_err_mps"],
            "propellant_kg": rep["propellant_kg"], "crossrange_km": rep["crossrange_km"],
            "command_timeouts": rep["command_timeouts"], "timeouts_burning": rep["timeouts_burning"],
            "cold_first_plan_ms": solves[0][1] if solves else None,
            "cold_phase": PHASE_NAMES.get(solves[0][0], "") if solves else None,
            "warm_burn": stats(burn) if burn else None,
            "solved_before_ignition": len([1 for ph, _ in solves[1:] if ph != int(Phase.BURN)]),
            "answer_latency_ms": rep.get("answer_latency_ms")}


if __name__ == "__main__":
    raise SystemExit(main())
