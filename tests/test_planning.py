"""Planner: outer loop, EI accuracy, open-loop flight through an independent integrator,
warm starts, path constraint and bad input."""
import math

import numpy as np
import pytest

from deorbit_guidance.cases import CASES
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.kepler import coast_si
from deorbit_guidance.open_loop import fly_open_loop
from deorbit_guidance.planning import PlanError, Solver, check_state, plan_deorbit, remaining_sequence
from deorbit_guidance.targets import TargetSpec


@pytest.fixture(scope="module")
def set3_plan():
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="CBC")
    r, v = CASES["circular-12"].state(cfg.profile.mu_m3ps2)
    return cfg, r, v, plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)


def test_set3_plan_lies_on_the_targeting_functions(set3_plan):
    cfg, _, _, plan = set3_plan
    assert plan.converged, plan.reason
    e = plan.ei
    gam, vel = cfg.targets.ideal(e["range_angle_rad"])
    assert abs(e["altitude_m"] - 120e3) < 10.0
    assert abs(e["fpa_deg"] - gam) < 1e-3
    assert abs(e["speed_mps"] - vel) < 0.1
    assert e["crossrange_km"] <= cfg.limits.crossrange_tol_m / 1e3
    assert [a.kind for a in plan.arcs] == ["coast", "burn", "coast"]


def test_plan_flown_open_loop_reaches_ei(set3_plan):
    cfg, r, v, plan = set3_plan
    rc, vc = coast_si(r, v, plan.manual_coast_s, cfg.profile.mu_m3ps2)
    flown = fly_open_loop(plan, rc, vc, cfg.vehicle.mass_kg, cfg)
    assert flown is not None
    assert abs(flown["fpa_deg"] - plan.ei["fpa_deg"]) < 5e-3
    assert abs(flown["speed_mps"] - plan.ei["speed_mps"]) < 0.2
    assert abs(flown["time_s"] - plan.ei["time_s"]) < 1.0


def test_warm_restart_one_second_later_takes_few_iterations(set3_plan):
    cfg, r, v, plan = set3_plan
    solver = Solver(cfg, "CBC", plan.target_unit)
    t1 = plan.t0_s + 1.0
    r1, v1 = coast_si(r, v, plan.manual_coast_s + 1.0, cfg.profile.mu_m3ps2)
    seq = remaining_sequence(plan, t1)
    again = solver.solve(t1, r1, v1, cfg.vehicle.mass_kg, warm=plan, sequence=seq)
    assert again.converged
    assert again.iterations <= 3
    assert abs(again.burn_time_s - plan.burn_time_s) < 0.05


def test_bad_states_are_rejected_with_reasons():
    cfg = GuidanceConfig()
    r, v = CASES["circular-1"].state()
    with pytest.raises(PlanError, match="non-finite"):
        check_state(r * np.nan, v, 9e4, cfg)
    with pytest.raises(PlanError, match="below EI"):
        check_state(r * 0.9, v, 9e4, cfg)
    with pytest.raises(PlanError, match="escape"):
        check_state(r, v * 1.5, 9e4, cfg)
    with pytest.raises(PlanError, match="mass_kg must be > 0"):
        check_state(r, v, 0.0, cfg)
    with pytest.raises(PlanError, match="dry mass"):
        check_state(r, v, 1e4, cfg)


def test_path_constraint_rejects_a_pass_below_ei():
    """The same EI state one transfer-orbit period later satisfies every shooting
    equation, but the trajectory has then passed below EI: the plan must be invalid."""
    from deorbit_guidance.planning import Plan
    from deorbit_guidance.planning.problem import Context
    from deorbit_guidance.targets import TerminalConditions
    cfg = GuidanceConfig(targets=TargetSpec("set5"), sequence="BC")
    r, v = CASES["circular-3"].state(cfg.profile.mu_m3ps2)
    solver = Solver(cfg, "BC", None)
    plan = solver.solve(0.0, r, v, cfg.vehicle.mass_kg)
    assert plan.converged
    inner = plan._inner
    sc = inner.scales
    ctx = Context(inner.r0, inner.v0, inner.m0, inner.eng, TerminalConditions(cfg.targets, sc.velocity_mps), sc)
    prob = ctx.problem("BC", inner.z)
    _, ends, _ = prob.arcs(inner.z)
    rb, vb = ends[0].r, ends[0].v
    a = 1.0 / (2.0 / np.linalg.norm(rb) - vb @ vb)
    z = inner.z.copy()
    z[-1] += 2 * math.pi * a ** 1.5
    assert np.max(np.abs(ctx.problem("BC", z).residual(z))) < 1e-8     # still a root
    bad = Plan(False, "", "BC", "set5", 0.0, mass_kg=cfg.vehicle.mass_kg)
    solver._finish(bad, ctx, z, 0.0, "BC")
    assert not bad.converged and "below EI" in bad.reason


