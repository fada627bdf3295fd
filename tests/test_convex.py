"""The convex (SOCP) method: relaxation tight, EI conditions met, propellant and primer against
the indirect plan on circular-15 (Set 3 and Set 5), re-use of the compiled problem, warm
re-solves, bad input; the closed loop is marked slow."""
import math
from dataclasses import replace

import numpy as np
import pytest

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import ConfigError, GuidanceConfig
from deorbit_guidance.constants import J2, R_EQ_J2_M
from deorbit_guidance.convex import ConvexGuidance, solve_convex
from deorbit_guidance.convex.dynamics import coast
from deorbit_guidance.convex.socp import get_problem
from deorbit_guidance.errors import PlanError
from deorbit_guidance.planning import plan_deorbit
from deorbit_guidance.targets import TargetSpec
from deorbit_guidance.units import Scales
from domains import domain_id


def _setup(set_name, case="circular-15", gravity="kepler"):
    cfg = GuidanceConfig(targets=TargetSpec(name=set_name), gravity=gravity, opportunity="thesis")   # its pass
    r, v = get_case(case).state(cfg.profile.mu_m3ps2)
    ind = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert ind.converged
    sc = Scales(cfg.profile.mu_m3ps2, cfg.vehicle.mass_kg, cfg.profile.r_ref_m)
    j2 = J2 * (R_EQ_J2_M / sc.length_m) ** 2 if gravity == "j2" else 0.0      # the indirect's manual coast
    rc, vc = coast(r / sc.length_m, v / sc.velocity_mps, ind.manual_coast_s / sc.time_s, j2, sc)
    return cfg, ind, rc * sc.length_m, vc * sc.velocity_mps


@pytest.fixture(scope="module", params=["set3", "set5"])
def solved(request):
    cfg, ind, rc, vc = _setup(request.param)
    lead = [a for a in ind.arcs if a.kind == "burn"][0].start_s
    cvx = solve_convex(ind.t0_s, rc, vc, cfg.vehicle.mass_kg, cfg, ind.target_unit,
                       "CBC" if lead > 0 else "BC", coast_s=lead if lead > 0 else None, budget_s=60)
    return cfg, ind, cvx, lead, rc, vc


def test_converges_with_a_tight_relaxation(solved):
    cfg, _, cvx, *_ = solved
    assert cvx.converged, cvx.reason
    # max(σ − |u|) against a thrust acceleration of 0.56 m/s² (the SCP fixed point moves at the
    # 1e-5 level with the machine's floating-point path: 2.9e-5 m/s² measured on an AMD EPYC)
    assert 0.0 <= cvx.slack_max_mps2 < 1e-4
    assert cvx.virtual_control < 1e-6
    assert np.all(cvx.thrust_fraction > 1 - 1e-5)          # full thrust: the engine does not throttle


def test_ei_conditions_met(solved):
    cfg, _, cvx, *_ = solved
    fpa, speed = cfg.targets.ideal(cvx.ei["range_angle_rad"])
    assert abs(cvx.ei["altitude_m"] - cfg.targets.ei_altitude_m) < 1e-3
    assert abs(cvx.ei["fpa_deg"] - fpa) < 1e-5
    assert abs(cvx.ei["speed_mps"] - speed) < 1e-3


def test_propellant_and_primer_match_the_indirect_plan(solved):
    _, ind, cvx, lead, *_ = solved
    assert abs(cvx.propellant_kg / ind.propellant_kg - 1.0) < 0.002     # the 0.2 %
    assert abs(cvx.propellant_kg / ind.propellant_kg - 1.0) < 2e-5      # what it achieves here
    assert abs(cvx.burn_time_s - ind.burn_time_s) < 0.05
    # the primer recovered from the SOCP duals is the thrust direction and the indirect primer
    # (within 0.8°; 0.27° worst on an AMD EPYC, where the SCP fixed point moves at the 1e-5 level)
    assert cvx.primer_alignment_min > 0.9999
    worst = 0.0
    for k in range(1, cvx.n_nodes - 1):
        d = ind.direction_at(lead + cvx.times_s[k])
        worst = max(worst, math.degrees(math.acos(min(1.0, float(d @ cvx.primer_eci[k])))))
    assert worst < 0.2


