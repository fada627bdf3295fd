"""Shuttle-style targeting mode (Tempelman 1973) and the target-line set of the optimal guidance."""
import math

import numpy as np
import pytest

from deorbit_guidance.cases import CASES
from deorbit_guidance.closed_loop import fly
from deorbit_guidance.config import ConfigError, GuidanceConfig
from deorbit_guidance.constants import FT_M, VEHICLES
from deorbit_guidance.guidance import Guidance, make_guidance
from deorbit_guidance.kepler import coast_si as coast
from deorbit_guidance.kepler import time_to_radius
from deorbit_guidance.planning import plan_deorbit
from deorbit_guidance.shooting import ShootingProblem
from deorbit_guidance.shuttle import ShuttleGuidance, ShuttleSettings, shuttle_target
from deorbit_guidance.shuttle.conic import angle_about, line_velocity, time_through_angle
from deorbit_guidance.shuttle.predictor import predict_burn
from deorbit_guidance.shuttle.steering import primer_angle, turning_rate
from deorbit_guidance.shuttle.targeting import find_opportunity, target_burn
from deorbit_guidance.targets import TargetSpec, TerminalConditions
from sim_node.plant import Plant

MU = 3.986004418e14
R = 6378.0e3
R_EI = R + 120.0e3
VEH = VEHICLES["shuttle-oms"]
C1, C2 = 14896.0 * FT_M, -0.6001
Z = np.array([0.0, 0.0, 1.0])


def _circular(h_m):
    r = np.array([R + h_m, 0.0, 0.0])
    return r, np.array([0.0, math.sqrt(MU / (R + h_m)), 0.0])


def _ei_of(r, v):
    """Kepler coast to the descending EI crossing: (r, v, v_r - c1 - c2 v_h)."""
    L = np.linalg.norm(r)
    T = math.sqrt(L ** 3 / MU)
    tof = time_to_radius(r / L, v * T / L, R_EI / L) * T
    re, ve = coast(r, v, tof, MU)
    vr = re @ ve / np.linalg.norm(re)
    return re, ve, vr - C1 - C2 * math.sqrt(ve @ ve - vr * vr)


def test_ltvcon_conic_reaches_the_target_on_the_line():
    r0, v0 = _circular(300e3)
    for deg, dv_ref in ((120.0, 98.25), (150.0, 142.67)):
        th = math.radians(deg)
        rt = R_EI * np.array([math.cos(th), math.sin(th), 0.0])
        vd = line_velocity(r0, rt, C1, C2, MU, Z)
        re, _, res = _ei_of(r0, vd)
        assert abs(math.degrees(angle_about(re, rt, Z))) < 1e-9 and abs(res) < 1e-6
        # baseline Sec. 10.3 gives 97.55 / 141.97 m/s at 400,000 ft; here EI is 120 km
        assert np.linalg.norm(vd - v0) == pytest.approx(dv_ref, abs=0.05)


def test_conic_time_through_angle_matches_propagation():
    r0, v0 = _circular(250e3)
    v0 = 1.01 * v0
    r1, _ = coast(r0, v0, 1234.5, MU)
    assert time_through_angle(r0, v0, angle_about(r0, r1, Z), MU) == pytest.approx(1234.5, abs=1e-6)
    assert time_through_angle(r0, v0, -0.3, MU) < 0


@pytest.mark.parametrize("c2, mei_deg, tb, ratio", [(-0.6, 100.0, 150.0, 0.659), (-0.6, 130.0, 150.0, 0.733),
                                                    (-0.6, 160.0, 250.0, 0.755), (0.0, 130.0, 150.0, 0.695)])
def test_turning_rate_eqs_4_1_to_4_5_match_the_baseline_table(c2, mei_deg, tb, ratio):
    w = 1.156874e-3
    assert turning_rate(c2, math.radians(mei_deg), tb, w) / w == pytest.approx(ratio, abs=1.5e-3)
    assert turning_rate(c2, math.radians(mei_deg), tb, w, "fixed") == 0.0
    # the singular case (steep positive c2) is clamped to [0, 1.5 ω]
    assert 0.0 <= turning_rate(4.72, math.radians(130.0), 150.0, w) <= 1.5 * w


def test_primer_at_ei_is_perpendicular_to_the_target_line():
    a = primer_angle(C2)                       # u = -cos α i_θ + sin α i_r
    u_h, u_r = -math.cos(a), math.sin(a)
    assert abs(u_h * 1.0 + u_r * C2) < 1e-12   # line direction (dv_h, dv_r) = (1, c2)


