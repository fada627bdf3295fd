"""Operational EI constraints (issue 14, docs/usable_ei.md): configuration, the range pin of
the terminal conditions, the usability verdict, and the planner honouring them."""
import math
from dataclasses import replace

import numpy as np
import pytest

from deorbit_guidance.cases import CASES
from deorbit_guidance.config import ConfigError, GuidanceConfig
from deorbit_guidance.constants import EI_CONSTRAINTS_OFF, PROFILES, EIConstraints
from deorbit_guidance.planning import plan_auto, plan_deorbit
from deorbit_guidance.solution import EIConditions, assess_usability
from deorbit_guidance.targets import TargetSpec, TerminalConditions

VU = 7905.37
U_HAC = np.array([0.2, -0.9, 0.45]) / np.linalg.norm([0.2, -0.9, 0.45])


# --- configuration ---------------------------------------------------------------------------
def test_standard_profile_turns_the_constraints_on_and_thesis_off():
    std = GuidanceConfig().ei_constraints
    assert (std.ei_range_min_rad, std.ei_range_max_rad, std.min_final_coast_s, std.floor_altitude_m) == \
        (1.1, 1.4, 600.0, 120e3)
    assert std.window_active
    th = GuidanceConfig(profile=PROFILES["thesis"]).ei_constraints
    assert th == EI_CONSTRAINTS_OFF and not th.window_active and th.min_final_coast_s == 0.0


def test_flat_parameters_round_trip_and_follow_a_named_profile():
    cfg = GuidanceConfig.from_params({"ei_constraints.min_final_coast_s": 900.0,
                                      "ei_constraints.ei_range_max_rad": 1.5})
    assert cfg.ei_constraints.min_final_coast_s == 900.0 and cfg.ei_constraints.ei_range_max_rad == 1.5
    assert GuidanceConfig.from_params(cfg.to_params()) == cfg
    # choosing a named profile applies its preset unless the constraints are given too
    assert GuidanceConfig.from_params({"profile.name": "thesis"}).ei_constraints == EI_CONSTRAINTS_OFF
    both = GuidanceConfig.from_params({"profile.name": "thesis", "ei_constraints.min_final_coast_s": 300.0})
    assert both.ei_constraints.min_final_coast_s == 300.0


@pytest.mark.parametrize("bad", [{"ei_constraints.ei_range_min_rad": 1.5},          # min above max
                                 {"ei_constraints.min_final_coast_s": -1.0},
                                 {"ei_constraints.floor_altitude_m": 130e3},         # above EI
                                 {"ei_constraints.ei_range_max_rad": float("nan")}])
def test_bad_constraints_are_rejected(bad):
    with pytest.raises(ConfigError, match="ei_constraints"):
        GuidanceConfig.from_params(bad)


# --- the range pin ------------------------------------------------------------------------------
def _ei_state():
    r_hat = np.array([0.6, 0.3, 0.2]) / np.linalg.norm([0.6, 0.3, 0.2])
    h = np.cross(r_hat, U_HAC)
    h /= np.linalg.norm(h)
    t_hat = np.cross(h, r_hat)
    g = math.radians(-1.1)
    r_ei = (6378 + 120) / 6378
    return r_ei * r_hat, 0.997 * (math.sin(g) * r_hat + math.cos(g) * (0.99 * t_hat + 0.141 * h))


@pytest.mark.parametrize("name", ["set1", "set3", "set5", "line"])
def test_range_pin_adds_one_constraint_with_exact_gradient_and_keeps_six_equations(name):
    tc = TerminalConditions(TargetSpec(name), VU, U_HAC)
    k0 = tc.k
    tc.range_pin = 1.3
    assert tc.k == k0 + 1
    r, v = _ei_state()
    psi, G = tc.psi_grad(r[None], v[None])
    assert psi.shape[-1] == tc.k
    assert abs(psi[0, -1] - (r @ U_HAC - tc.r_ei * math.cos(1.3))) < 1e-15
    x = np.r_[r, v]
    fd = np.zeros((6, tc.k))
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1e-7
        fd[j] = (tc.psi_grad((x + e)[None, :3], (x + e)[None, 3:])[0][0]
                 - tc.psi_grad((x - e)[None, :3], (x - e)[None, 3:])[0][0]) / 2e-7
    assert np.max(np.abs(G[0] - fd)) < 1e-7
    lam = G[0] @ np.random.default_rng(2).normal(size=tc.k)
    res = tc.residual(r[None], v[None], lam[None, :3], lam[None, 3:])[0]
    assert res.shape == (6,) and np.max(np.abs(res[tc.k:])) < 1e-12
    tc.range_pin = None
    assert tc.k == k0