def test_warm_resolve_mid_burn_keeps_the_cutoff(solved):
    cfg, ind, cvx, lead, rc, vc = solved
    # fly 20 s of the convex burn exactly, then re-solve from there with the plan as warm start
    from deorbit_guidance.convex.dynamics import propagate_burn
    sc = Scales(cfg.profile.mu_m3ps2, cfg.vehicle.mass_kg, cfg.profile.r_ref_m)
    r0, v0 = coast(rc / sc.length_m, vc / sc.velocity_mps, lead / sc.time_s, 0.0)
    t = np.linspace(0.0, 20.0, 41)
    acc = cfg.vehicle.thrust_n / (cfg.vehicle.mass_kg - cfg.vehicle.mass_flow_kgps * t)
    u = np.array([cvx.direction_at(lead + tt) for tt in t]) * (acc / sc.accel_mps2)[:, None]
    c_nd = cfg.vehicle.thrust_n / cfg.vehicle.mass_flow_kgps / sc.velocity_mps
    r1, v1, _ = propagate_burn(r0, v0, t / sc.time_s, u, np.linalg.norm(u, axis=1), c_nd, 0.0)
    m1 = cfg.vehicle.mass_kg - 20.0 * cfg.vehicle.mass_flow_kgps
    t1 = ind.t0_s + lead + 20.0
    again = solve_convex(t1, r1[-1] * sc.length_m, v1[-1] * sc.velocity_mps, m1, cfg, ind.target_unit, "BC",
                         warm=cvx, budget_s=30)
    assert again.converged, again.reason
    assert again.socp_solves <= 8
    assert abs((t1 + again.burn_time_s) - (ind.t0_s + cvx.cutoff_s)) < 0.05


def test_pinson_option5_gravity_is_feasible_but_not_better(solved):
    """Pinson's Option 5 (only −μ/|r̄|³ in A) converges to a fixed point that is feasible for the
    true dynamics but optimal for the frozen gravity field, so it can cost a little more than the
    gradient linearisation (which satisfies the true problem's optimality conditions)."""
    cfg, ind, cvx, lead, rc, vc = solved
    p5 = solve_convex(ind.t0_s, rc, vc, cfg.vehicle.mass_kg, cfg, ind.target_unit, "CBC" if lead > 0 else "BC",
                      coast_s=lead if lead > 0 else None, gravity_form="pinson", budget_s=60)
    assert p5.converged, p5.reason
    fpa, speed = cfg.targets.ideal(p5.ei["range_angle_rad"])
    assert abs(p5.ei["fpa_deg"] - fpa) < 1e-4 and abs(p5.ei["speed_mps"] - speed) < 1e-2
    # (p5's EI is met to 1e-4° and 1e-2 m/s, which leaves it a fraction of a kg either side:
    # 0.21 kg below on an AMD EPYC)
    assert cvx.propellant_kg - 0.5 <= p5.propellant_kg < cvx.propellant_kg * 1.002


def test_the_problem_is_built_once_per_size():
    a = get_problem(41, 2)
    assert get_problem(41, 2) is a and get_problem(43, 2) is not a


