"""One job of `deorbit validate`: a (case, guidance gravity) pair flown closed loop, as a row.

`run_job` flies it in this process (`closed_loop.fly`, the Setup built by `deorbit sim`'s own
option handling); every failure (timeout, no first plan, an exception) becomes a row that says
so. Rows are appended (and fsynced) to the partial-results file as they finish; `read_partial`
reads back the rows of a sweep with the same settings (for --resume).

Errors are against the targeting functions at the achieved range angle Θ_EI to the targeted
point: Δγ = γ_EI − γ*(Θ_EI), ΔV = V_EI − V*(Θ_EI). A row passes when EI is reached,
|Δγ| ≤ FPA_TOL_DEG, |ΔV| ≤ SPEED_TOL_MPS and the EI crossrange is within the guidance's
tolerance; "auto least": the chosen plan's propellant is within AUTO_TOL of the least valid
candidate.
"""
from __future__ import annotations

import json
import math
import os
import signal
import time
from pathlib import Path

from deorbit_guidance.closed_loop import fly
from deorbit_guidance.guidance import Guidance
from deorbit_guidance.interfaces import PHASE_NAMES

from . import sim
from .parser import Parser

FPA_TOL_DEG = 0.02
SPEED_TOL_MPS = 2.0
AUTO_TOL = 1e-3                    # auto may pick a plan at most 0.1 % above the least
ALARM_REPEAT_S = 0.25             # the timeout alarm repeats until its exception gets through
HEARTBEAT_EVERY_S = 5.0            # worker -> parent: sim time and phase
EI_FIELDS = ("time_s", "altitude_m", "speed_mps", "fpa_deg", "range_angle_rad", "crossrange_km")
SETTING_KEYS = ("targets", "sequence", "plant_gravity", "profile", "vehicle", "site",
                "max_sim_time_s", "opportunity")


def _sim_parser():
    """`deorbit sim`'s own parser: its options, defaults and checks are reused as they are."""
    parser = Parser(prog="deorbit")
    sim.register(parser.add_subparsers(dest="command", parser_class=Parser))
    return parser


def job_setup(case: str, gravity: str, settings: dict):
    """sim.Setup (config, initial state, plant gravity) of one job, built by the
    option handling of `deorbit sim` (raises UsageError on bad input)."""
    argv = ["sim", "--case", case, "--in-process", "--targets", settings["targets"],
            "--sequence", settings["sequence"], "--plant-gravity", settings["plant_gravity"],
            "--guidance-gravity", gravity, "--profile", settings["profile"],
            "--vehicle", settings["vehicle"], "--max-sim-time-s", repr(settings["max_sim_time_s"])]
    if settings.get("site") and settings["site"] != "ksc":
        argv += ["--site", settings["site"]]
    if settings.get("opportunity"):
        argv += ["--opportunity", settings["opportunity"]]
    return sim.build_setup(_sim_parser().parse_args(argv))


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
           "settings": _settings_key(settings),   # of the sweep (resume key)
           "plant_gravity": settings["plant_gravity"], "targets": settings["targets"],
           "sequence_requested": settings["sequence"], "status": status, "reason": reason, "reached": False, "sequence": None,
           "candidates": [], "auto_least_ok": None, "auto_excess_pct": None,
           "planned_burn_time_s": None, "planned_propellant_kg": None, "planned_ei_time_s": None,
           "opportunity": None, "retargets": 0, "stale_cycles": 0, "manual_coast_s": None,
           "first_solve_ms": None, "burn_time_s": None, "propellant_kg": None,
           **{f"ei_{k}": None for k in EI_FIELDS},
           "ideal_fpa_deg": None, "ideal_speed_mps": None, "fpa_err_deg": None,
           "speed_err_mps": None, "crossrange_tol_km": None, "fpa_ok": False, "speed_ok": False,
           "crossrange_ok": False, "usable": False, "usable_reasons": [], "final_coast_s": None,
           "min_altitude_before_ei_m": None, "ei_range_min_rad": None, "ei_range_max_rad": None,
           "planned_usable": None, "planned_usable_reasons": [], "passed": False, "sim_time_s": None,
           "wall_time_s": float(wall_time_s)}
    return row


