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

`--render` writes the tables from the recorded rows without running anything.

Exit 0: every row reached EI and every J2-guidance row passes; 1: otherwise (the tables
say which); 2: bad input; 130: interrupted (rerun with --resume).
"""
from __future__ import annotations

import json
import math
import multiprocessing as mp
import multiprocessing.connection
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

from .cli import UsageError
from .config import GRAVITY_CHOICES, SEQUENCE_CHOICES
from .constants import PROFILES, SITES, VEHICLES

FPA_TOL_DEG = 0.02
SPEED_TOL_MPS = 2.0
AUTO_TOL = 1e-3                    # auto may pick a plan at most 0.1 % above the least
DEFAULT_CASES = "circular-1..28,elliptic-1..30"
DEFAULT_OUT_MD = "docs/validation_closed_loop.md"
DEFAULT_OUT_JSON = "docs/validation_closed_loop.json"
DEFAULT_CASE_TIMEOUT_S = 1800.0
KILL_GRACE_S = 60.0                # after the in-worker timeout, the parent kills the worker
HEARTBEAT_EVERY_S = 5.0            # worker -> parent: sim time and phase
STATUS_EVERY_S = 60.0              # parent: a line listing the running jobs
IDEAL_SETS = ("set1", "set3", "set5")   # sets with a γ*, V* to compare against
EI_FIELDS = ("time_s", "altitude_m", "speed_mps", "fpa_deg", "range_angle_rad", "crossrange_km")
SETTING_KEYS = ("targets", "sequence", "plant_gravity", "profile", "vehicle", "site",
                "max_sim_time_s")


def register(subparsers):
    from .closed_loop import DEFAULT_MAX_TIME_S
    from .launcher import PLANT_GRAVITIES
    p = subparsers.add_parser(
        "validate", help="closed-loop validation sweep over the catalogue cases (tables in docs/)",
        description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default=DEFAULT_CASES, metavar="LIST",
                   help="comma-separated names, ranges (circular-1..28) or 'all' "
                        f"(default {DEFAULT_CASES})")
    p.add_argument("--targets", default="set3", choices=IDEAL_SETS)
    p.add_argument("--sequence", default="auto", choices=SEQUENCE_CHOICES)
    p.add_argument("--plant-gravity", default="j2j3j4", choices=PLANT_GRAVITIES)
    p.add_argument("--guidance-gravity", default="kepler,j2", metavar="LIST",
                   help=f"one or more of {', '.join(GRAVITY_CHOICES)}, comma-separated "
                        "(default kepler,j2)")
    p.add_argument("--profile", default="standard", choices=sorted(PROFILES))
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


# --- input -------------------------------------------------------------------------------
def parse_cases(text: str) -> list:
    """'circular-1..3,elliptic-5,all' -> case names in the given order, no repeats."""
    from .cases import parse_case_list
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
            "max_sim_time_s": float(args.max_sim_time_s)}


def _sim_parser():
    """`deorbit sim`'s own parser: its options, defaults and checks are reused as they are."""
    from .cli import _Parser
    from . import launcher
    parser = _Parser(prog="deorbit")
    launcher.register(parser.add_subparsers(dest="command", parser_class=_Parser))
    return parser


def job_setup(case: str, gravity: str, settings: dict):
    """launcher.Setup (config, initial state, plant gravity) of one job, built by the
    option handling of `deorbit sim` (raises UsageError on bad input)."""
    from .launcher import build_setup
    argv = ["sim", "--case", case, "--in-process", "--targets", settings["targets"],
            "--sequence", settings["sequence"], "--plant-gravity", settings["plant_gravity"],
            "--guidance-gravity", gravity, "--profile", settings["profile"],
            "--vehicle", settings["vehicle"], "--max-sim-time-s", repr(settings["max_sim_time_s"])]
    if settings.get("site") and settings["site"] != "ksc":
        argv += ["--site", settings["site"]]
    return build_setup(_sim_parser().parse_args(argv))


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


# --- one job (in a worker process) --------------------------------------------------------
class _CaseTimeout(BaseException):
    """Raised by SIGALRM in the worker (a BaseException: the loop's `except Exception`
    around guidance updates must not swallow it)."""