def test_the_assembled_socp_is_the_cvxpy_model(set3_state, monkeypatch):
    """BurnSOCP writes Clarabel's matrices itself; on the parameters of the first two
    successive iterations it has the cvxpy model's optimum (CvxpyBurnSOCP, DPP): cost, controls,
    the velocity rows' duals (the primer) agree to the solver's accuracy."""
    import deorbit_guidance.convex.solver as solver
    from deorbit_guidance.convex.socp import BurnSOCP, CvxpyBurnSOCP
    cfg, ind, rc, vc, lead = set3_state
    seen = []
    params = solver._params
    monkeypatch.setattr(solver, "_params", lambda *a, **k: seen.append(params(*a, **k)) or seen[-1])
    solve_convex(ind.t0_s, rc, vc, cfg.vehicle.mass_kg, cfg, ind.target_unit, "CBC", coast_s=lead, max_socp_solves=2)
    assert len(seen) == 2
    for vals in seen:
        n, k = len(vals["ubar"]), len(vals["b"])
        a, c = BurnSOCP(n, k), CvxpyBurnSOCP(n, k)
        assert a.solve(None, **dict(vals)) == c.solve(None, **dict(vals)) == "optimal"
        w = solver.VIRTUAL_CONTROL_WEIGHT
        # (Clarabel's accuracy floor: its feasibility tolerance 1e-8 on the state rows leaves
        # ν ~ 1e-8, which costs W·1e-8 = 1e-5, 8 ms of burn; a wrong row costs far more)
        assert abs((a.ds + w * np.abs(a.nu).sum()) - (c.ds + w * np.abs(c.nu).sum())) < 5e-5
        assert abs(a.ds - c.ds) < 5e-5
        assert np.max(np.abs(a.u - c.u)) < 5e-3 * np.max(np.linalg.norm(c.u, axis=1))     # (a flat optimum)
        assert np.max(a.sigma - np.linalg.norm(a.u, axis=1)) < 1e-6
        da, dc = a.duals / np.linalg.norm(a.duals), c.duals / np.linalg.norm(c.duals)
        assert min(np.max(np.abs(da - dc)), np.max(np.abs(da + dc))) < 1e-3


@pytest.mark.slow
def test_j2_plan_is_j2_exact_and_near_keplerian_below_the_limit():
    """Set 3: the J2 plan is within a few per cent of the Keplerian one and meets EI when flown
    by DOP853 in J2 gravity (validation/convex_j2.py)."""
    from validation.convex_j2 import fly_j2
    cfg, ind, rc, vc = _setup("set3", gravity="j2")
    lead = [a for a in ind.arcs if a.kind == "burn"][0].start_s
    m0 = cfg.vehicle.mass_kg
    # (a J2-aware plan starts at ignition: its leading coast is flown with J2 in the manual coast)
    seq, coast_s = ("CBC", lead) if lead > 0 else ("BC", None)
    cvx = solve_convex(ind.t0_s, rc, vc, m0, cfg, ind.target_unit, seq, coast_s=coast_s, budget_s=120)
    kep = solve_convex(ind.t0_s, rc, vc, m0, replace(cfg, gravity="kepler"), ind.target_unit, seq, coast_s=coast_s,
                       budget_s=60)
    assert cvx.converged and kep.converged, (cvx.reason, kep.reason)
    assert abs(cvx.propellant_kg / kep.propellant_kg - 1) < 0.05     # J2 is a perturbation here
    sc = Scales(cfg.profile.mu_m3ps2, m0, cfg.profile.r_ref_m)
    j2 = J2 * (R_EQ_J2_M / sc.length_m) ** 2
    r_ig, v_ig = coast(rc / sc.length_m, vc / sc.velocity_mps, lead / sc.time_s, j2, sc)
    fpa, speed = cfg.targets.ideal(cvx.ei["range_angle_rad"])
    g, V = fly_j2(cfg, lambda t: cvx.direction_at(cvx.ignition_s + t), cvx.burn_time_s,
                  r_ig * sc.length_m, v_ig * sc.velocity_mps, m0)
    assert abs(g - fpa) < 2e-3 and abs(V - speed) < 0.05


