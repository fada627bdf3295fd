"""One Monte Carlo run: draws from its seed, the dispersed closed loop, and its row.

`fly_run(settings, spec_text, run_id, seed)` is a pure function of its arguments (the draws come
from `seed` only, the loop is deterministic), so a run gives the same row on any worker, in any
order, and when re-flown alone (`deorbit montecarlo --rerun`). Every failure is a row: an
exception, no first plan, EI not reached within the simulated-time limit, or the wall-clock
limit (`settings["timeout_s"]`, checked after each guidance update).

Errors are against the targeting functions at the achieved range angle Θ_EI (thesis eqs.
3.100-3.101, as `deorbit validate`): Δγ = γ_EI − γ*(Θ_EI), ΔV = V_EI − V*(Θ_EI), Δh = h_EI − h*.
"""
from __future__ import annotations

import math
import time

from deorbit_guidance.cases import earth_angle_after, get_case, later_start
from deorbit_guidance.closed_loop import fly
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.guidance import make_guidance
from deorbit_guidance.interfaces import Phase
from sim_node.dispersions import QUANTITIES, DispersionSpec, draw, parse_spec
from sim_node.engine_errors import EngineErrors
from sim_node.navigation import Navigation

SETTING_KEYS = ("case", "targets", "sequence", "plant_gravity", "guidance_gravity", "profile",
                "vehicle", "max_sim_time_s", "timeout_s", "opportunity", "start_s")
DEFAULT_SETTINGS = {"case": "circular-15", "targets": "set3", "sequence": "CBC",
                    "plant_gravity": "j2j3j4", "guidance_gravity": "j2", "profile": "standard",
                    "vehicle": "shuttle-oms", "max_sim_time_s": 24.0 * 3600.0, "timeout_s": 600.0,
                    "opportunity": "", "start_s": 0.0}
# campaigns recorded before a setting existed flew with this value of it
LEGACY_SETTINGS = {"opportunity": "thesis", "start_s": 0.0}
EI_FIELDS = ("time_s", "altitude_m", "speed_mps", "fpa_deg", "range_angle_rad", "crossrange_km")
STATUSES = ("reached", "not reached", "no plan", "timeout", "error")
VOLATILE = ("wall_time_s",)      # columns that depend on the machine, not on the run


def draw_column(name: str) -> str:
    """Parquet column of a drawn quantity: 'engine.thrust_scale' -> 'd_engine_thrust_scale'."""
    return "d_" + name.replace(".", "_")


def config_of(settings: dict) -> GuidanceConfig:
    """The guidance configuration of a campaign's settings (ConfigError on bad values);
    an empty `opportunity` is the profile's policy; a `start_s` turns the Earth by omega*start_s
    (the Greenwich angle at the run's t = 0, cases.later_start)."""
    params = {"targets.set": settings["targets"], "guidance.sequence": settings["sequence"],
              "guidance.gravity": settings["guidance_gravity"], "profile.name": settings["profile"],
              "vehicle.name": settings["vehicle"]}
    if settings.get("opportunity"):
        params["guidance.opportunity"] = settings["opportunity"]
    config = GuidanceConfig.from_params(params)
    start_s = float(settings.get("start_s") or 0.0)
    if start_s:
        angle = earth_angle_after(config.profile, start_s)
        config = GuidanceConfig.from_params(dict(params, **{"profile.earth_angle_deg": angle}))
    return config


def settings_of(recorded: dict) -> dict:
    """A campaign's settings as recorded, a setting it predates at its LEGACY_SETTINGS value."""
    return {k: recorded.get(k, LEGACY_SETTINGS.get(k)) for k in SETTING_KEYS}


def blank_row(run_id: int, seed: int, draws: dict | None, status: str, reason: str = "") -> dict:
    row = {"run_id": int(run_id), "seed": int(seed), "status": status, "reason": reason,
           "reached": False, "success": False, "corridor_violations": ""}
    for name in QUANTITIES:
        row[draw_column(name)] = None if draws is None else float(draws[name])
    row.update({f"ei_{k}": None for k in EI_FIELDS})
    row.update(ideal_fpa_deg=None, ideal_speed_mps=None, fpa_err_deg=None, speed_err_mps=None,
               altitude_err_m=None, burn_time_s=None, propellant_kg=None, sim_time_s=None,
               planned_ei_time_s=None, planned_burn_time_s=None, planned_propellant_kg=None,
               opportunity=None, opportunity_ei_time_s=None, retargets=0, stale_cycles=0,
               guidance_updates=0, solves=0, solves_not_converged=0, faults=0,
               wall_time_s=0.0)
    return row