def test_range_pin_is_refused_where_the_set_fixes_the_range():
    tc = TerminalConditions(TargetSpec("set4"), VU, U_HAC)
    with pytest.raises(ValueError, match="fixes the EI range"):
        tc.range_pin = 1.3


# --- the verdict --------------------------------------------------------------------------------
def _ei(theta, cr_km=100.0):
    return EIConditions(1000.0, 120e3, 7880.0, -1.2, theta, cr_km)


def test_usability_names_each_broken_constraint():
    c = EIConstraints()
    ok = assess_usability(_ei(1.3), 1500.0, 180e3, c, 1000e3)
    assert ok.usable and ok.reasons == ()
    cases = {"outside the window": (_ei(1.7), 1500.0, 180e3),
             "last burn ends at EI": (_ei(1.3), 0.0, 180e3),
             "final coast 300 s": (_ei(1.3), 300.0, 180e3),
             "below the 120.0 km floor": (_ei(1.3), 1500.0, 95e3),
             "crossrange 1200 km": (_ei(1.3, 1200.0), 1500.0, 180e3)}
    for what, (ei, coast, hmin) in cases.items():
        u = assess_usability(ei, coast, hmin, c, 1000e3)
        assert not u.usable and len(u.reasons) == 1 and what in u.reasons[0], (what, u.reasons)
    # the thesis's problem: no window, no minimum coast
    assert assess_usability(_ei(2.5), 0.0, 180e3, EI_CONSTRAINTS_OFF, 1000e3).usable
    # a zero minimum coast allows a burn to EI
    assert assess_usability(_ei(1.3), 0.0, 180e3, replace(c, min_final_coast_s=0.0), 1000e3).usable


# --- the planner ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_cbc_places_its_burn_so_the_ei_range_lies_on_the_window_bound():
    """circular-5, Set 3: the free optimum reaches EI at Θ = 1.74 rad on the shallow clamp;
    with the window the burn start moves so Θ_EI is held 1 mrad inside 1.4 rad, at about the same burn."""
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="CBC")
    r, v = CASES["circular-5"].state(cfg.profile.mu_m3ps2)
    on = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    off = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, replace(cfg, ei_constraints=EI_CONSTRAINTS_OFF))
    assert on.converged and off.converged
    assert off.ei.range_angle_rad > 1.5
    from deorbit_guidance.planning.ei_window import PIN_MARGIN_RAD
    assert abs(on.ei.range_angle_rad - (1.4 - PIN_MARGIN_RAD)) < 1e-6      # held 1 mrad inside the bound
    assert on.usable, on.usability.reasons
    assert on.usability.final_coast_s >= 600.0
    assert on.burn_time_s < off.burn_time_s + 1.0
    gam, vel = cfg.targets.ideal(on.ei.range_angle_rad)
    assert abs(on.ei.fpa_deg - gam) < 1e-3 and abs(on.ei.speed_mps - vel) < 0.1


@pytest.mark.slow
def test_a_burn_to_ei_is_not_usable_and_auto_drops_it_with_the_reason():
    """A sequence ending in a burn ends it at EI: with a minimum final coast auto does not
    even plan it (it could never be flown), and says so; the cheaper burn to EI is allowed
    again with the limit at 0."""
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="auto")
    r, v = CASES["circular-5"].state(cfg.profile.mu_m3ps2)
    plan = plan_auto(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert plan.usable and plan.sequence in ("CBC", "BC", "BCBC")
    by_seq = {c["sequence"]: c for c in plan.candidates}
    assert not by_seq["BCB"]["converged"] and not by_seq["BCB"]["usable"]
    assert "last burn at EI" in by_seq["BCB"]["dropped"] and "not planned" in by_seq["BCB"]["dropped"]
    bcb = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg, "BCB")
    assert bcb.converged and not bcb.usable
    assert any("last burn ends at EI" in why for why in bcb.usability.reasons)
    assert bcb.propellant_kg < plan.propellant_kg      # the cheaper one is not flyable
    free = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg,
                        replace(cfg, ei_constraints=replace(cfg.ei_constraints, min_final_coast_s=0.0)), "BCB")
    assert free.usable


