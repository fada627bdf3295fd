"""`deorbit bench`: every speed figure of the project in one run, each beside a reference
measured in the same process and the goal it is held to (issue 17).

Reference costs: one scipy DOP853 simulation of the same plan from its state (burns + coast
to EI, rtol 1e-10: `open_loop.fly_open_loop`), and one universal-variable Kepler step
(ours; hapsira's too when it is installed). `--quick` (CI) runs each section with few
repeats and skips `--sequence auto` and the DDS run; no figure is asserted, the output is a
measurement.
"""
from __future__ import annotations

import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from deorbit_guidance.cases import get_case
from deorbit_guidance.closed_loop import fly, make_plant
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.errors import UsageError
from deorbit_guidance.guidance import Guidance
from deorbit_guidance.interfaces import Phase
from deorbit_guidance.kepler import coast_si, orbital_period_s, propagate
from deorbit_guidance.open_loop import fly_open_loop
from deorbit_guidance.planning import Solver, choose_target, plan_auto, plan_deorbit
from deorbit_guidance.recording.runconfig import git_revision, short_revision
from deorbit_guidance.targets import TargetSpec

# goals of issue 17, in units of the reference (DOP853 simulations of the plan) or seconds
GOALS = {
    "kepler.warm_median": ("dop853", 0.1), "kepler.cold_median": ("dop853", 1.0),
    "kepler.first_plan": ("dop853", 25.0), "j2.warm_median_ms": ("ms", 3.0),
    "j2.first_plan_s": ("s", 1.0), "j2.cold_median_ms": ("ms", 300.0),
    "loop.j2_auto_s": ("s", 5.0), "loop.dds_x_realtime": ("x", 2000.0),
    "convex.cold_median_ms": ("ms", 1000.0), "convex.warm_p99_ms": ("ms", 100.0),     # issue 31
}
_SIM_LOG = re.compile(r"^\[\w+\] \[(\d+\.\d+)\] \[sim_node\]: (.*)$")


def register(sub):
    p = sub.add_parser("bench", help="speed of the solver, the loop and DDS, beside same-run references")
    p.add_argument("--case", default="circular-15")
    p.add_argument("--quick", action="store_true", help="few repeats, no DDS run (CI)")
    p.add_argument("--skip-dds", action="store_true")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--out", help="also write the report as markdown (e.g. docs/bench.md)")
    p.set_defaults(func=run)


def _ms(f):
    t = time.perf_counter()
    out = f()
    return (time.perf_counter() - t) * 1e3, out


def _stats(xs):
    xs = sorted(xs)
    if not xs:
        return {"n": 0}
    return {"n": len(xs), "median_ms": statistics.median(xs), "p99_ms": xs[min(len(xs) - 1, int(0.99 * len(xs)))],
            "max_ms": xs[-1]}


def _cfg(targets, sequence="CBC", gravity="kepler"):
    return GuidanceConfig(targets=TargetSpec(targets), sequence=sequence, gravity=gravity)


def _c0(cfg, r, v):
    """The outer loop's first burn-start coast (whole orbits before the site passes)."""
    pt = choose_target(0.0, r, v, replace(cfg, gravity="kepler"))
    period = orbital_period_s(r, v, cfg.profile.mu_m3ps2)
    return max((math.floor(pt.site_time_s / period) - 1) * period, 0.0)


def _warm_solves(cfg, r, v, m, plant_gravity="kepler"):
    """Every warm re-solve of one closed-loop flight (ms), and the first plan (ms)."""
    g = Guidance(cfg)
    plant = make_plant(cfg, r, v, m, plant_gravity)
    warm, first = [], None
    while not plant.done and plant.t_s < 86400.0:
        st = plant.state
        dt, out = _ms(lambda st=st: g.update(st.t_s, st.r_m, st.v_mps, st.mass_kg))
        if first is None:
            first = dt
        elif out.phase in (Phase.COAST, Phase.BURN):
            warm.append(dt)
        plant.advance(1.0, out.engine_on, out.direction_eci, out.switch_after_s)
    return warm, first