@pytest.mark.slow                  # ~10 s
def test_coast_between_burns_keeps_the_ignition_time_free():
    """A disturbed state in the coast of BCB re-solves in a few Newton steps when the
    coast is a shooting arc ended by S = 0 (the final burn's timing absorbs the error).
    (Without the EI constraints: a burn to EI is not usable in the standard profile.)"""
    from deorbit_guidance.constants import EI_CONSTRAINTS_OFF
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="BCB", ei_constraints=EI_CONSTRAINTS_OFF)
    r, v = CASES["circular-12"].state(cfg.profile.mu_m3ps2)
    plan = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert plan.converged, plan.reason
    burn1, coast, burn2 = plan.arcs
    assert (burn1.kind, coast.kind, burn2.kind) == ("burn", "coast", "burn")
    t1 = coast.start_s + 100.0
    inner, sc = plan._inner, plan._inner.scales
    x = inner.z[6:12]                                   # node: state at the start of the coast
    r1, v1 = coast_si(x[:3] * sc.length_m, x[3:] * sc.velocity_mps, 100.0, cfg.profile.mu_m3ps2)
    v1 = v1 + 0.02 * v1 / np.linalg.norm(v1)            # 2 cm/s along track (about 2 s of J2)
    m1 = cfg.vehicle.mass_kg - burn1.duration_s * cfg.vehicle.mass_flow_kgps
    seq = remaining_sequence(plan, plan.t0_s + t1)
    assert seq == "CB"
    solver = Solver(cfg, "BCB", plan.target_unit)
    again = solver.solve(plan.t0_s + t1, r1, v1, m1, warm=plan, sequence=seq, quick=True, between_burns=True)
    assert again.converged, again.reason
    assert again.iterations <= 4
    gam, vel = cfg.targets.ideal(again.ei["range_angle_rad"])
    assert abs(again.ei["fpa_deg"] - gam) < 1e-3 and abs(again.ei["speed_mps"] - vel) < 0.1
    # the ignition moved (the coast is free), by well under a minute
    ign = again.t0_s + again.arcs[1].start_s
    assert 1e-3 < abs(ign - (plan.t0_s + burn2.start_s)) < 60.0


def test_bc_whose_final_coast_vanishes_ends_as_burn_to_ei():
    """circular-28 (1100 km), thesis profile: the EI-speed continuation of BC crosses the
    kink of γ*(Θ) (blended) and the final coast shrinks to zero; the solve goes on as B,
    whose switching function at EI is >= 0 (no final coast could save propellant)."""
    from deorbit_guidance.constants import PROFILES
    from deorbit_guidance.planning import choose_target, orbital_period_s
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="BC", profile=PROFILES["thesis"])
    mu = cfg.profile.mu_m3ps2
    r, v = CASES["circular-28"].state(mu)
    pt = choose_target(0.0, r, v, cfg)
    period = orbital_period_s(r, v, mu)
    c = (math.floor(pt.site_time_s / period) - 1) * period + period / 8
    rc, vc = coast_si(r, v, c, mu)
    solver = Solver(cfg, "BC", pt.unit)
    plan = solver.solve(c, rc, vc, cfg.vehicle.mass_kg)
    assert plan.converged, plan.reason
    assert plan.sequence == "B" and solver.sequence == "B"
    assert "zero-coast bound" in plan.note
    assert solver.end_switching(plan) >= 0.0
    gam, vel = cfg.targets.ideal(plan.ei["range_angle_rad"])
    assert abs(plan.ei["fpa_deg"] - gam) < 1e-3 and abs(plan.ei["speed_mps"] - vel) < 0.1
    assert abs(plan.ei["altitude_m"] - 120e3) < 10.0


@pytest.fixture(scope="module")
def circular25_bc():
    """circular-25 (800 km), thesis profile: a cold BC solve from the manual-coast end."""
    from deorbit_guidance.constants import PROFILES
    from deorbit_guidance.planning import choose_target, orbital_period_s
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="BC", profile=PROFILES["thesis"])
    mu = cfg.profile.mu_m3ps2
    r, v = CASES["circular-25"].state(mu)
    pt = choose_target(0.0, r, v, cfg)
    period = orbital_period_s(r, v, mu)
    c = (math.floor(pt.site_time_s / period) - 1) * period
    rc, vc = coast_si(r, v, c, mu)
    solver = Solver(cfg, "BC", pt.unit)
    return cfg, solver, c, rc, vc, solver.solve(c, rc, vc, cfg.vehicle.mass_kg)