@pytest.mark.slow
def test_thesis_search_finds_the_crossrange_boundary_opportunity():
    """elliptic-1, Set 3, thesis profile, CBC: the cheaper grid plans lie just outside the
    1000-km crossrange tolerance (1,010 km); the search used to keep a 438.7-s plan, the
    boundary between them burns about half that (docs/usable_ei.md, the scan)."""
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="CBC", profile=PROFILES["thesis"])
    r, v = CASES["elliptic-1"].state(cfg.profile.mu_m3ps2)
    plan = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert plan.converged
    assert plan.burn_time_s < 250.0
    assert plan.ei.crossrange_km <= 1000.0 + 1e-6


@pytest.mark.slow                  # ~15 s
def test_thesis_search_finds_a_branch_between_grid_points():
    """elliptic-15, Set 3, thesis profile, CBC: the cheapest opportunity of the first target
    point's window (753 s, crossrange 896 km, Θ_EI 0.47 rad) lives on a branch of solutions
    for burn starts 24,150-24,540 s only, between two grid points (P/8 apart) where neither
    the continuation nor a cold solve converges; the search used to go on to 824.4 s. The
    scan (validation.burn_start_scan, 90 s) finds 754.0 s there."""
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="CBC", profile=PROFILES["thesis"])
    r, v = CASES["elliptic-15"].state(cfg.profile.mu_m3ps2)
    plan = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert plan.converged, plan.reason
    assert plan.burn_time_s <= 754.0 * 1.01
    assert plan.ei.crossrange_km <= 1000.0 + 1e-6


@pytest.mark.slow
def test_low_orbit_plan_keeps_the_engine_off_600_s_before_ei():
    """circular-1 (200 km), Set 3: the optimal cutoff of BC/CBC is 455 s before EI; with the
    minimum final coast the plan meets it (a costlier plan, not a dropped sequence)."""
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="CBC")
    r, v = CASES["circular-1"].state(cfg.profile.mu_m3ps2)
    plan = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert plan.usable, plan.usability.reasons
    assert plan.usability.final_coast_s >= 600.0
    assert 1.1 <= plan.ei.range_angle_rad <= 1.4


def _plan_at(ignition_s, burn_s):
    from deorbit_guidance.solution import Arc, Plan
    p = Plan(True, "", "CBC", "set3", ignition_s - 100.0, burn_time_s=burn_s)
    p.arcs = [Arc("coast", 0.0, 100.0), Arc("burn", 100.0, burn_s), Arc("coast", 100.0 + burn_s, 900.0)]
    return p


def test_runners_up_are_the_next_cheapest_at_other_burn_starts():
    from deorbit_guidance.planning.outer_loop import N_RUNNERS_UP, runners_up
    best = _plan_at(1000.0, 100.0)
    plans = [best, _plan_at(1050.0, 100.5),          # the same opportunity (ignition 50 s away)
             _plan_at(2000.0, 103.0), _plan_at(2060.0, 102.0), _plan_at(3000.0, 101.0),
             _plan_at(4000.0, 150.0),                # above RUNNER_UP_RATIO
             _plan_at(5000.0, 104.0), _plan_at(6000.0, 105.0)]
    plans[4].reason = "dropped"                      # `ok` refuses it
    got = runners_up(best, plans, lambda p: p.reason == "")
    assert [(p.t0_s + 100.0, p.burn_time_s) for p in got] == [(2060.0, 102.0), (5000.0, 104.0), (6000.0, 105.0)]
    assert len(got) == N_RUNNERS_UP


