"""Fail-safe core (issue 15): the plant obeys a command only while it is fresh, every solve is
bounded by its budget, impossible states and unreachable sites are refused at once, a failed
first plan is retried with back-off, and a run ends with a verdict."""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from deorbit_guidance.budget import Budget, BudgetExceeded, WatchdogExpired
from deorbit_guidance.cases import get_case
from deorbit_guidance.closed_loop import Tolerances, fly, verdict
from deorbit_guidance.config import ConfigError, GuidanceConfig
from deorbit_guidance.errors import PlanError
from deorbit_guidance.guidance import FIRST_RETRY_S, Guidance
from deorbit_guidance.interfaces import FRAME_ID, Command, Phase, check_command, check_state
from deorbit_guidance.planning import Solver, plan_auto, plan_deorbit
from deorbit_guidance.targets import TargetSpec
from sim_node.engine import CommandHolder, step_plant
from sim_node.plant import Plant

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))
from fake_guidance import FakeGuidance  # noqa: E402

CFG = GuidanceConfig()
R15, V15 = get_case("circular-15").state(CFG.profile.mu_m3ps2)
# 10 deg inclination at 400 km: KSC (28.6 deg) never comes nearer than 2,072 km to the plane
R_LOW_INC = np.array([6778137.0, 0.0, 0.0])
V_LOW_INC = np.array([0.0, 7551.9, 1331.6])


def _cmd(on, stamp, sw=-1.0, hold=1.0, d=(1.0, 0.0, 0.0), valid=True):
    return Command(on, d, sw, stamp, valid=valid, hold_s=hold)


# --- the engine controller ---------------------------------------------------------------------
def test_fresh_command_covers_its_step_exactly():
    h = CommandHolder()
    assert h.offer(_cmd(True, 10.0)) is None
    assert h.segments(10.0, 1.0) == [(1.0, True, (1.0, 0.0, 0.0), -1.0)]
    assert h.command_timeouts == 0 and h.last_step_fresh


def test_expired_command_cuts_the_engine_and_counts_a_burn_timeout():
    h = CommandHolder()
    h.offer(_cmd(True, 10.0))
    segs = h.segments(11.0, 1.0)              # the answer for t = 11 never came
    assert segs == [(1.0, False, None, -1.0)]
    assert (h.timeouts_burning, h.timeouts_coasting) == (1, 0)
    assert not h.last_step_fresh
    assert h.controls(11.5) == (False, None, -1.0)


def test_a_command_is_cut_inside_a_step_at_the_end_of_its_hold():
    h = CommandHolder()
    h.offer(_cmd(False, 0.0, sw=0.25, hold=0.5))    # ignition at 0.25 s, good until 0.5 s
    (d1, on1, _, sw1), (d2, on2, dir2, _) = h.segments(0.0, 1.0)
    assert (d1, on1, sw1) == (0.5, False, 0.25) and (d2, on2, dir2) == (0.5, False, None)
    assert h.timeouts_burning == 1           # the engine was on when the command ran out


def test_coasting_timeouts_and_no_command_at_all():
    h = CommandHolder()
    assert h.segments(0.0, 1.0) == [(1.0, False, None, -1.0)]
    h.offer(_cmd(False, 1.0))
    h.segments(2.0, 1.0)
    assert (h.timeouts_burning, h.timeouts_coasting) == (0, 2)


def test_hold_last_is_the_old_unsafe_behaviour_and_must_be_asked_for():
    h = CommandHolder("hold_last")
    h.offer(_cmd(True, 0.0))
    assert h.segments(500.0, 1.0)[0][1] is True and h.command_timeouts == 0
    with pytest.raises(ValueError, match="safe_action"):
        CommandHolder("keep_burning")


def test_out_of_order_and_bad_hold_commands_are_refused():
    h = CommandHolder()
    h.offer(_cmd(True, 5.0))
    assert "older" in h.offer(_cmd(False, 4.0))
    assert h.current.stamp_s == 5.0 and h.stale == 1
    for hold in (0.0, -1.0, math.nan, math.inf, 1e6):
        assert "hold_s" in check_command(_cmd(True, 6.0, hold=hold)) or "non-finite" in check_command(
            _cmd(True, 6.0, hold=hold))
    assert check_command(Command(True, ("x", 0, 0), -1.0, 0.0)) is not None
    assert check_command(Command(True, (1.0, 0.0), -1.0, 0.0)) is not None