class _Abort(BaseException):
    """The job cannot go on (e.g. no first plan: the guidance would re-plan every second)."""


def _clean(x):
    """JSON-safe: NaN/inf -> None, numpy scalars -> float."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, (int, str)):
        return x
    try:
        f = float(x)
    except (TypeError, ValueError):
        return str(x)
    return f if math.isfinite(f) else None


def job_key(case, gravity):
    return f"{case}|{gravity}"


def blank_row(case, gravity, settings, status, reason="", wall_time_s=0.0) -> dict:
    row = {"case": case, "guidance_gravity": gravity,
           "settings": {k: settings[k] for k in SETTING_KEYS},   # of the sweep (resume key)
           "plant_gravity": settings["plant_gravity"], "targets": settings["targets"],
           "sequence_requested": settings["sequence"], "status": status, "reason": reason, "reached": False, "sequence": None,
           "candidates": [], "auto_least_ok": None, "auto_excess_pct": None,
           "planned_burn_time_s": None, "planned_propellant_kg": None, "manual_coast_s": None,
           "first_solve_ms": None, "burn_time_s": None, "propellant_kg": None,
           **{f"ei_{k}": None for k in EI_FIELDS},
           "ideal_fpa_deg": None, "ideal_speed_mps": None, "fpa_err_deg": None,
           "speed_err_mps": None, "crossrange_tol_km": None, "fpa_ok": False, "speed_ok": False,
           "crossrange_ok": False, "passed": False, "sim_time_s": None,
           "wall_time_s": float(wall_time_s)}
    return row


def auto_check(candidates, chosen_propellant_kg):
    """(ok, excess %) of the chosen plan against the least valid candidate (None: no auto)."""
    valid = [c["propellant_kg"] for c in candidates if c.get("converged")]
    if not valid or chosen_propellant_kg is None:
        return None, None
    least = min(valid)
    excess = (chosen_propellant_kg - least) / least * 100.0 if least > 0 else 0.0
    return bool(chosen_propellant_kg <= least * (1.0 + AUTO_TOL)), float(excess)


def make_row(case, gravity, settings, config, rep: dict, first_plan, wall_time_s) -> dict:
    """A table row from fly()'s report and the guidance's first (outer-loop) plan."""
    row = blank_row(case, gravity, settings, "reached" if rep.get("reached") else "not reached",
                    "" if rep.get("reached") else "EI not reached within the simulated-time limit",
                    wall_time_s)
    row["reached"] = bool(rep.get("reached"))
    if first_plan is not None:
        row.update(sequence=first_plan.sequence,
                   candidates=[{k: c.get(k) for k in ("sequence", "converged", "reason",
                                                      "burn_time_s", "propellant_kg")}
                               for c in (first_plan.candidates or [])],
                   planned_burn_time_s=first_plan.burn_time_s,
                   planned_propellant_kg=first_plan.propellant_kg,
                   manual_coast_s=first_plan.manual_coast_s,
                   first_solve_ms=first_plan.solve_time_ms)
        ok, excess = auto_check(row["candidates"], first_plan.propellant_kg)
        row.update(auto_least_ok=ok, auto_excess_pct=excess)
    row.update(burn_time_s=rep.get("burn_time_s"), propellant_kg=rep.get("propellant_kg"),
               sim_time_s=rep.get("sim_time_s"))
    for k in EI_FIELDS:
        row[f"ei_{k}"] = rep.get(k)
    row["crossrange_tol_km"] = config.limits.crossrange_tol_m / 1e3
    fill_errors(row, config.targets)
    return _clean(row)


def fill_errors(row, spec):
    """γ*, V* at the achieved range angle, the errors and the pass flags (from the numbers)."""
    th = row.get("ei_range_angle_rad")
    fpa, speed, cr = row.get("ei_fpa_deg"), row.get("ei_speed_mps"), row.get("ei_crossrange_km")
    g_ideal = v_ideal = None
    if th is not None and math.isfinite(th):
        g_ideal, v_ideal = spec.ideal(th)
    elif spec.name == "set5":
        g_ideal, v_ideal = spec.ideal(0.0)
    row["ideal_fpa_deg"], row["ideal_speed_mps"] = g_ideal, v_ideal
    row["fpa_err_deg"] = fpa - g_ideal if None not in (fpa, g_ideal) else None
    row["speed_err_mps"] = speed - v_ideal if None not in (speed, v_ideal) else None
    row["fpa_ok"] = row["fpa_err_deg"] is not None and abs(row["fpa_err_deg"]) <= FPA_TOL_DEG
    row["speed_ok"] = row["speed_err_mps"] is not None and abs(row["speed_err_mps"]) <= SPEED_TOL_MPS
    tol = row.get("crossrange_tol_km")
    row["crossrange_ok"] = cr is not None and math.isfinite(cr) and tol is not None and cr <= tol
    row["passed"] = bool(row["reached"] and row["fpa_ok"] and row["speed_ok"] and row["crossrange_ok"])
    return row


def run_job(case, gravity, settings, timeout_s=None, heartbeat=None) -> dict:
    """Fly one job in this process; every failure is returned as a row."""
    from .closed_loop import fly
    from .guidance import Guidance
    from .interfaces import PHASE_NAMES
    wall0 = time.perf_counter()
    where = {"t": 0.0, "phase": "IDLE", "hb": 0.0}

    def elapsed():
        return time.perf_counter() - wall0

    def at():
        return f"sim t {where['t']:.0f} s, phase {where['phase']}"

    old = None
    if timeout_s is not None and hasattr(signal, "setitimer"):
        def on_alarm(signum, frame):
            raise _CaseTimeout()
        old = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, float(timeout_s))
    try:
        try:
            setup = job_setup(case, gravity, settings)
            g = Guidance(setup.config)

            def progress(t, out):
                where["t"] = t
                where["phase"] = "FAULT" if out is None else PHASE_NAMES.get(int(out.phase), out.phase)
                if g.plan is None:
                    why = out.reason if out is not None else "guidance update raised"
                    raise _Abort(f"no first plan: {why}")
                now = time.perf_counter()
                if heartbeat is not None and now - where["hb"] >= HEARTBEAT_EVERY_S:
                    where["hb"] = now
                    heartbeat(where["t"], where["phase"])

            rep = fly(setup.config, setup.r0, setup.v0, setup.mass_kg, setup.plant_gravity,
                      max_time_s=settings["max_sim_time_s"], case_name=case, progress=progress,
                      guidance=g)
            return make_row(case, gravity, settings, setup.config, rep, g.first_plan, elapsed())
        finally:
            if old is not None:
                signal.setitimer(signal.ITIMER_REAL, 0.0)
                signal.signal(signal.SIGALRM, old)
    except _CaseTimeout:
        return blank_row(case, gravity, settings, "timeout",
                         f"timeout after {timeout_s:g} s ({at()})", elapsed())
    except _Abort as exc:
        return blank_row(case, gravity, settings, "no plan", str(exc), elapsed())
    except Exception as exc:  # noqa: BLE001 - a failing case is a row, not a crash
        return blank_row(case, gravity, settings, "error",
                         f"{type(exc).__name__}: {exc} ({at()})", elapsed())


def _worker(case, gravity, settings, timeout_s, conn):
    """Worker process: one job; sends ('hb', t, phase) now and then and ('row', row) at the end."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # the parent handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)

    def hb(t, phase):
        try:
            conn.send(("hb", float(t), str(phase)))
        except OSError:
            pass
    try:
        row = run_job(case, gravity, settings, timeout_s, hb)
    except BaseException as exc:  # noqa: BLE001
        row = blank_row(case, gravity, settings, "error", f"{type(exc).__name__}: {exc}")
    conn.send(("row", row))
    conn.close()