def bench_reference(case, repeat):
    """ms of one DOP853 simulation of the plan (rtol 1e-10) and of one Kepler step."""
    cfg = _cfg("set3")
    r, v = get_case(case).state(cfg.profile.mu_m3ps2)
    m = cfg.vehicle.mass_kg
    plan = plan_deorbit(0.0, r, v, m, cfg)
    rc, vc = coast_si(r, v, plan.manual_coast_s, cfg.profile.mu_m3ps2)
    sims = [_ms(lambda: fly_open_loop(plan, rc, vc, m, cfg, rtol=1e-10))[0] for _ in range(repeat)]
    L = float(np.linalg.norm(r))
    T = math.sqrt(L ** 3 / cfg.profile.mu_m3ps2)
    r1, v1 = r / L, v * T / L
    n = 2000
    t0 = time.perf_counter()
    for k in range(n):
        propagate(r1, v1, 0.5 + 1e-4 * k, want_stm=False)
    ours_us = (time.perf_counter() - t0) / n * 1e6
    out = {"dop853_plan_ms": _stats(sims), "kepler_step_us": ours_us}
    try:                                   # a general-purpose library's universal-variable step
        from hapsira.core.propagation.vallado import vallado  # type: ignore[import-not-found]
        k_mu = cfg.profile.mu_m3ps2 / 1e9
        rk, vk = np.asarray(r) / 1e3, np.asarray(v) / 1e3
        vallado(k_mu, rk, vk, 600.0, 350)  # compile
        t0 = time.perf_counter()
        for k in range(n):
            vallado(k_mu, rk, vk, 600.0 + 0.1 * k, 350)
        out["hapsira_kepler_step_us"] = (time.perf_counter() - t0) / n * 1e6
    except ImportError:
        out["hapsira_kepler_step_us"] = None
    return out