@pytest.mark.slow
def test_j2_set5_needs_the_longer_burn_at_the_transfer_apogee_limit():
    """Set 5 on circular-15 sits at the transfer-apogee limit (the target conic's apogee 339.7 km,
    the orbit 340 km): at the J2-aware plan's ignition time the Keplerian burn flown in J2
    gravity misses EI, and the convex J2 plan meets it (docs/convex.md, J2; it was ~40 % longer
    at the ignition of the J2-aware plans before they started at ignition, stop 25)."""
    from validation.convex_j2 import fly_j2
    cfg, ind, rc, vc = _setup("set5", gravity="j2")
    lead = [a for a in ind.arcs if a.kind == "burn"][0].start_s
    m0 = cfg.vehicle.mass_kg
    # (a J2-aware plan starts at ignition: its leading coast is flown with J2 in the manual coast)
    seq, coast_s = ("CBC", lead) if lead > 0 else ("BC", None)
    cvx = solve_convex(ind.t0_s, rc, vc, m0, cfg, ind.target_unit, seq, coast_s=coast_s, budget_s=120)
    kep = solve_convex(ind.t0_s, rc, vc, m0, replace(cfg, gravity="kepler"), ind.target_unit, seq, coast_s=coast_s,
                       budget_s=60)
    assert cvx.converged and kep.converged, (cvx.reason, kep.reason)
    sc = Scales(cfg.profile.mu_m3ps2, m0, cfg.profile.r_ref_m)
    j2 = J2 * (R_EQ_J2_M / sc.length_m) ** 2
    r_ig, v_ig = coast(rc / sc.length_m, vc / sc.velocity_mps, lead / sc.time_s, j2, sc)
    r_ig, v_ig = r_ig * sc.length_m, v_ig * sc.velocity_mps
    g, V = fly_j2(cfg, lambda t: cvx.direction_at(cvx.ignition_s + t), cvx.burn_time_s, r_ig, v_ig, m0)
    assert abs(g - cfg.targets.fpa_deg) < 2e-3 and abs(V - cfg.targets.speed_mps) < 0.05
    gk, Vk = fly_j2(cfg, lambda t: kep.direction_at(kep.ignition_s + t), kep.burn_time_s, r_ig, v_ig, m0)
    assert abs(gk - cfg.targets.fpa_deg) > 0.02 or abs(Vk - cfg.targets.speed_mps) > 1.0


@pytest.fixture(scope="module")
def set3_state():
    """circular-15 Set 3 after the indirect plan's manual coast, and its leading coast."""
    cfg, ind, rc, vc = _setup("set3")
    return cfg, ind, rc, vc, [a for a in ind.arcs if a.kind == "burn"][0].start_s


def test_a_failing_solve_says_why_in_our_words_without_a_library_warning(set3_state, capfd):
    """800 kg of propellant where the deorbit needs about 2,450: a not-converged plan whose
    reason names it, with the last SOCP status, the SOCP solves and the time; nothing on stderr."""
    import warnings
    cfg, ind, rc, vc, lead = set3_state
    capfd.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        p = solve_convex(ind.t0_s, rc, vc, cfg.vehicle.dry_mass_kg + 800.0, cfg, ind.target_unit, "CBC", coast_s=lead)
    assert not p.converged
    assert p.reason.startswith("the convex CBC solve did not converge: not enough propellant"), p.reason
    assert "800 kg on board" in p.reason and "last SOCP status" in p.reason and "SOCP solves" in p.reason
    assert p.reason.endswith(" s)")
    assert not caught and capfd.readouterr().err == ""


def test_the_socp_count_is_the_budget_that_decides(set3_state):
    """max_socp_solves stops the same request at the same point every time (the wall clock only
    watches): a not-converged plan, its reason the budget's."""
    cfg, ind, rc, vc, lead = set3_state
    runs = [solve_convex(ind.t0_s, rc, vc, cfg.vehicle.mass_kg, cfg, ind.target_unit, "CBC", coast_s=lead,
                         max_socp_solves=3) for _ in range(2)]
    for p in runs:
        assert not p.converged and p.socp_solves == 3
        assert p.reason.startswith("budget exceeded: the convex CBC solve stopped at its budget of 3 SOCP solves"), \
            p.reason
    assert runs[0].iterations == runs[1].iterations