# --- the sweep (parent) -----------------------------------------------------------------
class _Running:
    def __init__(self, n, case, gravity, proc, conn):
        self.n, self.case, self.gravity, self.proc, self.conn = n, case, gravity, proc, conn
        self.start = time.monotonic()
        self.row = None
        self.hb = None


def _mp_context():
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else "spawn")


def describe(row) -> str:
    """One progress line's text for a finished row."""
    if row["status"] != "reached":
        return f"{row['status'].upper()}: {row['reason']}, {row['wall_time_s']:.1f} s"
    fe, se = row.get("fpa_err_deg"), row.get("speed_err_mps")
    nums = (f"fpa err {fe:+.4f}°, speed err {se:+.2f} m/s" if fe is not None and se is not None
            else "no targeting-function errors")
    return (f"reached, {row.get('sequence')}, {nums}, crossrange {row['ei_crossrange_km']:.0f} km, "
            f"{'PASS' if row['passed'] else 'FAIL'}, {row['wall_time_s']:.1f} s")


def append_partial(path: Path, row: dict):
    with path.open("a") as fh:
        fh.write(json.dumps(row, allow_nan=False) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _row_settings(row) -> dict:
    if isinstance(row.get("settings"), dict):
        return row["settings"]
    # rows of the first version: settings as flat keys, "sequence" overwritten by the chosen one
    flat = {k: row.get(k) for k in SETTING_KEYS}
    flat["sequence"] = "auto" if row.get("candidates") else row.get("sequence")
    return flat


def read_partial(path: Path, settings: dict, log=None) -> dict:
    """Recorded rows with these settings, by job key (later lines win)."""
    rows = {}
    if not path.exists():
        return rows
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            if log:
                log(f"{path}:{i}: unreadable line skipped (interrupted write?)")
            continue
        if isinstance(row, dict) and _row_settings(row) == {k: settings[k] for k in SETTING_KEYS}:
            rows[job_key(row["case"], row["guidance_gravity"])] = row
    return rows


def sweep(jobs, settings, n_workers, timeout_s, partial: Path, done: dict, log, quiet=False, commit=None):
    """Run `jobs` [(case, gravity)] in worker processes; rows go into `done` and `partial`
    as they finish, each with the `commit` it ran at. KeyboardInterrupt stops the workers
    and propagates."""
    ctx = _mp_context()
    total = len(jobs) + len(done)
    pending = list(jobs)
    running = []
    finished = len(done)
    last_status = time.monotonic()

    def finish(r, row):
        nonlocal finished
        finished += 1
        if commit:
            row["commit"] = commit
        done[job_key(r.case, r.gravity)] = row
        append_partial(partial, row)
        if not quiet:
            log(f"[{finished}/{total}] {r.case} {r.gravity}: {describe(row)}")

    try:
        while pending or running:
            while pending and len(running) < n_workers:
                case, gravity = pending.pop(0)
                rx, tx = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_worker, args=(case, gravity, settings, timeout_s, tx),
                                   name=f"validate-{case}-{gravity}", daemon=True)
                proc.start()
                tx.close()
                running.append(_Running(finished, case, gravity, proc, rx))
            mp.connection.wait([r.conn for r in running] + [r.proc.sentinel for r in running],
                               timeout=1.0)
            for r in list(running):
                try:
                    while r.row is None and r.conn.poll():
                        msg = r.conn.recv()
                        if msg[0] == "hb":
                            r.hb = msg[1:]
                        elif msg[0] == "row":
                            r.row = msg[1]
                except (EOFError, OSError):
                    pass
                age = time.monotonic() - r.start
                if r.row is not None:
                    r.proc.join(timeout=10.0)
                    if r.proc.is_alive():
                        r.proc.kill()
                    row = r.row
                elif not r.proc.is_alive():
                    where = f" at sim t {r.hb[0]:.0f} s, phase {r.hb[1]}" if r.hb else ""
                    row = blank_row(r.case, r.gravity, settings, "error",
                                    f"worker process died (exit code {r.proc.exitcode}){where}", age)
                elif age > timeout_s + KILL_GRACE_S:
                    r.proc.kill()
                    r.proc.join(timeout=10.0)
                    where = f" at sim t {r.hb[0]:.0f} s, phase {r.hb[1]}" if r.hb else ""
                    row = blank_row(r.case, r.gravity, settings, "timeout",
                                    f"killed after {age:.0f} s{where}", age)
                else:
                    continue
                r.conn.close()
                running.remove(r)
                finish(r, row)
            now = time.monotonic()
            if not quiet and running and now - last_status >= STATUS_EVERY_S:
                last_status = now
                parts = [f"{r.case} {r.gravity} {now - r.start:.0f} s"
                         + (f" (sim t {r.hb[0]:.0f} s, {r.hb[1]})" if r.hb else "") for r in running]
                log(f"[{finished}/{total}] running: " + "; ".join(parts))
    finally:
        for r in running:                  # interrupted: stop the workers still running
            if r.proc.is_alive():
                r.proc.terminate()
        for r in running:
            r.proc.join(timeout=5.0)
            if r.proc.is_alive():
                r.proc.kill()
                r.proc.join(timeout=5.0)