def test_bc_continuation_steps_over_a_primer_null(circular25_bc):
    """On the way to the target EI speed the BC burn's primer passes within 0.1 % of zero
    mid-burn (the thrust direction turns over in seconds) and the burn's segment count
    changes there; the pseudo-arclength path stalls and is restarted past it
    (planning._continue, restarts)."""
    cfg, _, _, _, _, plan = circular25_bc
    assert plan.converged, plan.reason
    assert plan.sequence == "BC" and 1000.0 < plan.burn_time_s < 2000.0
    gam, vel = cfg.targets.ideal(plan.ei["range_angle_rad"])
    assert abs(plan.ei["fpa_deg"] - gam) < 1e-3 and abs(plan.ei["speed_mps"] - vel) < 0.1
    assert abs(plan.ei["altitude_m"] - 120e3) < 10.0


def test_quick_warm_solve_of_bc_does_not_fall_back_to_a_cold_solve(circular25_bc):
    """The outer search's warm solves (quick) stay Newton only for BC too; the costly cold
    fallback is for the closed loop's burn in progress."""
    cfg, solver, c, rc, vc, plan = circular25_bc
    near = solver.solve(c, rc, vc, 0.9 * cfg.vehicle.mass_kg, warm=plan, quick=True)
    assert near.converged, near.reason
    far = solver.solve(c, rc, vc, 0.7 * cfg.vehicle.mass_kg, warm=plan, quick=True)
    assert not far.converged and far.reason == "Newton did not converge"


@pytest.mark.slow                  # ~11 s
def test_j2_plan_meets_the_crossrange_tolerance_under_j2():
    """elliptic-9 BC, J2-aware: the Keplerian search's best plan (921 km) lands at 1,050 km
    once its 8-h manual coast and its flight are J2's; the outer loop tightens the search
    until the J2 plan meets 1,000 km. Its reported EI is what a J2 flight of it (the
    plant's gravity, DOP853) reaches."""
    from dataclasses import replace

    from deorbit_guidance.perturbed import coast_j2
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="BC", gravity="j2")
    mu, m = cfg.profile.mu_m3ps2, cfg.vehicle.mass_kg
    r, v = CASES["elliptic-9"].state(mu)
    kep = plan_deorbit(0.0, r, v, m, replace(cfg, gravity="kepler"))
    rc, vc = coast_j2(r, v, kep.manual_coast_s, mu)
    naive = Solver(cfg, kep.sequence, kep.target_unit).solve(kep.manual_coast_s, rc, vc, m, warm=kep)
    # (before the search's 500 km crossrange margin, issue 14, this naive J2 plan was over 1,000 km)
    assert naive.converged

    plan = plan_deorbit(0.0, r, v, m, cfg)
    assert plan.converged, plan.reason
    assert plan.ei["crossrange_km"] <= 1000.0
    rc, vc = coast_j2(r, v, plan.manual_coast_s, mu)
    got = fly_open_loop(plan, rc, vc, m, cfg, gravity="j2")
    assert abs(got["fpa_deg"] - plan.ei["fpa_deg"]) < 2e-3
    assert abs(got["speed_mps"] - plan.ei["speed_mps"]) < 0.2
    assert abs(got["crossrange_km"] - plan.ei["crossrange_km"]) < 1.0


@pytest.mark.parametrize("seq", ["BC", "CBC"])
def test_j2_moves_a_free_plan_out_of_the_window_it_is_held_at_the_bound(seq):
    """circular-3, Set 3, standard profile, J2-aware: the Keplerian plan is free inside the
    window (Θ_EI 1.397 rad), J2 moves its EI out (CBC: 1.412 rad; BC: the J2 solve does not
    converge). Issue 14: the outer loop holds Θ_EI at the bound (1.399 rad) instead of
    keeping the out-of-window plan (which made `--sequence auto` fly BCB)."""
    from dataclasses import replace
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence=seq, gravity="j2", opportunity="thesis")
    mu, m = cfg.profile.mu_m3ps2, cfg.vehicle.mass_kg
    r, v = CASES["circular-3"].state(mu)
    kep = plan_deorbit(0.0, r, v, m, replace(cfg, gravity="kepler"))
    assert kep.converged and cfg.ei_constraints.in_window(kep.ei.range_angle_rad)
    assert kep.solved.range_pin_rad is None
    plan = plan_deorbit(0.0, r, v, m, cfg)
    assert plan.converged, plan.reason
    assert plan.usable, plan.usability.reasons
    assert abs(plan.ei.range_angle_rad - (cfg.ei_constraints.ei_range_max_rad - 1e-3)) < 1e-6
    assert plan.burn_time_s < 1.05 * kep.burn_time_s


@pytest.fixture(scope="module")
def circular_22_bcb():
    """circular-22, Set 3, standard profile, the thesis's pass (where these were measured):
    BCB's optimum (Θ_EI held at 1.399 rad) ends its last burn at EI, and BCBC's optimum has
    no final coast (S/q at EI >= 0)."""
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="BCB", opportunity="thesis")
    r, v = CASES["circular-22"].state(cfg.profile.mu_m3ps2)
    bcb = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg, "BCB")
    assert bcb.converged, bcb.reason
    return cfg, r, v, bcb


