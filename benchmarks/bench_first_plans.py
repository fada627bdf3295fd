"""The guidance's first plan per catalogue case, as `deorbit validate` makes it (same options,
`cli/validate_job.job_setup`), without flying it: wall and CPU time, iterations, the plan.

    .venv/bin/python -m benchmarks.bench_first_plans --cases all --jobs 2 --out first_plans.json
    .venv/bin/python -m benchmarks.bench_first_plans --cases circular-15,elliptic-10 --profile thesis

Wall seconds are what issue 26's goal counts (median <= 5 s, worst <= 15 s, on an idle
machine); the count of shooting residuals evaluated is the cost that no load changes.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from deorbit_guidance.cases import CASES
from deorbit_guidance.cli.validate_job import job_setup


def _commit() -> str:
    root = Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


def first_plan(case: str, settings: dict) -> dict:
    """One case's first plan from its catalogue state at t = 0 (the guidance's _plan)."""
    from deorbit_guidance.guidance import Guidance
    from deorbit_guidance.shooting import ShootingProblem
    calls = [0]
    residual = ShootingProblem.residual

    def counted(self, *a, **k):
        calls[0] += 1
        return residual(self, *a, **k)
    ShootingProblem.residual = counted          # this worker only: the shooting residuals evaluated
    setup = job_setup(case, settings["guidance_gravity"], settings)
    g = Guidance(setup.config)
    w0, c0 = time.perf_counter(), time.process_time()
    plan = g._plan(0.0, setup.r0, setup.v0, setup.mass_kg)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    ShootingProblem.residual = residual
    burn = next((a for a in plan.arcs if a.kind == "burn"), None) if plan.converged else None
    return {"case": case, "wall_s": wall, "cpu_s": cpu, "iterations": plan.iterations, "residuals": calls[0],
            "converged": plan.converged, "usable": plan.usable, "sequence": plan.sequence,
            "reason": plan.reason, "propellant_kg": plan.propellant_kg if plan.converged else None,
            "burn_time_s": plan.burn_time_s if plan.converged else None,
            "ignition_s": plan.t0_s + burn.start_s if burn is not None else None,
            "ei_time_s": plan.t0_s + plan.ei.time_s if plan.converged and plan.ei is not None else None,
            "opportunity": None if plan.opportunity is None else plan.opportunity.index,
            "candidates": [{k: c[k] for k in ("sequence", "usable", "propellant_kg")} for c in plan.candidates or []]}


def _summary(rows, key):
    xs = sorted(r[key] for r in rows)
    return {"median": statistics.median(xs), "p90": xs[min(len(xs) - 1, int(0.9 * len(xs)))], "max": xs[-1]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="all", help="comma-separated names, or all")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--targets", default="set3")
    ap.add_argument("--sequence", default="auto")
    ap.add_argument("--profile", default="standard")
    ap.add_argument("--guidance-gravity", default="j2")
    ap.add_argument("--opportunity", default="")
    ap.add_argument("--out", help="write the rows and summary as JSON")
    ap.add_argument("--md", help="write the table as markdown")
    a = ap.parse_args(argv)
    cases = list(CASES) if a.cases == "all" else a.cases.split(",")
    settings = {"targets": a.targets, "sequence": a.sequence, "plant_gravity": "j2j3j4", "profile": a.profile,
                "vehicle": "shuttle-oms", "max_sim_time_s": 86400.0, "guidance_gravity": a.guidance_gravity,
                "opportunity": a.opportunity}
    load0 = os.getloadavg()
    with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as pool:
        rows = []
        for row in pool.map(first_plan, cases, [settings] * len(cases)):
            rows.append(row)
            print(f"{row['case']:12s} {row['sequence']:5s} usable={row['usable']!s:5s} "
                  f"propellant={row['propellant_kg'] or 0:9.1f} kg ignition={row['ignition_s'] or 0:8.0f} s "
                  f"wall={row['wall_s']:6.1f} s cpu={row['cpu_s']:6.1f} s residuals={row['residuals']}", flush=True)
    out = {"command": "python -m benchmarks.bench_first_plans " + " ".join(argv or os.sys.argv[1:]),
           "commit": _commit(), "settings": settings, "jobs": a.jobs, "load_avg_start": load0,
           "load_avg_end": os.getloadavg(), "wall_s": _summary(rows, "wall_s"), "cpu_s": _summary(rows, "cpu_s"),
           "residuals": _summary(rows, "residuals"), "usable": sum(r["usable"] for r in rows), "rows": rows}
    print(f"# {len(rows)} cases at {out['commit']}: usable {out['usable']}; wall median/p90/max "
          f"{out['wall_s']['median']:.1f}/{out['wall_s']['p90']:.1f}/{out['wall_s']['max']:.1f} s; cpu "
          f"{out['cpu_s']['median']:.1f}/{out['cpu_s']['p90']:.1f}/{out['cpu_s']['max']:.1f} s; residuals "
          f"{out['residuals']['median']:.0f}/{out['residuals']['p90']:.0f}/{out['residuals']['max']:.0f}; "
          f"load {load0[0]:.1f} -> {out['load_avg_end'][0]:.1f}")
    if a.out:
        Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    if a.md:
        Path(a.md).write_text(markdown(out))


def markdown(out) -> str:
    """The run as a page: command, commit, machine load, summary, one row per case."""
    w, c, n = out["wall_s"], out["cpu_s"], out["residuals"]
    lines = ["# First plans (`benchmarks/bench_first_plans.py`)", "",
             f"Written by `{out['command']}` at {out['commit']} ({out['jobs']} job(s); load average "
             f"{out['load_avg_start'][0]:.1f} at the start, {out['load_avg_end'][0]:.1f} at the end, 2 cores). "
             f"Settings: {out['settings']}. Each row is the guidance's first plan from the case's catalogue "
             "state at t = 0, made as `deorbit validate` makes it, not flown.", "",
             f"Usable {out['usable']} of {len(out['rows'])}. Wall s median / p90 / max: {w['median']:.1f} / "
             f"{w['p90']:.1f} / {w['max']:.1f}; CPU s {c['median']:.1f} / {c['p90']:.1f} / {c['max']:.1f}; "
             f"shooting residuals evaluated {n['median']:.0f} / {n['p90']:.0f} / {n['max']:.0f}.", "",
             "| case | sequence | usable | propellant kg | ignition s | EI s | opportunity | wall s | CPU s | residuals |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    def f(x, d=1):
        return "" if x is None else f"{x:.{d}f}"

    for r in out["rows"]:
        lines.append(f"| {r['case']} | {r['sequence']} | {'yes' if r['usable'] else 'no'} | {f(r['propellant_kg'])} | "
                     f"{f(r['ignition_s'], 0)} | {f(r['ei_time_s'], 0)} | {'' if r['opportunity'] is None else r['opportunity']} | "
                     f"{r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['residuals']} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