# --- output -------------------------------------------------------------------------------
def summarize(rows, gravities) -> dict:
    out = {}
    for g in gravities:
        rs = [r for r in rows if r["guidance_gravity"] == g]
        reached = [r for r in rs if r["reached"]]

        def mx(key):
            vals = [abs(r[key]) for r in reached if r.get(key) is not None]
            return max(vals) if vals else None
        autos = [r for r in rs if r.get("auto_least_ok") is not None]
        out[g] = {"rows": len(rs), "reached": len(reached), "passed": sum(r["passed"] for r in rs),
                  "fpa_ok": sum(r["fpa_ok"] for r in rs), "speed_ok": sum(r["speed_ok"] for r in rs),
                  "crossrange_ok": sum(r["crossrange_ok"] for r in rs),
                  "max_abs_fpa_err_deg": mx("fpa_err_deg"), "max_abs_speed_err_mps": mx("speed_err_mps"),
                  "max_crossrange_km": mx("ei_crossrange_km"),
                  "auto_checked": len(autos), "auto_least_ok": sum(bool(r["auto_least_ok"]) for r in autos),
                  "wall_time_s": sum(r["wall_time_s"] or 0.0 for r in rs),
                  "failed_cases": [r["case"] for r in rs if not r["passed"]]}
    return out