def test_step_plant_burns_only_while_the_command_is_fresh():
    plant = Plant(R15, V15, mass_kg=CFG.vehicle.mass_kg, vehicle=CFG.vehicle)
    h = CommandHolder()
    d = tuple(-V15 / np.linalg.norm(V15))
    h.offer(_cmd(True, 0.0, d=d, hold=1.0))
    step_plant(plant, h, 1.0)
    step_plant(plant, h, 1.0)                # no new command: engine off for this second
    step_plant(plant, h, 1.0)
    assert plant.total_burn_time_s == pytest.approx(1.0, abs=1e-9)
    assert h.timeouts_burning == 2


def _guidance_that_dies(at_s):
    """A scripted guidance: coast, then burn retrograde from 5 s on; it stops answering at at_s."""
    g = FakeGuidance()

    def answer(t, cmd):
        return None if t >= at_s else cmd
    return g, answer


def test_fly_cuts_the_engine_when_the_guidance_dies_mid_burn():
    g, answer = _guidance_that_dies(60.0)     # FakeGuidance burns from 20.5 s for 180.25 s
    rep = fly(CFG, R15, V15, guidance=g, answer=answer, max_time_s=400.0)
    assert rep["burn_time_s"] == pytest.approx(60.0 - 20.5, abs=1e-6)   # not the 180 s commanded
    # every step from 60 s to the 400-s limit ran without a fresh command, the last one burning
    assert (rep["timeouts_burning"], rep["timeouts_coasting"]) == (340, 0)
    assert rep["ok"] is False and rep["guidance_alive"] is False
    assert any("during a burn" in r for r in rep["verdict"]["reasons"])
    held = fly(CFG, R15, V15, guidance=_guidance_that_dies(60.0)[0], answer=answer, max_time_s=400.0,
               safe_action="hold_last")
    assert held["burn_time_s"] > 300.0 and held["command_timeouts"] == 0   # the unsafe old way


def test_fly_rejects_a_step_longer_than_the_hold():
    with pytest.raises(ValueError, match="step_s"):
        fly(CFG, R15, V15, step_s=2.0, max_time_s=1.0)


# --- the verdict ---------------------------------------------------------------------------------
def _rep(**kw):
    th = 1.30
    g, v = TargetSpec("set3").ideal(th)
    rep = {"reached": True, "fpa_deg": g, "speed_mps": v, "range_angle_rad": th, "crossrange_km": 100.0,
           "timeouts_burning": 0, "guidance_alive": True, "sim_time_s": 3e4}
    rep.update(kw)
    return rep


def test_verdict_ok_names_what_was_met():
    v = verdict(_rep(), CFG)
    assert v["ok"] and any("guidance alive" in r for r in v["reasons"])
    assert abs(v["fpa_err_deg"]) < 1e-12 and abs(v["speed_err_mps"]) < 1e-9


@pytest.mark.parametrize("change, words", [
    (dict(reached=False), "EI not reached"),
    (dict(fpa_deg=TargetSpec("set3").ideal(1.30)[0] + 0.03), "flight-path angle"),
    (dict(speed_mps=TargetSpec("set3").ideal(1.30)[1] - 2.5), "speed"),
    (dict(crossrange_km=1200.0), "crossrange"),
    (dict(timeouts_burning=3), "during a burn"),
    (dict(guidance_alive=False), "guidance not answering"),
])
def test_verdict_fails_with_the_reason(change, words):
    v = verdict(_rep(**change), CFG)
    assert not v["ok"] and any(words in r for r in v["reasons"])


def test_verdict_tolerances_are_configurable_and_checked():
    rep = _rep(fpa_deg=TargetSpec("set3").ideal(1.30)[0] + 0.03)
    assert verdict(rep, CFG, Tolerances(fpa_deg=0.05))["ok"]
    with pytest.raises(ValueError):
        Tolerances(fpa_deg=0.0)


