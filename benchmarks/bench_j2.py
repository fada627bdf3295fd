"""J2-aware guidance speed (guidance.gravity = j2): cold solves, outer loop, warm 1 Hz re-solves.

    .venv/bin/python benchmarks/bench_j2.py [--cases circular-15:CBC,circular-22:BC,elliptic-3:CBC]
        [--repeat 10] [--plant-gravity j2j3j4] [--out docs/bench_j2.txt]      (from the repo root)

Per case (CASE:SEQUENCE), mirroring benchmarks/bench_solve.py for the Keplerian guidance:
cold (c0):    planning.Solver(j2 config).solve from the state after the thesis's manual coast
              (whole orbits before the site passes, the outer loop's first solve), no warm start
cold (burn):  the same from the state at the end of the chosen plan's manual coast
outer loop:   the guidance's first update = plan_deorbit with gravity j2 (the Keplerian
              crossrange search, then the J2-aware solve of the chosen plan); timed once
warm:         every re-solve of a closed-loop flight (Plant with --plant-gravity, 1 s steps,
              previous plan as the start), split into the leading coast, the burn(s), all
Targets: issue 5 asks cold <= 300 ms and warm re-solve <= 20 ms median.
Writes the text to --out and the numbers to the same path with .json.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np

from deorbit_guidance.cases import get_case
from deorbit_guidance.closed_loop import make_plant
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.ei import achieved_ei
from deorbit_guidance.guidance import Guidance
from deorbit_guidance.interfaces import Phase
from deorbit_guidance.kepler import coast_si, orbital_period_s
from deorbit_guidance.planning import Solver, choose_target
from deorbit_guidance.targets import TargetSpec

COLD_LIMIT_MS = 300.0
WARM_MEDIAN_LIMIT_MS = 20.0
DEFAULT_CASES = "circular-15:CBC,circular-22:BC,elliptic-3:CBC"


def stats(xs):
    if not xs:
        return {"n": 0, "median_ms": None, "p90_ms": None, "max_ms": None}
    xs = sorted(xs)
    return {"n": len(xs), "median_ms": statistics.median(xs), "p90_ms": xs[max(0, math.ceil(0.9 * len(xs)) - 1)],
            "max_ms": xs[-1]}


def _fmt(s):
    if not s["n"]:
        return "n=   0"
    return (f"n={s['n']:4d}  median {s['median_ms']:8.2f} ms  p90 {s['p90_ms']:8.2f} ms  "
            f"max {s['max_ms']:8.2f} ms")


def bench_case(case, seq, targets, repeat, plant_gravity, log):
    cfg = GuidanceConfig(targets=TargetSpec(targets), sequence=seq, gravity="j2")
    mu = cfg.profile.mu_m3ps2
    r, v = get_case(case).state(mu)
    m = cfg.vehicle.mass_kg
    out = {"case": case, "sequence": seq, "targets": targets, "plant_gravity": plant_gravity}

    # closed loop: the first update is the outer loop, the others the warm re-solves
    g = Guidance(cfg)
    plant = make_plant(cfg, r, v, m, plant_gravity)
    coast, burn, fails, iters = [], [], 0, []
    first_ms = None
    wall0 = time.perf_counter()
    while not plant.done:
        st = plant.state
        t = time.perf_counter()
        o = g.update(st.t_s, st.r_m, st.v_mps, st.mass_kg)
        dt = (time.perf_counter() - t) * 1e3
        if first_ms is None:
            first_ms = dt
            if g.first_plan is None:            # recorded, and the next case is run
                out.update(error=f"no first plan: {o.reason}", outer_loop_ms=first_ms)
                for k in ("cold_c0", "cold_burn", "warm_coast", "warm_burn", "warm_all"):
                    out[k] = stats([])
                log(f"case {case} {seq} {targets}, plant {plant_gravity}: NO FIRST PLAN after "
                    f"{first_ms / 1e3:.1f} s: {o.reason}")
                return out
        elif o.phase in (Phase.COAST, Phase.BURN):
            (burn if o.phase == Phase.BURN else coast).append(dt)
            iters.append(o.iterations)
            fails += not o.converged
        plant.advance(1.0, o.engine_on, o.direction_eci, o.switch_after_s)
        if st.t_s > 86400.0:
            out["error"] = "EI not reached in a day"
            break
    fly_wall = time.perf_counter() - wall0
    fp = g.first_plan
    st = plant.ei_state if plant.ei_state is not None else plant.state
    ei = achieved_ei(st.r_m, st.v_mps, st.t_s, cfg.site, cfg.profile, g.target_point)
    gi, vi = cfg.targets.ideal(ei["range_angle_rad"])
    out.update(outer_loop_ms=first_ms, plan_sequence=fp.sequence, plan_burn_time_s=fp.burn_time_s,
               manual_coast_s=fp.manual_coast_s, flown_burn_time_s=plant.total_burn_time_s,
               ei_fpa_err_deg=ei["fpa_deg"] - gi, ei_speed_err_mps=ei["speed_mps"] - vi,
               ei_crossrange_km=ei["crossrange_km"], flight_wall_s=fly_wall,
               warm_coast=stats(coast), warm_burn=stats(burn), warm_all=stats(coast + burn),
               warm_not_converged=fails,
               warm_iterations_median=statistics.median(iters) if iters else None,
               warm_iterations_max=max(iters) if iters else None)

    # cold solves, no warm start
    tu = fp.target_unit
    pt = choose_target(0.0, r, v, replace(cfg, gravity="kepler"))
    period = orbital_period_s(r, v, mu)
    c0 = max((math.floor(pt.site_time_s / period) - 1) * period, 0.0)
    same_point = bool(np.allclose(pt.unit, tu))
    for name, c in (("cold_c0", c0 if same_point else None), ("cold_burn", fp.manual_coast_s)):
        if c is None:                          # the plan targets the other point: c0 is for it
            out[name] = stats([])
            out[name + "_note"] = "chosen plan targets the other intersection point"
            continue
        rc, vc = coast_si(r, v, c, mu)
        solver = Solver(cfg, seq, tu)
        times, bad = [], 0
        for _ in range(repeat):
            t = time.perf_counter()
            p = solver.solve(c, rc, vc, m)
            times.append((time.perf_counter() - t) * 1e3)
            bad += not p.converged
        out[name] = stats(times)
        out[name + "_not_converged"] = bad
        out[name + "_coast_s"] = c
    log(f"case {case} {seq} {targets}, plant {plant_gravity}: plan {fp.sequence} burn "
        f"{fp.burn_time_s:.1f} s, manual coast {fp.manual_coast_s:.0f} s; flown: EI Δγ "
        f"{out['ei_fpa_err_deg']:+.4f}°, ΔV {out['ei_speed_err_mps']:+.2f} m/s, crossrange "
        f"{out['ei_crossrange_km']:.0f} km ({fly_wall:.0f} s wall)")
    for key, label in (("cold_c0", "cold (c0)"), ("cold_burn", "cold (burn)")):
        extra = (f"  [{out[key + '_not_converged']} not converged]" if out.get(key + "_not_converged")
                 else "") + (f"  ({out[key + '_note']})" if key + "_note" in out else "")
        log(f"  {label:18s} {_fmt(out[key])}{extra}")
    log(f"  {'outer loop':18s} n=   1  {first_ms:8.1f} ms (plan_deorbit, j2)")
    for key, label in (("warm_coast", "warm, lead coast"), ("warm_burn", "warm, burn"),
                       ("warm_all", "warm, all")):
        log(f"  {label:18s} {_fmt(out[key])}")
    log(f"  warm iterations: median {out['warm_iterations_median']}, max {out['warm_iterations_max']}, "
        f"{fails} re-solve(s) not converged")
    return out


def _machine():
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    try:
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no",
                                "--", "deorbit_guidance", "sim_node"],
                               capture_output=True, text=True, timeout=5).stdout
        modified = sorted(line[3:] for line in dirty.splitlines() if line.strip())
    except (OSError, subprocess.SubprocessError):
        modified = []
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"cpu": cpu, "cores": os.cpu_count(), "load_avg_1_5_15": list(load),
            "python": platform.python_version(), "numpy": np.__version__, "commit": commit, "modified_files": modified,
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default=DEFAULT_CASES, help=f"CASE:SEQ,... (default {DEFAULT_CASES})")
    ap.add_argument("--targets", default="set3")
    ap.add_argument("--repeat", type=int, default=10, help="cold solves per state (default 10)")
    ap.add_argument("--plant-gravity", default="j2j3j4")
    ap.add_argument("--out", default=str(ROOT / "docs" / "bench_j2.txt"))
    a = ap.parse_args(argv)
    lines = []

    def log(msg):
        print(msg, flush=True)
        lines.append(msg)

    mach = _machine()
    log(f"J2-aware guidance speed (benchmarks/bench_j2.py), {mach['date']}, commit {mach['commit']}"
        + (f" with uncommitted changes to {', '.join(mach['modified_files'])}" if mach["modified_files"] else ""))
    log(f"machine: {mach['cpu']}, {mach['cores']} cores, load average at start "
        f"{' '.join(f'{x:.2f}' for x in mach['load_avg_1_5_15'])}; Python {mach['python']}, "
        f"numpy {mach['numpy']}")
    log(f"targets: cold <= {COLD_LIMIT_MS:g} ms, warm re-solve median <= {WARM_MEDIAN_LIMIT_MS:g} ms")
    # warm up imports and caches
    cfg = GuidanceConfig(gravity="j2", sequence="CBC")
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    Solver(cfg, "BC", np.array([1.0, 0.0, 0.0])).solve(0.0, r, v, cfg.vehicle.mass_kg)
    results = []
    for item in a.cases.split(","):
        case, _, seq = item.strip().partition(":")
        log("")
        results.append(bench_case(case, seq or "CBC", a.targets, a.repeat, a.plant_gravity, log))
        _save(a.out, lines + ["", "(incomplete: more cases to come)"], mach, results, None, None)
    log("")
    log("summary (median ms): case        cold(c0)  cold(burn)  warm coast  warm burn  warm all")
    for res in results:
        f = lambda s: "       —" if s["median_ms"] is None else f"{s['median_ms']:8.1f}"
        log(f"  {res['case']:<12s} {res['sequence']:<4s} {f(res['cold_c0'])}  {f(res['cold_burn'])}    "
            f"{f(res['warm_coast'])}   {f(res['warm_burn'])} {f(res['warm_all'])}")
    colds = [res[k]["median_ms"] for res in results for k in ("cold_c0", "cold_burn")
             if res[k]["median_ms"] is not None]
    warms = [res["warm_all"]["median_ms"] for res in results if res["warm_all"]["median_ms"] is not None]
    ok_cold = bool(colds) and max(colds) <= COLD_LIMIT_MS
    ok_warm = bool(warms) and max(warms) <= WARM_MEDIAN_LIMIT_MS
    log(f"cold (worst median) {max(colds) if colds else float('nan'):.1f} ms: "
        f"{'meets' if ok_cold else 'MISSES'} <= {COLD_LIMIT_MS:g} ms; warm (worst median) "
        f"{max(warms) if warms else float('nan'):.1f} ms: {'meets' if ok_warm else 'MISSES'} "
        f"<= {WARM_MEDIAN_LIMIT_MS:g} ms")
    out = _save(a.out, lines, mach, results, ok_cold, ok_warm)
    print(f"wrote {out} and {out.with_suffix('.json')}", file=sys.stderr)


def _save(path, lines, mach, results, ok_cold, ok_warm):
    """Text and JSON results (written after every case, so a long run keeps what it has)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(json.dumps(
        {"machine": mach, "limits": {"cold_ms": COLD_LIMIT_MS, "warm_median_ms": WARM_MEDIAN_LIMIT_MS},
         "meets_cold": ok_cold, "meets_warm": ok_warm, "cases": results}, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