def _f(x, fmt, dash="—"):
    return dash if x is None else format(x, fmt)


def _cands(row):
    if not row["candidates"]:
        return "—"
    return " / ".join(f"{c['sequence']} {c['propellant_kg']:.1f}" if c["converged"] else f"{c['sequence']} ✗"
                      for c in row["candidates"])


def _auto(row):
    if row.get("auto_least_ok") is None:
        return "—"
    return "yes" if row["auto_least_ok"] else f"**no** (+{row['auto_excess_pct']:.2f} %)"


def _pass(row):
    if row["status"] != "reached":
        return f"**{row['status']}**"
    if row["passed"]:
        return "pass"
    bad = [n for n, k in (("γ", "fpa_ok"), ("V", "speed_ok"), ("CR", "crossrange_ok")) if not row[k]]
    return "**FAIL** " + ",".join(bad)


def _miss(row):
    if row is None or row["status"] != "reached" or row.get("fpa_err_deg") is None:
        return "—" if row is None else row["status"]
    return f"{row['fpa_err_deg']:+.4f}° / {row['speed_err_mps']:+.2f}"


TABLE_COLUMNS = ("case", "sequence", "candidates: propellant kg (planned)", "auto least",
                 "burn s", "propellant kg", "EI alt km", "V m/s", "γ °", "Θ rad", "γ*(Θ) °",
                 "V*(Θ) m/s", "Δγ °", "ΔV m/s", "crossrange km", "result", "wall s",
                 "other guidance Δγ / ΔV", "note")


def _row_commits(rows) -> str:
    """Which commits the rows were run at, when a resumed sweep mixes them."""
    count = {}
    for r in rows:
        count[r.get("commit", "unrecorded")] = count.get(r.get("commit", "unrecorded"), 0) + 1
    if len(count) < 2:
        return ""
    return " Rows by the commit they ran at: " + ", ".join(f"{c} ({n})" for c, n in count.items()) + "."