def test_every_target_set_defines_its_errors():
    for name in ("set2", "set4"):
        spec = TargetSpec(name)
        g = -1.1
        v = spec.relation_slope_mps_per_deg * g + spec.relation_offset_mps
        fe, se = spec.ei_errors(g, v)
        assert abs(fe) < 1e-12 and abs(se) < 1e-9
    line = TargetSpec("line")
    fe, se = line.ei_errors(line.line_fpa_deg(7870.0), 7870.0)
    assert abs(fe) < 1e-9 and abs(se) < 1e-6
    assert TargetSpec("set5").ei_errors(-1.0, 7879.5) == (0.0, 0.0)
    assert TargetSpec("set3").ei_errors(-1.0, 7879.5) == (None, None)     # no range angle


# --- checked states ------------------------------------------------------------------------------
@pytest.mark.parametrize("mass, words", [(1e30, "full mass"), (1e7, "full mass"), (50000.0, "dry mass"),
                                         (math.nan, "non-finite"), (-1.0, "> 0")])
def test_impossible_masses_are_rejected_before_any_solve(mass, words):
    assert words in check_state(FRAME_ID, R15, V15, mass, CFG)
    t0 = time.perf_counter()
    with pytest.raises(PlanError, match=words.split()[0]):
        plan_deorbit(0.0, R15, V15, mass, CFG)
    plan = Solver(CFG, "BC", None).solve(0.0, R15, V15, mass)
    assert not plan.converged and words.split()[0] in plan.reason
    assert time.perf_counter() - t0 < 1.0


def test_states_outside_the_limits_are_rejected():
    r = np.array([CFG.profile.r_ref_m + 400e3, 0.0, 0.0])
    v_high = np.array([0.0, 9500.0, 0.0])          # apoapsis far above 5,000 km
    assert "apoapsis" in check_state(FRAME_ID, r, v_high, 9e4, CFG)
    assert "angular momentum" in check_state(FRAME_ID, r, np.array([-10.0, 0.0, 0.0]), 9e4, CFG)
    assert "numbers" in check_state(FRAME_ID, ["a", 0, 0], [0, 0, 0], 9e4)
    assert check_state(FRAME_ID, R15, V15, 9e4, CFG) is None


def test_new_limits_are_flat_parameters():
    p = CFG.to_params()
    for k in ("limits.first_plan_wall_s", "limits.resolve_max_iterations", "limits.max_apoapsis_altitude_m"):
        assert k in p
    cfg = GuidanceConfig.from_params({"limits.resolve_wall_s": 2.5})
    assert cfg.resolve_budget().wall_s == 2.5
    with pytest.raises(ConfigError):
        GuidanceConfig.from_params({"limits.first_plan_max_iterations": 0.0})


# --- unreachable geometry ------------------------------------------------------------------------
def test_unreachable_site_is_one_line_naming_the_figures():
    with pytest.raises(PlanError) as exc:
        plan_deorbit(0.0, R_LOW_INC, V_LOW_INC, CFG.vehicle.mass_kg, CFG)
    msg = str(exc.value)
    assert "\n" not in msg and "inclination 10.00 deg" in msg and "latitude 28.61 deg" in msg
    assert "closest crossrange 2072 km" in msg
    with pytest.raises(PlanError, match="unreachable"):
        plan_auto(0.0, R_LOW_INC, V_LOW_INC, CFG.vehicle.mass_kg, CFG)