@pytest.mark.parametrize("h_m, deg", [(340e3, 105.0), (390e3, 200.0)])
def test_predictor_matches_numerical_integration_of_its_steering(h_m, deg):
    r0, v0 = _circular(h_m)
    th = math.radians(deg)
    rt = R_EI * np.array([math.cos(th), math.sin(th), 0.0])
    wf = 0.7 * math.sqrt(MU / (R + h_m) ** 3)
    p = predict_burn(r0, v0, VEH.mass_kg, VEH.thrust_n, VEH.mass_flow_kgps, MU, rt, C1, C2, wf)
    assert p.converged
    plant = Plant(r0, v0, mass_kg=VEH.mass_kg, vehicle=VEH, mu_m3ps2=MU)
    t, dt = 0.0, 0.05
    while t < p.t_go_s - 1e-12:
        h = min(dt, p.t_go_s - t)
        plant.advance(h, True, p.direction(t + 0.5 * h), -1.0)
        t += h
    re, _, res = _ei_of(plant.r_m, plant.v_mps)
    long_burn = p.t_go_s > 300.0
    assert np.linalg.norm(plant.r_m - p.r_bo_m) < (150.0 if long_burn else 5.0)
    assert np.linalg.norm(plant.v_mps - p.v_bo_mps) < (0.1 if long_burn else 0.01)
    assert abs(math.degrees(angle_about(re, rt, Z))) < (0.03 if long_burn else 0.002)
    assert abs(res) < (0.2 if long_burn else 0.02)              # m/s off the line


@pytest.fixture(scope="module")
def case15():
    cfg = GuidanceConfig(mode="shuttle")
    r, v = CASES["circular-15"].state(cfg.profile.mu_m3ps2)
    return cfg, r, v


def test_opportunity_is_over_the_site_projection_with_acceptable_crossrange(case15):
    cfg, r, v = case15
    s = ShuttleSettings()
    opp = find_opportunity(0.0, r, v, cfg, s)
    assert opp.t_land_s >= s.earliest_landing_s
    assert abs(opp.crossrange_m) <= cfg.limits.crossrange_tol_m
    rp, _ = coast(r, v, opp.t_pls_s, cfg.profile.mu_m3ps2)
    proj = opp.site_unit - (opp.site_unit @ opp.i_h) * opp.i_h
    # one conic correction on later revolutions (Tempelman): the site moves meanwhile
    assert abs(math.degrees(angle_about(rp, proj, opp.i_h))) < (0.05 if opp.revolutions == 0 else 2.0)
    # a tight tolerance moves to a later revolution (or widens d_ACR), never accepts more
    tight = find_opportunity(0.0, r, v, GuidanceConfig(mode="shuttle", limits=type(cfg.limits)(
        crossrange_tol_m=100e3)), s)
    assert abs(tight.crossrange_m) <= tight.d_acr_m and tight.t_pls_s != opp.t_pls_s


def test_alpha_mid_iteration_converges_from_far_ignition_guesses(case15):
    cfg, r, v = case15
    s = ShuttleSettings()
    opp = find_opportunity(0.0, r, v, cfg, s)
    base = target_burn(0.0, r, v, cfg.vehicle.mass_kg, cfg, s, opp)
    assert base.converged and abs(base.alpha_mid_deg) < s.eps_fine_deg
    for dt in (-400.0, 300.0):
        res = target_burn(0.0, r, v, cfg.vehicle.mass_kg, cfg, s, opp, t_d_guess=base.t_ig_s + dt)
        assert res.converged, res.reason
        assert abs(res.history[0][1]) > 10.0 and abs(res.alpha_mid_deg) < s.eps_fine_deg
        assert {h[2] for h in res.history} == {1, 2}                 # both ITER phases ran
        assert abs(res.t_ig_s - base.t_ig_s) < 0.2 and res.iterations <= 10
    # EI on the line, θ_E from the site projection at the landing time
    p = base.prediction
    assert abs(math.degrees(math.asin(p.r_ei_m @ p.v_ei_mps / (np.linalg.norm(p.r_ei_m) * np.linalg.norm(p.v_ei_mps))))
               - cfg.targets.line_fpa_deg(np.linalg.norm(p.v_ei_mps))) < 1e-6
    assert base.t_land_s == pytest.approx(base.t_ei_s + s.entry_time_s, abs=0.5)
    # phase 2 makes the geometry consistent: EI θ_E up-track of the site projection at t_land
    site = base.site_unit - (base.site_unit @ p.i_h) * p.i_h
    assert math.degrees(angle_about(p.r_ei_m, site, p.i_h)) == pytest.approx(
        math.degrees(cfg.targets.range_angle_rad), abs=1e-3)
    fixed = target_burn(0.0, r, v, cfg.vehicle.mass_kg, cfg, ShuttleSettings(turning="fixed"), opp)
    assert fixed.converged and fixed.omega_f == 0.0 and fixed.burn_time_s >= base.burn_time_s - 0.01