def render_md(result) -> str:
    s, rows, gravities = result["settings"], result["rows"], result["guidance_gravities"]
    summ = result["summary"]
    by = {job_key(r["case"], r["guidance_gravity"]): r for r in rows}
    tol_km = next((r["crossrange_tol_km"] for r in rows if r.get("crossrange_tol_km")), None)
    L = ["# Closed-loop validation sweep", "",
         f"Generated by `{result['command']}` ({result['generated']}"
         + (f", commit {result['commit']}" if result.get("commit") else "")
         + (f" with uncommitted changes to {', '.join(result['modified_files'])}"
            if result.get("modified_files") else "") + ")." + _row_commits(rows), "",
         f"Every case is flown closed loop in-process (`deorbit_guidance.closed_loop.fly`: the same "
         f"Plant, Guidance and 1-s lockstep as `deorbit sim`) in the `{s['plant_gravity']}` plant, "
         f"targets `{s['targets']}`, sequence `{s['sequence']}`, profile `{s['profile']}`, vehicle "
         f"`{s['vehicle']}`, site `{s['site']}`. Θ is the achieved range angle at EI to the targeted "
         f"point; Δγ = γ_EI − γ*(Θ), ΔV = V_EI − V*(Θ) against the targeting functions. A row passes "
         f"with EI reached, |Δγ| ≤ {FPA_TOL_DEG}°, |ΔV| ≤ {SPEED_TOL_MPS:g} m/s and crossrange ≤ "
         f"{_f(tol_km, 'g')} km. \"auto least\": the chosen plan's propellant is within "
         f"{AUTO_TOL * 100:g} % of the least valid candidate (✗ = candidate invalid). Burn time and "
         f"propellant are as flown (plant); candidate propellant is as planned.", ""]
    if not result["complete"]:
        have = {job_key(r["case"], r["guidance_gravity"]) for r in rows}
        missing = [f"{c} {g}" for c in result["cases"] for g in gravities if job_key(c, g) not in have]
        L += [f"**Incomplete: {len(rows)} of {result['jobs_total']} jobs recorded** (not yet run: "
              f"{', '.join(missing)}).", ""]
    L += ["## Summary", "",
          f"| guidance gravity | rows | reached | pass | \\|Δγ\\| ≤ {FPA_TOL_DEG}° | \\|ΔV\\| ≤ "
          f"{SPEED_TOL_MPS:g} m/s | crossrange ok | max \\|Δγ\\| ° | max \\|ΔV\\| m/s "
          "| max crossrange km | auto least | wall s (sum) |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for g in gravities:
        m = summ[g]
        L.append(f"| {g} | {m['rows']} | {m['reached']} | {m['passed']} | {m['fpa_ok']} | "
                 f"{m['speed_ok']} | {m['crossrange_ok']} | {_f(m['max_abs_fpa_err_deg'], '.4f')} | "
                 f"{_f(m['max_abs_speed_err_mps'], '.2f')} | {_f(m['max_crossrange_km'], '.0f')} | "
                 f"{m['auto_least_ok']}/{m['auto_checked']} | {m['wall_time_s']:.0f} |")
    L.append("")
    for g in gravities:
        if summ[g]["failed_cases"]:
            L.append(f"- {g} guidance, not passing: {', '.join(summ[g]['failed_cases'])}")
    if any(summ[g]["failed_cases"] for g in gravities):
        L.append("")
    if len(gravities) > 1:
        a, b = gravities[0], gravities[1]
        L += [f"## {a.capitalize()} vs {b.upper() if b == 'j2' else b} guidance: EI misses", "",
              f"| case | seq {a} | seq {b} | Δγ {a} ° | Δγ {b} ° | ΔV {a} m/s | ΔV {b} m/s "
              f"| result {a} | result {b} |", "|---|---|---|---|---|---|---|---|---|"]
        for case in result["cases"]:
            ra, rb = by.get(job_key(case, a)), by.get(job_key(case, b))
            if ra is None and rb is None:
                continue
            cell = lambda r, k, fmt: "—" if r is None else _f(r.get(k), fmt)
            L.append(f"| {case} | {cell(ra, 'sequence', 's')} | {cell(rb, 'sequence', 's')} | "
                     f"{cell(ra, 'fpa_err_deg', '+.4f')} | {cell(rb, 'fpa_err_deg', '+.4f')} | "
                     f"{cell(ra, 'speed_err_mps', '+.2f')} | {cell(rb, 'speed_err_mps', '+.2f')} | "
                     f"{'—' if ra is None else _pass(ra)} | {'—' if rb is None else _pass(rb)} |")
        L.append("")
    for g in gravities:
        others = [o for o in gravities if o != g]
        L += [f"## Guidance gravity `{g}`", "", "| " + " | ".join(TABLE_COLUMNS) + " |",
              "|" + "---|" * len(TABLE_COLUMNS)]
        for case in result["cases"]:
            r = by.get(job_key(case, g))
            if r is None:
                continue
            other = by.get(job_key(case, others[0])) if others else None
            alt = None if r["ei_altitude_m"] is None else r["ei_altitude_m"] / 1e3
            cr = ("—" if r["ei_crossrange_km"] is None else
                  f"{r['ei_crossrange_km']:.0f}{'' if r['crossrange_ok'] else ' (> tol)'}")
            note = r["reason"].replace("|", "/") if r["status"] != "reached" else ""
            L.append("| " + " | ".join([
                case, r["sequence"] or "—", _cands(r), _auto(r), _f(r["burn_time_s"], ".1f"),
                _f(r["propellant_kg"], ".1f"), _f(alt, ".3f"), _f(r["ei_speed_mps"], ".2f"),
                _f(r["ei_fpa_deg"], ".4f"), _f(r["ei_range_angle_rad"], ".4f"),
                _f(r["ideal_fpa_deg"], ".4f"), _f(r["ideal_speed_mps"], ".2f"),
                _f(r["fpa_err_deg"], "+.4f"), _f(r["speed_err_mps"], "+.2f"), cr, _pass(r),
                _f(r["wall_time_s"], ".1f"), _miss(other) if others else "—", note]) + " |")
        L.append("")
    return "\n".join(L)


def _commit():
    try:
        root = Path(__file__).resolve().parents[1]
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _dirty():
    """Tracked files of the package that differ from the commit (the code actually run)."""
    try:
        root = Path(__file__).resolve().parents[1]
        out = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no",
                              "--", "deorbit_guidance", "sim_node"],
                             capture_output=True, text=True, timeout=5)
        return sorted(line[3:] for line in out.stdout.splitlines() if line.strip())
    except (OSError, subprocess.SubprocessError):
        return []