@pytest.mark.slow                  # ~8 s (the BCB search)
def test_a_final_coast_held_at_the_minimum_continues_bcbc_from_bcb(circular_22_bcb):
    """Solver.hold_final_coast: BCBC with its final coast held (shooting.residual: H just before
    the last cutoff is zero instead of H(τf) and S at the cutoff each). At a held coast of 0 the
    system is BCB's; held at 601 s the plan meets the targets (a numerical flight of it agrees)
    and costs more than BCB, less than holding nothing would allow (CBC: 909 s)."""
    cfg, r, v, bcb = circular_22_bcb
    solver = Solver(cfg, "BCBC", bcb.target_unit)
    held = solver.hold_final_coast(bcb, 601.0)
    assert held.converged, held.reason
    assert held.sequence == "BCBC" and abs(held.arcs[-1].duration_s - 601.0) < 1e-6
    assert held.usable, held.usability.reasons
    assert bcb.burn_time_s < held.burn_time_s < 1.2 * bcb.burn_time_s
    rc, vc = coast_si(r, v, held.t0_s, cfg.profile.mu_m3ps2)
    got = fly_open_loop(held, rc, vc, cfg.vehicle.mass_kg, cfg)
    assert abs(got["fpa_deg"] - held.ei["fpa_deg"]) < 1e-4
    assert abs(got["speed_mps"] - held.ei["speed_mps"]) < 0.01
    assert abs(got["range_angle_rad"] - held.ei["range_angle_rad"]) < 1e-5
    short = solver.hold_final_coast(bcb, 1.0)      # continuous in the held coast from BCB
    assert short.converged and abs(short.burn_time_s - bcb.burn_time_s) < 0.5


@pytest.mark.slow                  # ~25 s
def test_the_held_final_coast_is_near_optimal_against_a_direct_optimisation(circular_22_bcb):
    """An independent check of the held conditions: SLSQP minimising the burn time over the
    same shooting variables subject only to feasibility (state continuity, the target
    conditions, the held coast; the costates free steering parameters per arc) does not beat
    the held plan by more than 0.05 s (measured: 0.0098 s of 328.70 s at 601 s; at 100 s,
    0.0002 s). Unconstrained plans are not beaten at all (BCB below), so the small gap is the
    held conditions' (the difference grows with the held coast; not explained yet)."""
    from scipy.optimize import minimize

    from deorbit_guidance.shooting import ShootingProblem
    from deorbit_guidance.targets import TerminalConditions

    cfg, r, v, bcb = circular_22_bcb
    held = Solver(cfg, "BCBC", bcb.target_unit).hold_final_coast(bcb, 601.0)
    for plan, tol_s in ((bcb, 1e-3), (held, 0.05)):
        best_s = _direct_burn_time(plan, cfg, minimize, ShootingProblem, TerminalConditions)
        assert best_s > plan.burn_time_s - tol_s, (plan.sequence, best_s, plan.burn_time_s)


def _direct_burn_time(plan, cfg, minimize, ShootingProblem, TerminalConditions):
    """The least burn time SLSQP finds from the plan's solution over its shooting variables,
    subject to state continuity, the target conditions and a held final coast only."""
    inn = plan.solved
    sc, seq, N = inn.scales, inn.seq, len(inn.seq)
    term = TerminalConditions(cfg.targets, sc.velocity_mps, plan.target_unit, sc.length_m)
    term.range_pin = inn.range_pin_rad
    term.final_coast_pin = inn.final_coast_pin
    prob = ShootingProblem(inn.r0, inn.v0, inn.m0, inn.eng, seq, term, inn.n_seg)
    rows = [12 * a + i for a in range(N - 1) for i in range(6)] + [12 * (N - 1) + i for i in range(term.k)]
    if inn.final_coast_pin is not None:
        rows.append(prob.residual(inn.z).size - 1)
    w = np.zeros(inn.z.size)
    w[[-N + i for i, c in enumerate(seq) if c == "B"]] = sc.time_s
    res = minimize(lambda z: w @ z, inn.z.copy(), jac=lambda z: w, method="SLSQP",
                   constraints=[{"type": "eq", "fun": lambda z: prob.residual(z)[rows],
                                 "jac": lambda z: prob.jacobian(z)[1][rows]}],
                   bounds=[(None, None)] * (inn.z.size - N) + [(0, None)] * N,
                   options={"maxiter": 300, "ftol": 1e-12})
    assert np.max(np.abs(prob.residual(res.x)[rows])) < 1e-9
    return float(w @ res.x)