def test_a_budget_limited_solve_ends_within_10_percent_of_its_budget(set3_state):
    """The ignition search over a whole orbit takes about 15 s (~400 SOCPs); with 1.5 s it stops
    at its watchdog, checked between and inside the SOCPs (Clarabel's own time limit) and in the
    cold start's scan: ended within 1.1 x the budget by the plan's own clock."""
    cfg, ind, rc, vc, _ = set3_state
    budget = 1.5
    p = solve_convex(ind.t0_s, rc, vc, cfg.vehicle.mass_kg, cfg, ind.target_unit, "CBC", budget_s=budget)
    assert not p.converged
    assert p.reason.startswith("budget exceeded: the convex CBC solve stopped at its 1.5-s wall-clock budget "
                               "(watchdog)"), p.reason
    assert "SOCP solves" in p.reason and "last SOCP status" in p.reason
    assert p.solve_time_ms <= 1.1 * budget * 1e3, p.solve_time_ms


def test_a_convex_solve_out_of_budget_exits_1_with_the_reason(monkeypatch, capsys):
    """`deorbit solve --method convex` (the thesis's pass: the convex ignition search alone) with
    a first-plan budget of 1.5 s: exit 1, one stderr line with the reason, no library warning."""
    import deorbit_guidance.convex.guidance as convex_guidance
    from deorbit_guidance.cli.main import main
    monkeypatch.setattr(convex_guidance, "FIRST_BUDGET_S", 1.5)
    rc = main(["solve", "--method", "convex", "--case", "circular-15", "--targets", "set3", "--opportunity", "thesis"])
    err = capsys.readouterr().err
    assert rc == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("deorbit: solve did not converge: budget exceeded"), err


def test_bad_input_is_rejected():
    cfg = GuidanceConfig(targets=TargetSpec(name="set5"))
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    with pytest.raises(PlanError, match="BC and CBC"):
        solve_convex(0.0, r, v, cfg.vehicle.mass_kg, cfg, None, "BCB")
    with pytest.raises(PlanError, match="finite"):
        solve_convex(0.0, r * np.nan, v, cfg.vehicle.mass_kg, cfg, None, "BC")
    with pytest.raises(PlanError, match="dry mass"):
        solve_convex(0.0, r, v, cfg.vehicle.dry_mass_kg, cfg, None, "BC")
    with pytest.raises(PlanError, match="gravity_form"):
        solve_convex(0.0, r, v, cfg.vehicle.mass_kg, cfg, None, "BC", gravity_form="nope")
    out = ConvexGuidance(cfg).update(0.0, r * 0.5, v, cfg.vehicle.mass_kg)
    assert out.phase.name == "FAULT" and "EI" in out.reason


def test_config_method_option():
    assert GuidanceConfig().method == "indirect"
    cfg = GuidanceConfig.from_params({"guidance.method": "convex"})
    assert cfg.method == "convex"
    assert GuidanceConfig.from_params(cfg.to_params()) == cfg
    with pytest.raises(ConfigError, match="method"):
        GuidanceConfig(method="direct")


@pytest.mark.slow
def test_closed_loop_circular15_reaches_ei():
    from deorbit_guidance.closed_loop import fly
    cfg = GuidanceConfig(targets=TargetSpec(name="set3"))
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    g = ConvexGuidance(cfg)
    rep = fly(cfg, r, v, cfg.vehicle.mass_kg, guidance=g)
    assert rep["reached"]
    fpa, speed = cfg.targets.ideal(rep["range_angle_rad"])
    assert abs(rep["fpa_deg"] - fpa) < 0.02
    assert abs(rep["speed_mps"] - speed) < 2.0