def test_unreachable_site_cli_exits_2_with_one_line(capsys):
    from deorbit_guidance.cli import main
    rc = main(["solve", "--state", "6778137,0,0,0,7551.9,1331.6"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "unreachable landing site" in err


def test_site_just_above_the_inclination_is_planned_for():
    """27 deg inclination: the site never lies in the plane but comes within 180 km of it;
    the target point is then the nearest point of its latitude circle (no error)."""
    from deorbit_guidance.cases import elements_to_state
    from deorbit_guidance.planning import choose_target
    r, v = elements_to_state(CFG.profile.r_ref_m + 400e3, 0.0, 27.0, 240.0, 0.0, 60.0, CFG.profile.mu_m3ps2)
    pt = choose_target(0.0, r, v, CFG)
    assert abs(math.degrees(math.asin(pt.unit[2])) - CFG.site.lat_deg) < 1e-9


# --- budgets -------------------------------------------------------------------------------------
def test_budget_is_sticky_and_names_the_limit():
    b = Budget(max_iterations=3, label="test")
    b.charge(3)
    with pytest.raises(BudgetExceeded, match="3 iterations"):
        b.charge(1)
    with pytest.raises(BudgetExceeded):
        b.check()
    late = Budget(wall_s=1e-6)
    time.sleep(1e-3)
    with pytest.raises(WatchdogExpired, match="wall-clock"):
        late.charge(0)
    assert late.watchdog_fired
    with pytest.raises(ValueError):
        Budget(wall_s=0.0)


@pytest.mark.parametrize("kind", ["iterations", "wall"])
def test_plan_deorbit_stops_at_its_budget(kind):
    budget = Budget(max_iterations=20) if kind == "iterations" else Budget(wall_s=0.2)
    t0 = time.perf_counter()
    plan = plan_deorbit(0.0, R15, V15, CFG.vehicle.mass_kg, CFG, budget=budget)
    assert not plan.converged and plan.reason.startswith("budget exceeded" if kind == "iterations" else "watchdog")
    assert ("iterations" if kind == "iterations" else "wall-clock") in plan.reason
    assert plan.watchdog == (kind == "wall")
    assert time.perf_counter() - t0 < 5.0


class _StepClock:
    """A watchdog clock that reads 0 for its first `n` reads, then far past any deadline."""

    def __init__(self, n):
        self.n, self.reads = n, 0

    def __call__(self):
        self.reads += 1
        return 0.0 if self.reads <= self.n else 1e12


def test_watchdog_fails_auto_instead_of_returning_a_partial_choice():
    """The watchdog firing after CBC (the first candidate) has its plan, before BC: the old
    budget returned CBC as auto's choice, a plan that depended on the machine's speed."""
    counting = _StepClock(10 ** 12)
    cbc = plan_deorbit(0.0, R15, V15, CFG.vehicle.mass_kg, CFG, sequence="CBC",
                       budget=Budget(wall_s=100.0, clock=counting))
    assert cbc.converged and cbc.usable
    plan = plan_auto(0.0, R15, V15, CFG.vehicle.mass_kg, CFG,
                     budget=Budget(wall_s=100.0, clock=_StepClock(counting.reads + 5)))
    assert not plan.converged and plan.watchdog and plan.reason.startswith("watchdog")
    assert [c["sequence"] for c in plan.candidates][0] == "CBC" and plan.candidates[0]["converged"]


def test_solver_solve_stops_at_its_budget():
    from deorbit_guidance.planning import choose_target
    pt = choose_target(0.0, R15, V15, CFG)
    plan = Solver(CFG, "BC", pt.unit).solve(0.0, R15, V15, CFG.vehicle.mass_kg, budget=Budget(max_iterations=2))
    assert not plan.converged and plan.reason.startswith("budget exceeded")


def test_auto_shares_one_budget():
    plan = plan_auto(0.0, R15, V15, CFG.vehicle.mass_kg, CFG, budget=Budget(max_iterations=30))
    assert not plan.converged and "budget exceeded" in plan.reason
    assert all(not c["converged"] for c in plan.candidates)


# --- the guidance cycle ---------------------------------------------------------------------------
def test_failed_first_plan_is_retried_with_back_off(monkeypatch):
    import deorbit_guidance.guidance as gmod
    calls = []

    def failing(t_s, r, v, m, config):
        calls.append(t_s)
        from deorbit_guidance.solution import Plan
        return Plan(False, "budget exceeded (wall-clock)", "CBC", "set3", t_s)    # transient: retried
    monkeypatch.setattr(gmod, "plan_deorbit", failing)
    g = Guidance(CFG)
    outs = [g.update(float(t), R15, V15, CFG.vehicle.mass_kg) for t in range(0, 200)]
    assert all(o.phase == Phase.FAULT and not o.valid for o in outs)
    assert calls == [0.0, FIRST_RETRY_S, 3 * FIRST_RETRY_S, 7 * FIRST_RETRY_S, 15 * FIRST_RETRY_S]
    assert "retried at t = 8 s" in outs[1].reason


def test_guidance_reports_an_unreachable_site_as_a_fault():
    g = Guidance(CFG)
    out = g.update(0.0, R_LOW_INC, V_LOW_INC, CFG.vehicle.mass_kg)
    assert out.phase == Phase.FAULT and not out.valid and "unreachable landing site" in out.reason


# --- the compiled kernels never raise (elliptic-15 BCBC thesis: ZeroDivisionError) ----------------
# a trial point of a diverged continuation corrector: the Schuler rate ω = r̄^-1.5 underflows to 0
_DIVERGED = dict(r=[6.57e79, 2.69e79, 2.60e81], v=[1.43e77, 1.86e76, 3.29e78], pr=[-8.36e76, 6.86e77, 1.34e78],
                 pv=[1.95e80, -1.94e80, -1.13e81], m=1.23e76, d=8.56e76)


@pytest.mark.parametrize("dtype", [np.float64, np.complex128])
def test_burn_kernel_gives_nan_not_zero_division_at_a_diverged_trial_point(dtype):
    from deorbit_guidance.arc_kernels import burn_arc_kernel, coast_arc_kernel
    x = {k: np.array([val], dtype) if np.ndim(val) == 1 else np.array([val], dtype) for k, val in _DIVERGED.items()}
    r, v, pr, pv = (np.asarray(x[k], dtype).reshape(1, 3) for k in ("r", "v", "pr", "pv"))
    out = burn_arc_kernel(r, v, x["m"].reshape(1), pr, pv, x["d"].reshape(1), 21, 0.0572, 0.144, 0.0)
    assert all(not np.all(np.isfinite(o)) for o in out)
    zero = np.zeros((1, 3), dtype)
    out = coast_arc_kernel(zero, v, pr, pv, np.ones(1, dtype))      # r = 0: no Kepler coast
    assert all(np.all(np.isnan(o)) for o in out)


def test_a_diverged_start_is_a_failed_solve_not_an_exception():
    from deorbit_guidance.planning import choose_target
    from deorbit_guidance.planning.problem import Context, engine_for
    from deorbit_guidance.shooting import solve
    from deorbit_guidance.targets import TerminalConditions
    from deorbit_guidance.units import Scales
    sc = Scales(CFG.profile.mu_m3ps2, CFG.vehicle.mass_kg, CFG.profile.r_ref_m)
    term = TerminalConditions(CFG.targets, sc.velocity_mps, choose_target(0.0, R15, V15, CFG).unit, sc.length_m)
    ctx = Context(R15 / sc.length_m, V15 / sc.velocity_mps, 1.0, engine_for(CFG, sc), term, sc)
    from deorbit_guidance.solution import pack_z
    lam = np.r_[_DIVERGED["pr"], _DIVERGED["pv"]]
    z = pack_z(lam, [(np.r_[_DIVERGED["r"], _DIVERGED["v"]], lam)], [_DIVERGED["d"], 1.0])
    prob = ctx.problem("BC", np.array([0.1, 1.0]))
    F, J = prob.jacobian(z)
    assert not np.all(np.isfinite(F))
    res = solve(prob, z)
    assert not res.converged


@pytest.mark.slow
def test_elliptic_15_bcbc_thesis_solves_without_an_exception():
    """The reported crash (main at 6ed09cc): a ZeroDivisionError from the burn kernel."""
    from dataclasses import replace

    from deorbit_guidance.constants import PROFILES
    cfg = replace(CFG, targets=TargetSpec("set3"), sequence="BCBC", profile=PROFILES["thesis"])
    r, v = get_case("elliptic-15").state(cfg.profile.mu_m3ps2)
    plan = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert plan.converged or plan.reason


def test_stamp_check_names_backwards_duplicated_late_and_missed_states():
    from deorbit_guidance.interfaces import StampCheck
    s = StampCheck()
    assert s.check(0.0, 0) == ("new", "")
    assert s.check(1.0, 1) == ("new", "")
    kind, note = s.check(1.0, 1)
    assert kind == "repeat" and "duplicated" in note
    kind, note = s.check(0.5, 2)
    assert kind == "refuse" and "older than the last answered" in note
    kind, note = s.check(561.0, 13)
    assert kind == "new" and "expected 1 s" in note and "10 state(s) missed" in note
    assert s.check(math.nan)[0] == "refuse" and (s.refused, s.repeated, s.missed) == (2, 1, 10)


# --- the CLI contract ------------------------------------------------------------------------------
def test_bag_info_finds_a_corrupted_chunk(tmp_path, capsys):
    import shutil

    from deorbit_guidance.cli import main
    root = Path(__file__).resolve().parents[1] / "bags" / "circular-15-cbc"
    bag = tmp_path / "circular-15-cbc"
    shutil.copytree(root, bag)
    assert main(["bag", "info", str(bag)]) == 0
    assert "CRCs and decompression verified" in capsys.readouterr().out
    f = bag / "circular-15-cbc_0.mcap"
    from mcap.reader import make_reader
    with open(f, "rb") as fh:
        idx = make_reader(fh).get_summary().chunk_indexes
    c = idx[len(idx) // 2]                           # the middle of a chunk's compressed records
    mid = c.chunk_start_offset + c.chunk_length // 2
    b = bytearray(f.read_bytes())
    for i in range(mid, mid + 64):
        b[i] ^= 0x5A
    f.write_bytes(bytes(b))
    assert main(["bag", "info", str(bag)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "corrupted data" in err


def test_cli_input_files_never_give_a_traceback(tmp_path, capsys):
    from deorbit_guidance.cli import main
    binary = tmp_path / "tol.yaml"
    binary.write_bytes(b"\xff\xfe\x00\x81 not text")
    root = str(Path(__file__).resolve().parents[1] / "bags" / "circular-15-cbc")
    assert main(["replay", root, "--tolerances", str(binary)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "UTF-8" in err
    assert main(["report", root, "--out", "/proc/no/such/dir"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("deorbit: error:")


def test_non_converged_solve_exits_1_with_the_reason(capsys):
    from deorbit_guidance.cli import main
    rc = main(["solve", "--case", "circular-15", "--mass", "51000"])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and "did not converge" in err and "propellant" in err


def test_hold_answer_flies_the_current_plan_or_says_there_is_none():
    from deorbit_guidance.solution import Arc, Plan
    g = Guidance(CFG)
    out = g.hold_answer(5.0)
    assert out.phase == Phase.FAULT and not out.valid and "first plan" in out.reason
    g.plan = Plan(True, "", "BC", "set3", 0.0, arcs=[Arc("coast", 0.0, 100.0), Arc("burn", 100.0, 50.0),
                                                       Arc("coast", 150.0, 1000.0)])
    g.plan_id = 3
    out = g.hold_answer(10.0)
    assert out.valid and not out.engine_on and "current plan 3" in out.reason


def test_fault_options():
    from deorbit_guidance.cli.sim import parse_fault
    from deorbit_guidance.errors import UsageError
    assert parse_fault("stop@2080:5") == ("stop", 2080.0, 5.0)
    assert parse_fault("kill@10") == ("kill", 10.0, 0.0)
    for bad in ("bogus", "kill@x", "stop@-1:2", "boom@1"):
        with pytest.raises(UsageError):
            parse_fault(bad)


@pytest.mark.parametrize("extra, words", [(["--mass", "1e7"], "full mass"),
                                          (["--state", "6778137,0,0,0,7551.9,1331.6"], "unreachable landing site")])
def test_sim_refuses_impossible_input_before_any_process_starts(extra, words, capsys):
    from deorbit_guidance.cli import main
    assert main(["sim", "--in-process", "--quiet", "--max-sim-time-s", "10", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err


def test_latency_summary():
    from sim_node.node import latency_summary
    assert latency_summary([]) == {"count": 0}
    s = latency_summary([float(i) for i in range(1, 101)])
    assert s["count"] == 100 and s["median"] in (50.0, 51.0) and s["p99"] == 99.0 and s["max"] == 100.0