def auto_check(candidates, chosen_propellant_kg):
    """(ok, excess %) of the chosen plan against the least usable candidate (the least
    converged one when none is usable; None: no auto)."""
    valid = [c["propellant_kg"] for c in candidates if c.get("converged") and c.get("usable", True)] or \
        [c["propellant_kg"] for c in candidates if c.get("converged")]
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
                   candidates=[{k: c.get(k) for k in ("sequence", "converged", "reason", "usable", "dropped",
                                                      "burn_time_s", "propellant_kg", "ei_range_rad")}
                               for c in (first_plan.candidates or [])],
                   planned_burn_time_s=first_plan.burn_time_s,
                   planned_propellant_kg=first_plan.propellant_kg,
                   planned_ei_time_s=rep.get("planned_ei_time_s"), opportunity=rep.get("opportunity"),
                   retargets=rep.get("retargets", 0), stale_cycles=rep.get("stale_cycles", 0),
                   manual_coast_s=first_plan.manual_coast_s,
                   first_solve_ms=first_plan.solve_time_ms,
                   planned_usable=first_plan.usable,
                   planned_usable_reasons=list(first_plan.usability.reasons) if first_plan.usability else [])
        ok, excess = auto_check(row["candidates"], first_plan.propellant_kg)
        row.update(auto_least_ok=ok, auto_excess_pct=excess)
    row.update(burn_time_s=rep.get("burn_time_s"), propellant_kg=rep.get("propellant_kg"),
               sim_time_s=rep.get("sim_time_s"),
               # the achieved EI judged by the operational constraints (closed_loop.report)
               usable=bool(rep.get("usable")), usable_reasons=list(rep.get("usable_reasons") or []),
               final_coast_s=rep.get("final_coast_s"), min_altitude_before_ei_m=rep.get("min_altitude_before_ei_m"),
               ei_range_min_rad=rep.get("ei_range_min_rad"), ei_range_max_rad=rep.get("ei_range_max_rad"))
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
    elif spec.set.has_ideal and not spec.set.ideal_needs_range:
        g_ideal, v_ideal = spec.ideal(0.0)
    row["ideal_fpa_deg"], row["ideal_speed_mps"] = g_ideal, v_ideal
    row["fpa_err_deg"] = fpa - g_ideal if None not in (fpa, g_ideal) else None
    row["speed_err_mps"] = speed - v_ideal if None not in (speed, v_ideal) else None
    row["fpa_ok"] = row["fpa_err_deg"] is not None and abs(row["fpa_err_deg"]) <= FPA_TOL_DEG
    row["speed_ok"] = row["speed_err_mps"] is not None and abs(row["speed_err_mps"]) <= SPEED_TOL_MPS
    tol = row.get("crossrange_tol_km")
    row["crossrange_ok"] = cr is not None and math.isfinite(cr) and tol is not None and cr <= tol
    # the EI constraints (ei_constraints: window, final coast, floor) are part of the verdict
    row["passed"] = bool(row["reached"] and row["fpa_ok"] and row["speed_ok"] and row["crossrange_ok"]
                         and row.get("usable", False))
    return row


def run_job(case, gravity, settings, timeout_s=None, heartbeat=None) -> dict:
    """Fly one job in this process; every failure is returned as a row."""
    wall0 = time.perf_counter()
    where = {"t": 0.0, "phase": "IDLE", "hb": 0.0, "timed_out": False}

    def elapsed():
        return time.perf_counter() - wall0

    def at():
        return f"sim t {where['t']:.0f} s, phase {where['phase']}"

    def _timeout_row():
        return blank_row(case, gravity, settings, "timeout",
                         f"timeout after {timeout_s:g} s ({at()})", elapsed())

    old = None
    if timeout_s is not None and hasattr(signal, "setitimer"):
        def on_alarm(signum, frame):
            # remembered too: raised inside a library call (e.g. a scipy callback) the
            # exception can come back as another one, or as a failed guidance update
            where["timed_out"] = True
            # and fired again shortly: an exception raised inside a C callback (e.g. numba's
            # cache loader in a fresh worker) is printed and dropped, not propagated
            signal.setitimer(signal.ITIMER_REAL, ALARM_REPEAT_S)
            raise _CaseTimeout()
        old = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, float(timeout_s))
    try:
        try:
            setup = job_setup(case, gravity, settings)
            g = Guidance(setup.config)

            def progress(t, out):
                if where["timed_out"]:
                    raise _CaseTimeout()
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
        return _timeout_row()
    except _Abort as exc:
        if where["timed_out"]:
            return _timeout_row()
        return blank_row(case, gravity, settings, "no plan", str(exc), elapsed())
    except Exception as exc:  # a failing case is a row, not a crash
        if where["timed_out"]:
            return _timeout_row()
        return blank_row(case, gravity, settings, "error",
                         f"{type(exc).__name__}: {exc} ({at()})", elapsed())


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


LEGACY_SETTINGS = {"opportunity": "thesis"}     # rows recorded before the setting existed flew so


def _settings_key(settings: dict) -> dict:
    """The settings a row is resumed by; a setting the row predates at its legacy value."""
    return {k: LEGACY_SETTINGS.get(k) if settings.get(k) is None else settings[k] for k in SETTING_KEYS}


def _row_settings(row) -> dict:
    if isinstance(row.get("settings"), dict):
        return _settings_key(row["settings"])
    # rows of the first version: settings as flat keys, "sequence" overwritten by the chosen one
    flat = {k: row[k] for k in SETTING_KEYS if k in row}
    flat["sequence"] = "auto" if row.get("candidates") else row.get("sequence")
    return _settings_key(flat)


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
        if isinstance(row, dict) and _row_settings(row) == _settings_key(settings):
            rows[job_key(row["case"], row["guidance_gravity"])] = row
    return rows