def _ignition_state(set_name):
    """circular-15's state at the first plan's first burn start, its targeted point."""
    from deorbit_guidance.kepler import coast_si, orbital_period_s
    from deorbit_guidance.planning import choose_target
    cfg = GuidanceConfig(targets=TargetSpec(name=set_name))
    mu = cfg.profile.mu_m3ps2
    r, v = get_case("circular-15").state(mu)
    pt = choose_target(0.0, r, v, cfg)
    period = orbital_period_s(r, v, mu)
    c0 = max((math.floor(pt.site_time_s / period) - 1) * period, 0.0)
    rc, vc = coast_si(r, v, c0, mu)
    return cfg, pt.unit, c0, rc, vc


@pytest.mark.parametrize("set_name", ["set3", "set5"])
def test_cold_fallback_starts_the_indirect_solve_from_the_convex_plan(monkeypatch, set_name):
    """With the indirect cold start made to fail, guidance.cold_fallback: convex still solves BC,
    to the same optimum (the shooting vector is fitted to the convex burn, fallback.py)."""
    import deorbit_guidance.planning.solver as psolver
    cfg, unit, c0, rc, vc = _ignition_state(set_name)
    m0 = cfg.vehicle.mass_kg
    ref = psolver.Solver(cfg, "BC", unit).solve(c0, rc, vc, m0)
    assert ref.converged
    monkeypatch.setattr(psolver, "solve_cold", lambda ctx, seq: (None, 0, "made to fail"))
    off = psolver.Solver(cfg, "BC", unit).solve(c0, rc, vc, m0)
    assert not off.converged and "made to fail" in off.reason
    from deorbit_guidance.convex.fallback import convex_start
    on = psolver.Solver(replace(cfg, cold_fallback="convex"), "BC", unit, fallback=convex_start).solve(c0, rc, vc, m0)
    assert on.converged, on.reason
    assert abs(on.burn_time_s - ref.burn_time_s) < 1e-6 * ref.burn_time_s


def test_cold_fallback_option():
    import deorbit_guidance.planning.solver as psolver
    from deorbit_guidance.convex.fallback import convex_start
    from deorbit_guidance.guidance import Guidance, cold_fallback_for, make_guidance
    assert GuidanceConfig().cold_fallback == "none"        # off by default (docs/convex.md, fallback)
    cfg = GuidanceConfig.from_params({"guidance.cold_fallback": "convex"})
    assert cfg.cold_fallback == "convex" and GuidanceConfig.from_params(cfg.to_params()) == cfg
    with pytest.raises(ConfigError, match="cold_fallback"):
        GuidanceConfig(cold_fallback="direct")
    # handed in, never registered by an import: a Solver without it says how to get it
    with pytest.raises(PlanError, match="needs its fallback handed in"):
        psolver.Solver(cfg, "BC", None)
    assert psolver.Solver(cfg, "BC", None, fallback=convex_start).cold_fallback is convex_start
    with psolver.cold_fallback(convex_start):
        assert psolver.Solver(cfg, "BC", None).cold_fallback is convex_start
    assert cold_fallback_for(cfg) is convex_start and cold_fallback_for(GuidanceConfig()) is None
    assert make_guidance(cfg)._fallback is convex_start and Guidance(cfg)._fallback is convex_start


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.ros
def test_dds_sim_with_the_convex_method_reaches_ei(tmp_path):
    """`deorbit sim --method convex --case circular-15` over real DDS (sim and guidance nodes as
    processes) reaches EI within 0.02 deg / 2 m/s with no command timeout in the burn (~6 min:
    the convex plan takes the later opportunity, 76,718 s of coast in 1-s lockstep)."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "ros"))
    p = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "sim", "--method", "convex", "--case",
                        "circular-15", "--domain-id", str(domain_id(54)), "--json", "--quiet", "--run-dir", str(tmp_path)],
                       capture_output=True, text=True, timeout=1500, cwd=root, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    rep = json.loads(p.stdout)
    assert rep["reached"] and rep["ok"] and rep["timeouts_burning"] == 0
    assert abs(rep["verdict"]["fpa_err_deg"]) < 0.02 and abs(rep["verdict"]["speed_err_mps"]) < 2.0