def test_line_set_solved_by_the_optimal_shooting_lands_on_the_line_primer_perpendicular():
    cfg = GuidanceConfig(targets=TargetSpec("line"))
    r, v = CASES["circular-15"].state(cfg.profile.mu_m3ps2)
    plan = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert plan.converged, plan.reason
    ei = plan.ei
    assert abs(ei["altitude_m"] - 120e3) < 1e-3
    assert abs(ei["fpa_deg"] - cfg.targets.line_fpa_deg(ei["speed_mps"])) < 1e-6
    # transversality of the line set = Tempelman (4.3): p_V at EI ⟂ to the line in (v_h, v_r)
    inner = plan._inner
    term = TerminalConditions(cfg.targets, inner.scales.velocity_mps, None, inner.scales.length_m)
    _, ends, _ = ShootingProblem(inner.r0, inner.v0, inner.m0, inner.eng, inner.seq, term,
                                 inner.n_seg).arcs(inner.z)
    f = ends[-1]
    rr, vv, pv = (np.real(x) for x in (f.r, f.v, f.pv))
    i_r = rr / np.linalg.norm(rr)
    i_t = np.cross(np.cross(rr, vv) / np.linalg.norm(np.cross(rr, vv)), i_r)
    assert abs((pv @ i_t) * 1.0 + (pv @ i_r) * C2) < 1e-6 * np.linalg.norm(pv)
    # and the Shuttle-style burn (α_MID = 0) is within 0.5% of the optimum on the same line
    sh = shuttle_target(0.0, r, v, cfg.vehicle.mass_kg, GuidanceConfig(mode="shuttle"))
    assert plan.burn_time_s <= sh.burn_time_s + 0.05
    assert sh.burn_time_s < 1.005 * plan.burn_time_s


@pytest.mark.parametrize("case", ["circular-1", "circular-12", "circular-20"])
def test_closed_loop_shuttle_mode_reaches_ei_on_the_target_line(case):
    cfg = GuidanceConfig(mode="shuttle")
    r, v = CASES[case].state(cfg.profile.mu_m3ps2)
    g = make_guidance(cfg)
    assert isinstance(g, ShuttleGuidance)
    phases = []
    rep = fly(cfg, r, v, progress=lambda t, out: phases.append(int(out.phase)))
    assert rep["reached"]
    assert abs(rep["altitude_m"] - 120e3) < 1e-3
    err = rep["fpa_deg"] - cfg.targets.line_fpa_deg(rep["speed_mps"])
    assert abs(err) < 0.05
    assert abs(err) < 1e-3                 # in practice far inside the requirement
    g = ShuttleGuidance(cfg)
    g.update(0.0, r, v, cfg.vehicle.mass_kg)
    assert g.first_plan.converged and g.target_point is not None
    assert abs(rep["burn_time_s"] - g.first_plan.burn_time_s) < 0.005 * g.first_plan.burn_time_s
    assert 2 in phases and 3 in phases and phases[-1] == 4          # COAST, BURN, FINAL_COAST


def test_closed_loop_shuttle_mode_with_j2_offset_targeting():
    """J2 plant: guidance gravity 'j2' flies the burnout -> EI coast with J2 (offset targeting)."""
    cfg = GuidanceConfig(mode="shuttle", gravity="j2")
    r, v = CASES["circular-12"].state(cfg.profile.mu_m3ps2)
    rep = fly(cfg, r, v, plant_gravity="j2")
    assert rep["reached"]
    assert abs(rep["fpa_deg"] - cfg.targets.line_fpa_deg(rep["speed_mps"])) < 0.005


def test_mode_and_line_configuration():
    assert isinstance(make_guidance(GuidanceConfig()), Guidance)
    with pytest.raises(ConfigError, match="mode"):
        GuidanceConfig(mode="upfg")
    cfg = GuidanceConfig.from_params({"guidance.mode": "shuttle", "targets.line_c1_mps": 4400.0,
                                      "targets.line_c2": -0.58})
    assert cfg.mode == "shuttle" and cfg.targets.line_c1_mps == 4400.0 and cfg.targets.line_c2 == -0.58
    assert GuidanceConfig.from_params(cfg.to_params()) == cfg
    with pytest.raises(ConfigError, match="mode"):
        GuidanceConfig.from_params({"guidance.mode": "nope"})
    with pytest.raises(ConfigError, match="target line"):
        GuidanceConfig.from_params({"targets.set": "line", "targets.line_c1_mps": 0.0, "targets.line_c2": 0.0})
    with pytest.raises(ConfigError, match="target line"):
        GuidanceConfig.from_params({"targets.line_c2": float("nan")})
    with pytest.raises(ConfigError, match="turning"):
        ShuttleSettings(turning="spin")


def test_solve_cli_shuttle_mode_json(capsys):
    from deorbit_guidance.cli import main
    assert main(["solve", "--case", "circular-15", "--mode", "shuttle", "--json"]) == 0
    import json
    out = json.loads(capsys.readouterr().out)
    assert out["converged"] and out["targets"] == "line" and [a["kind"] for a in out["arcs"]] == ["coast", "burn", "coast"]
    assert abs(out["shuttle"]["alpha_mid_deg"]) < 0.005
    assert abs(out["ei"]["fpa_deg"] - GuidanceConfig().targets.line_fpa_deg(out["ei"]["speed_mps"])) < 1e-6