def test_j2_plan_falls_back_to_a_runner_up_when_the_best_fails(monkeypatch):
    """circular-17, BC, Set 3: the J2 offset can take the best Keplerian plan's EI onto the
    clamp below the window, where its J2 solve fails (it did on the 2-core AMD machine,
    which flew a CBC that missed). Forced here: the next burn start's J2 plan is flown."""
    import deorbit_guidance.planning.outer_loop as ol
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="BC", gravity="j2")
    r, v = CASES["circular-17"].state(cfg.profile.mu_m3ps2)
    real, tried = ol.j2_aware, []

    def failing_best(t_s, r, v, mass_kg, config, kcfg, kep, budget):
        tried.append(kep.manual_coast_s)
        plan = real(t_s, r, v, mass_kg, config, kcfg, kep, budget)
        if len(tried) == 1:
            plan.converged, plan.reason = False, "J2 offset iteration did not converge"
        return plan

    monkeypatch.setattr(ol, "j2_aware", failing_best)
    plan = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert len(tried) >= 2 and plan.manual_coast_s == tried[-1] != tried[0]
    assert plan.converged and plan.usable, plan.reason or plan.usability.reasons
    assert 1.1 <= plan.ei.range_angle_rad <= 1.4


# --- the achieved EI ------------------------------------------------------------------------------
def test_plant_tracks_the_last_cutoff_and_the_lowest_altitude():
    from sim_node.plant import Plant
    r, v = CASES["circular-5"].state(3.986004418e14)
    plant = Plant(r, v, mass_kg=95254.38, mu_m3ps2=3.986004418e14)
    assert plant.last_cutoff_s is None
    d = -np.asarray(v) / np.linalg.norm(v)
    plant.advance(1.0, True, d, 0.4)              # burn 0.4 s, then coast
    plant.advance(1.0, False)
    assert abs(plant.last_cutoff_s - 0.4) < 1e-12
    assert plant.min_radius_m <= np.linalg.norm(r) + 1e-6


def test_run_report_judges_the_achieved_ei():
    from deorbit_guidance.ei import achieved_usability
    cfg = GuidanceConfig()
    lim = (cfg.profile.r_ref_m, cfg.ei_constraints, cfg.limits.crossrange_tol_m)
    ei = {"time_s": 5000.0, "altitude_m": 120e3, "speed_mps": 7880.0, "fpa_deg": -1.2,
          "range_angle_rad": 1.4005, "crossrange_km": 300.0}
    ok, coast = achieved_usability(ei, 4000.0, 6378e3 + 150e3, *lim)
    assert ok.usable and coast == 1000.0          # 0.5 mrad past the bound: inside the 1 mrad tolerance
    late, _ = achieved_usability(ei, 4800.0, 6378e3 + 150e3, *lim)
    assert not late.usable and "engine off less than 600 s" in late.reasons[0]
    far, _ = achieved_usability(dict(ei, range_angle_rad=1.45), 4000.0, 6528e3, *lim)
    assert not far.usable and "window" in far.reasons[0]


def test_a_free_plan_on_the_edge_of_the_window_is_one_to_hold_inside():
    """On the kink of the targeting functions at a window bound the closed loop chatters
    (circular-11, J2-J4: free at 1.39989 rad, 207.7 s planned, 657 s flown): within
    PIN_MARGIN_RAD of a bound a free plan is held, a pinned one or one well inside is not."""
    from types import SimpleNamespace

    from deorbit_guidance.planning.ei_window import PIN_MARGIN_RAD
    from deorbit_guidance.planning.outer_loop import on_window_edge
    cfg = GuidanceConfig(targets=TargetSpec("set3"))

    def plan(theta, pin=None):
        return SimpleNamespace(converged=True, ei=SimpleNamespace(range_angle_rad=theta),
                               _inner=SimpleNamespace(range_pin_rad=pin))
    assert on_window_edge(plan(1.39989), cfg) == 1.4
    assert on_window_edge(plan(1.1 + 0.5 * PIN_MARGIN_RAD), cfg) == 1.1
    assert on_window_edge(plan(1.4 - 2 * PIN_MARGIN_RAD), cfg) is None
    assert on_window_edge(plan(1.39989, pin=1.399), cfg) is None
    assert on_window_edge(plan(1.40001), cfg) is None             # outside: bound_for's case
    assert on_window_edge(plan(1.39989), replace(cfg, ei_constraints=EI_CONSTRAINTS_OFF)) is None