def build_result(cases, gravities, settings, done, command, elapsed_s, code=None) -> dict:
    """The result JSON; `code` = (commit, modified files) of the code run (default: now)."""
    commit, modified = code if code is not None else (_commit(), _dirty())
    order = [job_key(c, g) for c in cases for g in gravities]
    rows = [done[k] for k in order if k in done]
    return {"command": command, "generated": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "commit": commit, "modified_files": modified, "settings": settings, "cases": cases,
            "guidance_gravities": gravities,
            "limits": {"fpa_tol_deg": FPA_TOL_DEG, "speed_tol_mps": SPEED_TOL_MPS,
                       "auto_tol_fraction": AUTO_TOL},
            "jobs_total": len(order), "complete": len(rows) == len(order),
            "elapsed_s": elapsed_s, "summary": summarize(rows, gravities), "rows": rows}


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
    code = (_commit(), _dirty())         # the code the workers run (forked from here)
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
                f"{_f(m['max_abs_fpa_err_deg'], '.4f')} deg, max |ΔV| {_f(m['max_abs_speed_err_mps'], '.2f')} m/s")
        log(f"deorbit validate: wrote {args.out_md} and {args.out_json}")
    rows = result["rows"]
    ok = result["complete"] and all(r["reached"] for r in rows) and all(r["passed"] for r in rows
                                                  if r["guidance_gravity"] == "j2")
    return 0 if ok else 1