def bench_kepler_solver(case, targets, repeat):
    cfg = _cfg(targets)
    r, v = get_case(case).state(cfg.profile.mu_m3ps2)
    m = cfg.vehicle.mass_kg
    plan_deorbit(0.0, r, v, m, cfg)                         # imports, compiled kernels
    firsts = [_ms(lambda: plan_deorbit(0.0, r, v, m, cfg))[0] for _ in range(max(1, repeat // 4))]
    c0 = _c0(cfg, r, v)
    rc, vc = coast_si(r, v, c0, cfg.profile.mu_m3ps2)
    plan = plan_deorbit(0.0, r, v, m, cfg)
    solver = Solver(cfg, "CBC", plan.target_unit)
    cold = [_ms(lambda: solver.solve(c0, rc, vc, m))[0] for _ in range(repeat)]
    warm, _ = _warm_solves(cfg, r, v, m)
    return {"first_plan": _stats(firsts), "cold": _stats(cold), "warm": _stats(warm)}


def bench_j2(case, repeat, auto=True):
    cfg = _cfg("set3", gravity="j2")
    r, v = get_case(case).state(cfg.profile.mu_m3ps2)
    m = cfg.vehicle.mass_kg
    warm, first = _warm_solves(cfg, r, v, m, "j2j3j4")
    c0 = _c0(cfg, r, v)
    rc, vc = coast_si(r, v, c0, cfg.profile.mu_m3ps2)
    plan = plan_deorbit(0.0, r, v, m, replace(cfg, gravity="kepler"))
    solver = Solver(cfg, "CBC", plan.target_unit)
    cold = [_ms(lambda: solver.solve(c0, rc, vc, m))[0] for _ in range(repeat)]
    out = {"first_plan_ms": first, "cold": _stats(cold), "warm": _stats(warm)}
    if auto:
        ms, plan = _ms(lambda: plan_auto(0.0, r, v, m, cfg))
        out.update(first_plan_auto_ms=ms, auto_sequence=plan.sequence)
    return out


def bench_convex(case, targets="set3", repeat=5, warm_cycles=50):
    """The convex method's BC solves from the indirect plan's ignition state: the first (numba
    kernels and Clarabel set up), cold ones, and the warm re-solves of the burn's first
    `warm_cycles` guidance cycles (1 s apart, each from the state the last plan flies to, warm
    from it: what ConvexGuidance does every second of the burn), beside the indirect plan's
    propellant."""
    from deorbit_guidance.convex import solve_convex
    from deorbit_guidance.convex.dynamics import coast, propagate_burn
    from deorbit_guidance.units import Scales
    cfg = GuidanceConfig(targets=TargetSpec(name=targets))
    r, v = get_case(case).state(cfg.profile.mu_m3ps2)
    m0 = cfg.vehicle.mass_kg
    ind = plan_deorbit(0.0, r, v, m0, cfg)
    lead = next(x for x in ind.arcs if x.kind == "burn").start_s
    sc = Scales(cfg.profile.mu_m3ps2, m0, cfg.profile.r_ref_m)
    rc, vc = coast(r / sc.length_m, v / sc.velocity_mps, (ind.manual_coast_s + lead) / sc.time_s, 0.0)
    rc, vc = rc * sc.length_m, vc * sc.velocity_mps
    t_ig = ind.t0_s + lead
    first_ms, _ = _ms(lambda: solve_convex(t_ig, rc, vc, m0, cfg, ind.target_unit, "BC"))
    cold, p = [], None
    for _ in range(repeat):
        ms, p = _ms(lambda: solve_convex(t_ig, rc, vc, m0, cfg, ind.target_unit, "BC"))
        cold.append(ms)
    assert p is not None
    out = {"targets": targets, "first_ms": first_ms, "cold": _stats(cold), "cold_socp_solves": p.socp_solves,
           "converged": bool(p.converged), "propellant_kg": p.propellant_kg,
           "indirect_propellant_kg": ind.propellant_kg}
    if not p.converged:
        out["reason"] = p.reason
        return out
    c_nd = cfg.vehicle.thrust_n / cfg.vehicle.mass_flow_kgps / sc.velocity_mps
    x = (rc / sc.length_m, vc / sc.velocity_mps)
    plan, t_k, m_k = p, t_ig, m0
    warm, socps, props = [], [], []
    for _ in range(min(warm_cycles, int(p.burn_time_s) - 4)):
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
            out["warm_reason"] = w.reason
            break
        plan = w
        props.append(m0 - m_k + w.propellant_kg)
    out.update(warm=_stats(warm), warm_socp_solves_max=max(socps, default=0),
               warm_socp_solves_median=statistics.median(socps) if socps else 0,
               warm_propellant_max_diff_pct=max((100 * abs(q / p.propellant_kg - 1) for q in props), default=None),
               warm_cutoff_change_s=(plan.t0_s + plan.burn_time_s) - (t_ig + p.burn_time_s))
    return out


def bench_loop(case, auto=True):
    """Wall seconds of whole closed-loop flights in-process."""
    out = {}
    runs = [("kepler_cbc", _cfg("set3"), "kepler")] + ([("j2_auto", _cfg("set3", "auto", "j2"), "j2j3j4")] if auto else [])
    for name, cfg, plant in runs:
        r, v = get_case(case).state(cfg.profile.mu_m3ps2)
        t = time.perf_counter()
        rep = fly(cfg, r, v, plant_gravity=plant, case_name=case)
        wall = time.perf_counter() - t
        out[name] = {"wall_s": wall, "sim_time_s": rep["sim_time_s"], "x_realtime": rep["sim_time_s"] / wall,
                     "reached": rep["reached"]}
    return out


def _loop_wall(log_text):
    """Wall seconds between the sim node's 'peers matched' and 'EI reached' lines."""
    t0 = t1 = None
    for line in log_text.splitlines():
        m = _SIM_LOG.match(line)
        if m and m.group(2).startswith("peers matched"):
            t0 = float(m.group(1))
        elif m and ("EI reached" in m.group(2) or "stopped before EI" in m.group(2)):
            t1 = float(m.group(1))
    return None if t0 is None or t1 is None else t1 - t0


def bench_dds(case, executor="events", bag=False):
    """`deorbit sim` over DDS (lockstep): whole-run and loop-only speed, the nodes spinning
    `executor` (nodes/executor.py; 'single' is the reference: rclpy's SingleThreadedExecutor);
    with `bag`, the recorder too (part of the step: the plant waits for it when it lags)."""
    with tempfile.TemporaryDirectory(prefix="deorbit-bench-") as tmp:
        env = dict(os.environ, ROS_LOG_DIR=str(Path(tmp) / "ros_log"), DEORBIT_EXECUTOR=executor)
        cmd = [sys.executable, "-m", "deorbit_guidance.cli", "sim", "--json", "--quiet", "--case", case,
               "--targets", "set3", "--sequence", "CBC", "--run-dir", str(Path(tmp) / "run"),
               "--domain-id", str(1 + (os.getpid() + 17) % 100)] + (["--bag", str(Path(tmp) / "bag")] if bag else [])
        t = time.perf_counter()
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t
        if res.returncode != 0:
            return {"error": f"deorbit sim exited {res.returncode}: {res.stderr.strip()[-300:]}"}
        d = json.loads(res.stdout)
        log = Path(tmp) / "run" / "sim_node.log"
        loop = _loop_wall(log.read_text()) if log.exists() else None
    return {"executor": executor, "bag": bag, "sim_time_s": d["sim_time_s"], "wall_s": wall,
            "x_realtime": d["sim_time_s"] / wall, "loop_wall_s": loop,
            "loop_x_realtime": None if not loop else d["sim_time_s"] / loop,
            "answer_latency_ms": d.get("answer_latency_ms")}


def _machine():
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    commit = short_revision(git_revision(Path(__file__).resolve().parent))
    return {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "python": platform.python_version(), "commit": commit, "load_avg": [round(x, 2) for x in load]}


def _lines(fig):
    """The report: each figure, its reference ratio and its goal."""
    ref = fig["reference"]["dop853_plan_ms"]["median_ms"]
    L = [f"machine: {fig['machine']}",
         f"reference: one DOP853 simulation of the plan (rtol 1e-10) {ref:.2f} ms; one Kepler step "
         f"{fig['reference']['kepler_step_us']:.1f} us (ours)"
         + (f", {fig['reference']['hapsira_kepler_step_us']:.1f} us (hapsira)"
            if fig["reference"]["hapsira_kepler_step_us"] else ", hapsira not installed")]

    def row(name, ms, goal_key=None):
        goal = GOALS.get(goal_key)
        g = ""
        if goal:
            unit, lim = goal
            val = {"dop853": ms / ref, "ms": ms, "s": ms / 1e3}.get(unit)
            g = f"  goal <= {lim:g} {'DOP853 sims' if unit == 'dop853' else unit}: {'met' if val <= lim else 'not met'}"
        L.append(f"  {name:34s} {ms:10.2f} ms  = {ms / ref:7.3f} x DOP853{g}")

    for tg in ("set3", "set5"):
        k = fig["kepler"][tg]
        L.append(f"Keplerian {fig['case']} {tg} CBC:")
        row("first plan (plan_deorbit)", k["first_plan"]["median_ms"], "kepler.first_plan")
        row("cold solve, median", k["cold"]["median_ms"], "kepler.cold_median")
        row("cold solve, p99", k["cold"]["p99_ms"])
        row("warm re-solve, median", k["warm"]["median_ms"], "kepler.warm_median")
        row("warm re-solve, p99", k["warm"]["p99_ms"])
    j = fig["j2"]
    L.append(f"J2-aware {fig['case']} set3 CBC (J2-J4 plant):")
    row("first plan", j["first_plan_ms"], "j2.first_plan_s")
    if "first_plan_auto_ms" in j:
        row(f"first plan, --sequence auto ({j['auto_sequence']})", j["first_plan_auto_ms"])
    row("cold solve, median", j["cold"]["median_ms"], "j2.cold_median_ms")
    row("warm re-solve, median", j["warm"]["median_ms"], "j2.warm_median_ms")
    row("warm re-solve, p99", j["warm"]["p99_ms"])
    c = fig.get("convex")
    if c is not None:
        L.append(f"convex (SOCP) {fig['case']} {c['targets']} BC from the indirect plan's ignition state:")
        if c["converged"]:
            row("first solve (kernels, solver set up)", c["first_ms"])
            row(f"cold solve, median ({c['cold_socp_solves']} SOCPs)", c["cold"]["median_ms"], "convex.cold_median_ms")
            row("warm re-solve, median", c["warm"]["median_ms"])
            row(f"warm re-solve, p99 (n {c['warm']['n']}, <= {c['warm_socp_solves_max']} SOCPs)",
                c["warm"]["p99_ms"], "convex.warm_p99_ms")
            L.append(f"  propellant {c['propellant_kg']:.2f} kg, indirect {c['indirect_propellant_kg']:.2f} kg "
                     f"({100 * (c['propellant_kg'] / c['indirect_propellant_kg'] - 1):+.4f} %)"
                     + (f"; a warm re-solve failed: {c['warm_reason']}" if "warm_reason" in c else ""))
        else:
            L.append(f"  cold solve did not converge: {c['reason']}")
    L.append("closed loop in-process (whole flight):")
    for name, d in fig["loop"].items():
        goal = "  goal <= 5 s: " + ("met" if d["wall_s"] <= 5.0 else "not met") if name == "j2_auto" else ""
        L.append(f"  {name:34s} {d['wall_s']:8.2f} s wall, {d['x_realtime']:8.0f} x real time{goal}")
    for key, label in (("dds_recorded", "closed loop over DDS (lockstep), recorder on"),
                       ("dds", "closed loop over DDS (lockstep), no recorder"),
                       ("dds_reference", "  reference: no recorder, rclpy's SingleThreadedExecutor")):
        d = fig.get(key)
        if d and "error" not in d:
            lx = d["loop_x_realtime"]
            lat = d.get("answer_latency_ms") or {}
            goal = (f", goal >= 2000 x: {'met' if lx and lx >= 2000 else 'not met'}" if key == "dds_recorded" else "")
            L.append(f"{label}: {d['wall_s']:.2f} s wall, {d['x_realtime']:.0f} x real time (whole run); "
                     f"loop alone {lx if lx is None else round(lx)} x{goal}"
                     + (f"; answer latency median {lat['median']:.3f} ms, p99 {lat['p99']:.3f} ms"
                        if lat.get("count") else ""))
        elif d:
            L.append(f"{label}: {d['error']}")
    return L


def run(args):
    try:
        get_case(args.case)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    rep = 3 if args.quick else 20
    fig = {"case": args.case, "quick": bool(args.quick), "machine": _machine(),
           "reference": bench_reference(args.case, rep),
           "kepler": {tg: bench_kepler_solver(args.case, tg, rep) for tg in ("set3", "set5")},
           "j2": bench_j2(args.case, max(2, rep // 2), auto=not args.quick),
           "convex": bench_convex(args.case, "set3", repeat=2 if args.quick else 5,
                                  warm_cycles=5 if args.quick else 50),
           "loop": bench_loop(args.case, auto=not args.quick)}
    if not (args.quick or args.skip_dds):
        fig["dds_recorded"] = bench_dds(args.case, bag=True)
        fig["dds"] = bench_dds(args.case)
        fig["dds_reference"] = bench_dds(args.case, "single")
    lines = _lines(fig)
    print(json.dumps(fig, indent=1, default=float) if args.json else "\n".join(lines))
    if args.out:
        cmd = "deorbit bench" + (" --quick" if args.quick else "") + (" --skip-dds" if args.skip_dds else "")
        text = (f"# Speed (`{cmd}`)\n\nWritten by `{cmd} --out {args.out}`; every figure is from one run on "
                f"the machine below, each beside the same-run reference.\n\n```\n" + "\n".join(lines) + "\n```\n")
        try:
            Path(args.out).write_text(text)
        except OSError as exc:
            raise UsageError(f"cannot write {args.out}: {exc.strerror}") from None
    return 0
