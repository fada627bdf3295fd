"""`deorbit validate`: fly catalogue cases closed loop (in-process) and tabulate the EI accuracy.

Every (case, guidance gravity) pair is one job: `closed_loop.fly` - the same Plant, Guidance
and step order as `deorbit sim --in-process` - in a worker process of its own (up to --jobs
at a time, default all cores). A job that raises, does not reach EI or runs past
--case-timeout-s becomes a row that says so; it never stops the sweep. Each finished row is
appended (and fsynced) to OUT_JSON.partial.jsonl as soon as it is known, so a sweep stopped
by Ctrl-C, a crash or a kill loses nothing: `--resume` runs only the rows not recorded yet
with the same settings. When every job is done, OUT_JSON (all rows, summary) and OUT_MD
(summary, Kepler-vs-J2 misses, one table per guidance gravity) are written.

Errors are against the targeting functions at the achieved range angle Θ_EI to the targeted
point: Δγ = γ_EI − γ*(Θ_EI), ΔV = V_EI − V*(Θ_EI). A row passes when EI is reached,
|Δγ| ≤ 0.02°, |ΔV| ≤ 2 m/s and the EI crossrange is within the guidance's tolerance. With
`--sequence auto`, "auto least" says whether the chosen plan's propellant is within 0.1 % of
the least of the valid (converged) candidates.

`--render` writes the tables from the recorded rows without running anything. The job and its
row are in `validate_job`, the tables in `validate_md`, the process pool is `fanout`.

Exit 0: every row reached EI and every J2-guidance row passes; 1: otherwise (the tables
say which); 2: bad input; 130: interrupted (rerun with --resume).
"""
from __future__ import annotations

import json
import math
import os
import shlex
import signal
import sys
import time
from pathlib import Path

from deorbit_guidance.cases import parse_case_list
from deorbit_guidance.closed_loop import DEFAULT_MAX_TIME_S
from deorbit_guidance.config import GRAVITY_CHOICES, SEQUENCE_CHOICES
from deorbit_guidance.constants import PROFILES, SITES, VEHICLES
from deorbit_guidance.errors import UsageError
from deorbit_guidance.target_sets import TARGET_SETS
from sim_node.gravity import GRAVITY_MODELS

from .fanout import Job, fan_out
from .validate_job import append_partial, blank_row, describe, job_key, job_setup, read_partial, run_job
from .validate_md import build_result, fmt, git_commit, git_dirty, render_md

DEFAULT_CASES = "circular-1..28,elliptic-1..30"
DEFAULT_OUT_MD = "docs/validation_closed_loop.md"
DEFAULT_OUT_JSON = "docs/validation_closed_loop.json"
DEFAULT_CASE_TIMEOUT_S = 1800.0
KILL_GRACE_S = 60.0                # after the in-worker timeout, the parent kills the worker
STATUS_EVERY_S = 60.0              # parent: a line listing the running jobs
IDEAL_SETS = tuple(n for n, s in TARGET_SETS.items() if s.has_ideal)   # sets with a γ*, V* to compare against