def _f(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def corridor_check(row: dict, corridor: dict) -> list:
    """Names of the corridor limits the row violates (a missing value violates its limit)."""
    out = []
    for key, col in (("fpa_err_deg", "fpa_err_deg"), ("speed_err_mps", "speed_err_mps"),
                     ("range_angle_rad", "ei_range_angle_rad"), ("crossrange_km", "ei_crossrange_km")):
        lo, hi = corridor[key]
        x = row.get(col)
        if x is None or not (lo <= x <= hi):
            out.append(key)
    return out


def row_from_report(run_id, seed, draws, rep: dict, config, spec) -> dict:
    """The row of a finished loop from its report (fly()'s keys): EI, errors, corridor."""
    row = blank_row(run_id, seed, draws, "reached" if rep["reached"] else "not reached",
                    "" if rep["reached"] else "EI not reached within the simulated-time limit")
    row["reached"] = bool(rep["reached"])
    for k in EI_FIELDS:
        row[f"ei_{k}"] = _f(rep.get(k))
    opp = rep.get("opportunity")
    row.update(burn_time_s=_f(rep["burn_time_s"]), propellant_kg=_f(rep["propellant_kg"]),
               sim_time_s=_f(rep["sim_time_s"]), planned_ei_time_s=_f(rep.get("planned_ei_time_s")),
               planned_burn_time_s=_f(rep.get("planned_burn_time_s")),
               planned_propellant_kg=_f(rep.get("planned_propellant_kg")),
               opportunity=None if opp is None else int(opp["index"]),
               opportunity_ei_time_s=None if opp is None else _f(opp["ei_time_s"]),
               retargets=int(rep.get("retargets", 0)), stale_cycles=int(rep.get("stale_cycles", 0)))
    th = row["ei_range_angle_rad"]
    if th is not None:
        g_ideal, v_ideal = config.targets.ideal(th)
        row["ideal_fpa_deg"], row["ideal_speed_mps"] = _f(g_ideal), _f(v_ideal)
        if row["ei_fpa_deg"] is not None:
            row["fpa_err_deg"] = row["ei_fpa_deg"] - row["ideal_fpa_deg"]
        if row["ei_speed_mps"] is not None:
            row["speed_err_mps"] = row["ei_speed_mps"] - row["ideal_speed_mps"]
    if row["ei_altitude_m"] is not None:
        row["altitude_err_m"] = row["ei_altitude_m"] - config.targets.ei_altitude_m
    bad = corridor_check(row, spec.corridor) if row["reached"] else ["not reached"]
    if row["retargets"]:
        bad.append("re-targeted")           # left the committed opportunity: another mission
    row["corridor_violations"] = ",".join(bad)
    row["success"] = row["reached"] and not bad
    return row


def initial_conditions(settings: dict, draws: dict, config=None):
    """(config, r0 m, v0 m/s, true initial mass kg) of a run: the case's state at t = 0, or
    `start_s` into the case on its own two-body trajectory (cases.later_start; the dispersions
    apply from there: navigation errors at the run's t = 0, the engine's at its burns)."""
    config = config or config_of(settings)
    r0, v0 = get_case(settings["case"]).state(config.profile.mu_m3ps2)
    start_s = float(settings.get("start_s") or 0.0)
    if start_s:
        r0, v0, _ = later_start(r0, v0, start_s, config.profile)
    return config, r0, v0, config.vehicle.mass_kg + draws["vehicle.initial_mass_delta_kg"]


class _RunTimeout(BaseException):
    """Wall-clock limit of one run (BaseException: the loop's except Exception must not eat it)."""


class _NoPlan(BaseException):
    """No first plan: the guidance would re-plan every second without flying anything."""


def fly_run(settings: dict, spec_text: str, run_id: int, seed: int, progress=None) -> dict:
    """Fly run `run_id` with `seed` (see the module doc); returns its row."""
    wall0 = time.perf_counter()
    draws = None
    counts = {"updates": 0, "solves": 0, "not_converged": 0, "faults": 0, "t": 0.0}
    try:
        spec: DispersionSpec = parse_spec(spec_text)
        draws = draw(spec, seed)
        config, r0, v0, mass = initial_conditions(settings, draws)
        errors = EngineErrors.from_draws(draws)
        nav = Navigation.from_draws(spec.nav_process, draws, seed)
        guidance = make_guidance(config)
        deadline = wall0 + float(settings["timeout_s"])

        def on_update(t, out):
            counts["updates"] += 1
            counts["t"] = t
            if out is None or int(out.phase) == int(Phase.FAULT):
                counts["faults"] += 1
            if out is not None and out.solve_time_ms > 0.0:
                counts["solves"] += 1
                if not out.converged:
                    counts["not_converged"] += 1
            if not guidance.has_plan:
                raise _NoPlan(out.reason if out is not None else "guidance update raised")
            if time.perf_counter() > deadline:
                raise _RunTimeout()
            if progress is not None:
                progress(t, out)

        rep = fly(config, r0, v0, mass, settings["plant_gravity"],
                  max_time_s=float(settings["max_sim_time_s"]), case_name=settings["case"],
                  guidance=guidance, progress=on_update, navigation=nav, engine_errors=errors)
        row = row_from_report(run_id, seed, draws, rep, config, spec)
    except _RunTimeout:
        row = blank_row(run_id, seed, draws, "timeout",
                        f"wall-clock limit {float(settings['timeout_s']):g} s at sim t {counts['t']:.0f} s")
    except _NoPlan as exc:
        row = blank_row(run_id, seed, draws, "no plan", f"no first plan: {exc}")
    except Exception as exc:  # a failing run is a row, not a lost campaign
        row = blank_row(run_id, seed, draws, "error",
                        f"{type(exc).__name__}: {exc} (sim t {counts['t']:.0f} s)")
    row.update(guidance_updates=counts["updates"], solves=counts["solves"],
               solves_not_converged=counts["not_converged"], faults=counts["faults"],
               wall_time_s=time.perf_counter() - wall0)
    return row