def register(subparsers):
    p = subparsers.add_parser(
        "validate", help="closed-loop validation sweep over the catalogue cases (tables in docs/)",
        description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default=DEFAULT_CASES, metavar="LIST",
                   help="comma-separated names, ranges (circular-1..28) or 'all' "
                        f"(default {DEFAULT_CASES})")
    p.add_argument("--targets", default="set3", choices=IDEAL_SETS)
    p.add_argument("--sequence", default="auto", choices=SEQUENCE_CHOICES)
    p.add_argument("--plant-gravity", default="j2j3j4", choices=GRAVITY_MODELS)
    p.add_argument("--guidance-gravity", default="kepler,j2", metavar="LIST",
                   help=f"one or more of {', '.join(GRAVITY_CHOICES)}, comma-separated "
                        "(default kepler,j2)")
    p.add_argument("--profile", default="standard", choices=sorted(PROFILES))
    p.add_argument("--opportunity", metavar="POLICY",
                   help="which pass over the site (guidance.opportunity; default: the profile's)")
    p.add_argument("--vehicle", default="shuttle-oms", choices=sorted(VEHICLES))
    p.add_argument("--site", metavar="LAT,LON",
                   help=f"landing site, degrees, or a name ({', '.join(SITES)}; default ksc)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="worker processes (default: all cores)")
    p.add_argument("--case-timeout-s", type=float, default=DEFAULT_CASE_TIMEOUT_S,
                   help=f"wall-clock limit of one job (default {DEFAULT_CASE_TIMEOUT_S:g})")
    p.add_argument("--max-sim-time-s", type=float, default=DEFAULT_MAX_TIME_S,
                   help="a job stops if EI is not reached within this simulated time")
    p.add_argument("--out-md", default=DEFAULT_OUT_MD, metavar="PATH")
    p.add_argument("--out-json", default=DEFAULT_OUT_JSON, metavar="PATH")
    p.add_argument("--resume", action="store_true",
                   help="reuse the rows recorded in OUT_JSON.partial.jsonl (same settings)")
    p.add_argument("--retry-failed", action="store_true",
                   help="with --resume: run again the recorded rows that did not reach EI")
    p.add_argument("--render", action="store_true",
                   help="run nothing: write OUT_MD/OUT_JSON from the recorded rows (like --resume; "
                        "rows not recorded yet are left out and the tables say so)")
    p.add_argument("--json", action="store_true", help="also print the result JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def parse_cases(text: str) -> list:
    """'circular-1..3,elliptic-5,all' -> case names in the given order, no repeats."""
    try:
        return parse_case_list(text)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def parse_gravities(text: str) -> list:
    items = [s.strip() for s in str(text).split(",")]
    if items in (["both"], ["all"]):
        return list(GRAVITY_CHOICES)
    out = []
    for g in items:
        if g not in GRAVITY_CHOICES:
            raise UsageError(f"--guidance-gravity: {g!r} is not one of {', '.join(GRAVITY_CHOICES)}")
        if g not in out:
            out.append(g)
    return out


def settings_of(args) -> dict:
    return {"targets": args.targets, "sequence": args.sequence, "plant_gravity": args.plant_gravity,
            "profile": args.profile, "vehicle": args.vehicle, "site": args.site or "ksc",
            "max_sim_time_s": float(args.max_sim_time_s), "opportunity": args.opportunity or ""}


def check_args(args):
    cases = parse_cases(args.cases)
    gravities = parse_gravities(args.guidance_gravity)
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    for name, val in (("--case-timeout-s", args.case_timeout_s),
                      ("--max-sim-time-s", args.max_sim_time_s)):
        if not (math.isfinite(val) and val > 0):
            raise UsageError(f"{name} must be a finite number > 0, got {val}")
    if args.retry_failed and not args.resume:
        raise UsageError("--retry-failed needs --resume")
    if args.render and args.retry_failed:
        raise UsageError("--render runs nothing; drop --retry-failed")
    settings = settings_of(args)
    for g in gravities:                      # the same checks as `deorbit sim` (site, ...)
        job_setup(cases[0], g, settings)
    for path in (args.out_md, args.out_json):
        if Path(path).is_dir():
            raise UsageError(f"{path} is a directory")
    return cases, gravities, settings


# --- the sweep (parent) -----------------------------------------------------------------
def _job(send, case, gravity, settings, timeout_s):
    """In the worker: one job; heartbeats ("hb", sim t, phase) go to the parent."""
    return run_job(case, gravity, settings, timeout_s,
                   lambda t, phase: send("hb", float(t), str(phase)))


def sweep(jobs, settings, n_workers, timeout_s, partial: Path, done: dict, log, quiet=False, commit=None):
    """Run `jobs` [(case, gravity)] in worker processes; rows go into `done` and `partial`
    as they finish, each with the `commit` it ran at. KeyboardInterrupt stops the workers
    and propagates."""
    total = len(jobs) + len(done)
    count = {"finished": len(done), "last_status": time.monotonic()}

    def where(job):
        hb = job.state.get("hb")
        return f" at sim t {hb[0]:.0f} s, phase {hb[1]}" if hb else ""

    def on_message(job, msg):
        if msg[0] == "hb":
            job.state["hb"] = msg[1:]

    def on_done(job, outcome, value):
        case, gravity = job.key
        if outcome == "result":
            row = value
        elif outcome == "error":
            row = blank_row(case, gravity, settings, "error", value)
        elif outcome == "died":
            row = blank_row(case, gravity, settings, "error",
                            f"worker process died (exit code {value}){where(job)}", job.wall_s)
        else:
            row = blank_row(case, gravity, settings, "timeout",
                            f"killed after {job.wall_s:.0f} s{where(job)}", job.wall_s)
        count["finished"] += 1
        if commit:
            row["commit"] = commit
        done[job_key(case, gravity)] = row
        append_partial(partial, row)
        if not quiet:
            log(f"[{count['finished']}/{total}] {case} {gravity}: {describe(row)}")

    def on_tick(running):
        now = time.monotonic()
        if quiet or now - count["last_status"] < STATUS_EVERY_S:
            return
        count["last_status"] = now
        parts = []
        for job in running:
            hb = job.state.get("hb")
            parts.append(f"{job.key[0]} {job.key[1]} {job.age_s:.0f} s"
                         + (f" (sim t {hb[0]:.0f} s, {hb[1]})" if hb else ""))
        log(f"[{count['finished']}/{total}] running: " + "; ".join(parts))

    fan_out([Job((c, g), (c, g, settings, timeout_s), name=f"validate-{c}-{g}") for c, g in jobs],
            _job, n_workers, timeout_s=timeout_s + KILL_GRACE_S, on_done=on_done,
            on_message=on_message, on_tick=on_tick)


def _write(path, text):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def command_line(args, cases, gravities) -> str:
    """The command that reproduces this sweep (every setting spelled out)."""
    parts = ["deorbit", "validate", "--cases", args.cases, "--guidance-gravity", ",".join(gravities),
             "--plant-gravity", args.plant_gravity, "--targets", args.targets,
             "--sequence", args.sequence, "--profile", args.profile]
    if args.vehicle != "shuttle-oms":
        parts += ["--vehicle", args.vehicle]
    if args.site:
        parts += ["--site", args.site]
    if args.jobs:
        parts += ["--jobs", str(args.jobs)]
    parts += ["--case-timeout-s", f"{args.case_timeout_s:g}"]
    return " ".join(shlex.quote(p) for p in parts)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def run(args):
    cases, gravities, settings = check_args(args)
    log = lambda msg: print(msg, file=sys.stderr, flush=True)
    partial = Path(str(args.out_json) + ".partial.jsonl")
    partial.parent.mkdir(parents=True, exist_ok=True)
    command = command_line(args, cases, gravities)
    done = {}
    if args.resume or args.render:
        recorded = read_partial(partial, settings, log)
        keys = {job_key(c, g) for c in cases for g in gravities}
        done = {k: r for k, r in recorded.items() if k in keys
                and not (args.retry_failed and r["status"] != "reached")}
    elif partial.exists() and partial.stat().st_size > 0:
        prev = partial.with_name(partial.name.replace(".partial.jsonl", ".prev.partial.jsonl"))
        os.replace(partial, prev)
        log(f"deorbit validate: earlier partial results moved to {prev} (use --resume to reuse them)")
    jobs = [] if args.render else [(c, g) for c in cases for g in gravities if job_key(c, g) not in done]
    n_workers = max(1, min(args.jobs or os.cpu_count() or 1, len(jobs) or 1))
    if not args.quiet:
        log(f"deorbit validate: {len(cases)} case(s) x {len(gravities)} guidance gravity: "
            f"{len(done)} recorded, {len(jobs)} to run on {n_workers} worker(s); "
            f"partial results in {partial}")
    code = (git_commit(), git_dirty())         # the code the workers run (forked from here)
    t0 = time.monotonic()
    old = {sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        sweep(jobs, settings, n_workers, args.case_timeout_s, partial, done, log, args.quiet,
              code[0] + ("+modified" if code[1] else "") if code[0] else None)
    except KeyboardInterrupt:
        log(f"deorbit validate: interrupted; {len(done)} row(s) recorded in {partial}; "
            "rerun with --resume to finish")
        return 130
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    result = build_result(cases, gravities, settings, done, command.strip(), time.monotonic() - t0,
                          None if args.render else code)
    _write(args.out_json, json.dumps(result, indent=1, allow_nan=False) + "\n")
    _write(args.out_md, render_md(result))
    if args.json:
        print(json.dumps(result, indent=1, allow_nan=False))
    if not args.quiet:
        for g in gravities:
            m = result["summary"][g]
            log(f"deorbit validate: {g} guidance: {m['passed']}/{m['rows']} pass, max |Δγ| "
                f"{fmt(m['max_abs_fpa_err_deg'], '.4f')} deg, max |ΔV| {fmt(m['max_abs_speed_err_mps'], '.2f')} m/s")
        log(f"deorbit validate: wrote {args.out_md} and {args.out_json}")
    rows = result["rows"]
    ok = result["complete"] and all(r["reached"] for r in rows) and all(r["passed"] for r in rows
                                                  if r["guidance_gravity"] == "j2")
    return 0 if ok else 1
