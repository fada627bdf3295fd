"""Plant verification: closed-form Kepler return, conservation laws, burns, switch split,
propellant cut-off, EI event location against an independent tight solve_ivp reference,
and input validation."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from deorbit_guidance.cases import CASES
from deorbit_guidance.constants import EI_ALTITUDE_M, MU_WGS84_M3PS2, R_REF_M, VEHICLES
from sim_node.gravity import acceleration, potential
from sim_node.plant import Plant

MU = MU_WGS84_M3PS2
OMS = VEHICLES["shuttle-oms"]
R_EI = R_REF_M + EI_ALTITUDE_M
INTEGRATORS = ["fixed", "solve_ivp"]


def _energy(model, r, v):
    return 0.5 * float(v @ v) + potential(model, r, MU)


def _period(r, v):
    a = 1.0 / (2.0 / np.linalg.norm(r) - float(v @ v) / MU)
    return 2.0 * math.pi * math.sqrt(a ** 3 / MU)


def _advance_in_steps(plant, total_s, step_s=1.0, **kw):
    n = int(total_s // step_s)
    for _ in range(n):
        res = plant.advance(step_s, **kw)
    rest = total_s - n * step_s
    if rest > 0:
        res = plant.advance(rest, **kw)
    return res


def _descending_state(height_above_ei_m=5.0e3, fpa_deg=-2.0, speed_mps=7800.0):
    """A state just above EI with negative flight-path angle (in the x-y plane, tilted)."""
    r = np.array([R_EI + height_above_ei_m, 0.0, 0.0])
    g = math.radians(fpa_deg)
    v = speed_mps * np.array([math.sin(g), math.cos(g) * 0.8, math.cos(g) * 0.6])
    return r, v


# --- (b) coast ---------------------------------------------------------------------------
@pytest.mark.parametrize("integrator,pos_tol_m", [("fixed", 1e-5), ("solve_ivp", 1e-2)])
@pytest.mark.parametrize("case", ["circular-15", "elliptic-10"])
def test_kepler_orbit_closes_after_one_period(case, integrator, pos_tol_m):
    r0, v0 = CASES[case].state(MU)
    period = _period(r0, v0)
    p = Plant(r0, v0, gravity_model="kepler", integrator=integrator)
    res = p.advance(period, False)
    s = res.state
    assert not res.ei_reached and s.t_s == pytest.approx(period, abs=1e-9)
    assert np.linalg.norm(s.r_m - r0) < pos_tol_m
    assert np.linalg.norm(s.v_mps - v0) < pos_tol_m * 1e-3
    e0, e1 = _energy("kepler", r0, v0), _energy("kepler", s.r_m, s.v_mps)
    assert abs(e1 - e0) <= 1e-10 * abs(e0)
    h0, h1 = np.cross(r0, v0), np.cross(s.r_m, s.v_mps)
    assert np.linalg.norm(h1 - h0) <= 1e-10 * np.linalg.norm(h0)


def test_kepler_orbit_in_one_second_steps_closes():
    """The sim-node use: ~5500 calls of advance(1.0); round-off must not accumulate."""
    r0, v0 = CASES["elliptic-10"].state(MU)
    period = _period(r0, v0)
    p = Plant(r0, v0, gravity_model="kepler")
    s = _advance_in_steps(p, period, engine_on=False).state
    assert s.t_s == pytest.approx(period, abs=1e-6)
    assert np.linalg.norm(s.r_m - r0) < 1e-4
    assert np.linalg.norm(s.v_mps - v0) < 1e-7
    e0, e1 = _energy("kepler", r0, v0), _energy("kepler", s.r_m, s.v_mps)
    assert abs(e1 - e0) <= 1e-10 * abs(e0)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("model", ["j2", "j2j3j4"])
def test_zonal_coast_conserves_energy_and_hz(model, integrator):
    """Zonal fields are axisymmetric and static in ECI: E (with zonal potential) and h_z hold."""
    r0, v0 = CASES["elliptic-10"].state(MU)
    p = Plant(r0, v0, gravity_model=model, integrator=integrator)
    s = p.advance(1.5 * _period(r0, v0), False).state
    e0, e1 = _energy(model, r0, v0), _energy(model, s.r_m, s.v_mps)
    assert abs(e1 - e0) <= 1e-10 * abs(e0)
    hz0, hz1 = np.cross(r0, v0)[2], np.cross(s.r_m, s.v_mps)[2]
    assert abs(hz1 - hz0) <= 1e-10 * np.linalg.norm(np.cross(r0, v0))
    # and the perturbation is really on: the orbit does not close as in the Kepler case
    assert np.linalg.norm(np.cross(s.r_m, s.v_mps) - np.cross(r0, v0)) > 1e-6 * abs(hz0)


def test_integrators_agree_on_j2_burn_and_coast():
    r0, v0 = CASES["circular-15"].state(MU)
    d = -v0 / np.linalg.norm(v0)
    out = []
    for integ in INTEGRATORS:
        p = Plant(r0, v0, gravity_model="j2j3j4", integrator=integ)
        p.advance(120.0, True, d)
        out.append(p.advance(1000.0, False).state)
    assert np.linalg.norm(out[0].r_m - out[1].r_m) < 1e-3
    assert np.linalg.norm(out[0].v_mps - out[1].v_mps) < 1e-6
    assert out[0].mass_kg == out[1].mass_kg


# --- (c) burns -----------------------------------------------------------------------------
@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_burn_mass_and_speed(integrator):
    r0, v0 = CASES["circular-15"].state(MU)
    d = -v0 / np.linalg.norm(v0)
    p = Plant(r0, v0, integrator=integrator)
    dt = 10.0
    res = p.advance(dt, True, d)
    m1 = OMS.mass_kg - OMS.mass_flow_kgps * dt
    assert res.state.mass_kg == pytest.approx(m1, rel=1e-15)
    assert res.burn_time_s == dt and p.total_burn_time_s == dt
    assert p.propellant_used_kg == pytest.approx(OMS.mass_flow_kgps * dt, rel=1e-12)
    # thrust impulse per unit mass: T/mdot ln(m0/m1) ~ T/m dt; gravity is ~perpendicular
    dv_thrust = OMS.thrust_n / OMS.mass_flow_kgps * math.log(OMS.mass_kg / m1)
    assert dv_thrust == pytest.approx(OMS.thrust_n / OMS.mass_kg * dt, rel=1e-3)
    dspeed = np.linalg.norm(v0) - np.linalg.norm(res.state.v_mps)
    # residual (measured 9e-5 relative) is gravity's along-track pull once the burn
    # tilts the flight-path angle
    assert dspeed == pytest.approx(dv_thrust, rel=3e-4)


def test_burn_energy_change_equals_thrust_work():
    """Kepler: E1 - E0 = int (T/m) d.v dt (trapezoid over 0.1-s plant steps)."""
    r0, v0 = CASES["circular-15"].state(MU)
    d = np.array([0.3, -0.5, 0.2])
    d /= np.linalg.norm(d)
    p = Plant(r0, v0)
    work, h = 0.0, 0.1
    f_prev = OMS.thrust_n / p.mass_kg * float(d @ p.v_mps)
    for _ in range(300):
        p.advance(h, True, d)
        f = OMS.thrust_n / p.mass_kg * float(d @ p.v_mps)
        work += 0.5 * h * (f_prev + f)
        f_prev = f
    de = _energy("kepler", p.r_m, p.v_mps) - _energy("kepler", r0, v0)
    assert de == pytest.approx(work, rel=1e-5)


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("engine_on", [True, False])
def test_switch_within_step_matches_two_calls(engine_on, integrator):
    r0, v0 = CASES["elliptic-10"].state(MU)
    d = np.array([0.0, 0.6, -0.8])
    a = Plant(r0, v0, gravity_model="j2", integrator=integrator)
    b = Plant(r0, v0, gravity_model="j2", integrator=integrator)
    ra = a.advance(30.0, engine_on, d, switch_after_s=12.3)
    b.advance(12.3, engine_on, d)
    rb = b.advance(30.0 - 12.3, not engine_on, d)
    assert ra.state.t_s == pytest.approx(rb.state.t_s, abs=1e-12)
    np.testing.assert_allclose(ra.state.r_m, rb.state.r_m, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ra.state.v_mps, rb.state.v_mps, rtol=0, atol=1e-9)
    assert ra.state.mass_kg == pytest.approx(rb.state.mass_kg, rel=1e-15)
    assert ra.burn_time_s == pytest.approx(12.3 if engine_on else 30.0 - 12.3, abs=1e-12)
    assert a.total_burn_time_s == pytest.approx(b.total_burn_time_s, abs=1e-12)


def test_switch_outside_step_is_ignored_and_zero_toggles_whole_step():
    r0, v0 = CASES["circular-15"].state(MU)
    d = -v0 / np.linalg.norm(v0)
    ref_on = Plant(r0, v0).advance(5.0, True, d).state
    ref_off = Plant(r0, v0).advance(5.0, False).state
    for sw in (5.0, 7.0, -1.0):
        s = Plant(r0, v0).advance(5.0, True, d, switch_after_s=sw).state
        np.testing.assert_array_equal(s.r_m, ref_on.r_m)
    s = Plant(r0, v0).advance(5.0, False, d, switch_after_s=0.0).state
    np.testing.assert_array_equal(s.v_mps, ref_on.v_mps)
    s = Plant(r0, v0).advance(5.0, True, d, switch_after_s=0.0).state
    np.testing.assert_array_equal(s.v_mps, ref_off.v_mps)
    assert s.mass_kg == OMS.mass_kg


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_propellant_runs_out_exactly(integrator):
    r0, v0 = CASES["circular-15"].state(MU)
    d = -v0 / np.linalg.norm(v0)
    t_left = 3.3
    m0 = OMS.dry_mass_kg + OMS.mass_flow_kgps * t_left
    a = Plant(r0, v0, mass_kg=m0, integrator=integrator)
    res = a.advance(10.0, True, d)
    assert res.propellant_depleted and a.propellant_depleted
    assert res.state.mass_kg == OMS.dry_mass_kg
    assert res.burn_time_s == pytest.approx(t_left, rel=1e-12)
    assert a.depletion_time_s == pytest.approx(t_left, rel=1e-12)
    assert a.propellant_used_kg == pytest.approx(OMS.mass_flow_kgps * t_left, rel=1e-12)
    b = Plant(r0, v0, mass_kg=m0, integrator=integrator)
    b.advance(t_left, True, d)
    rb = b.advance(10.0 - t_left, False)
    np.testing.assert_allclose(res.state.r_m, rb.state.r_m, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.state.v_mps, rb.state.v_mps, rtol=0, atol=1e-9)
    # further burn commands do nothing
    c = Plant(res.state.r_m, res.state.v_mps, mass_kg=OMS.dry_mass_kg)
    r_after = a.advance(5.0, True, d)
    r_coast = c.advance(5.0, False)
    assert r_after.burn_time_s == 0.0 and a.total_burn_time_s == pytest.approx(t_left)
    np.testing.assert_allclose(r_after.state.r_m, r_coast.state.r_m, rtol=0, atol=1e-9)


# --- (d) EI event ----------------------------------------------------------------------------
def _reference_ei(r0, v0, burn_dir=None, mass_kg=OMS.mass_kg):
    """Independent reference: solve_ivp DOP853 at rtol 1e-13 with a terminal EI event."""
    def rhs(t, y):
        a = acceleration("j2", y[:3], MU)
        if burn_dir is not None:
            a = a + OMS.thrust_n / (mass_kg - OMS.mass_flow_kgps * t) * burn_dir
        return np.concatenate([y[3:], a])

    def ev(t, y):
        return np.linalg.norm(y[:3]) - R_EI
    ev.terminal, ev.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 500.0), np.concatenate([r0, v0]), method="DOP853",
                    rtol=1e-13, atol=1e-9, events=ev)
    assert sol.status == 1
    return sol.t_events[0][0], sol.y_events[0][0]


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("step_s", [1.0, 7.0, 100.0])
def test_ei_crossing_is_located(step_s, integrator):
    r0, v0 = _descending_state()
    t_ref, y_ref = _reference_ei(r0, v0)
    p = Plant(r0, v0, t_s=0.0, gravity_model="j2", integrator=integrator)
    for _ in range(1000):
        res = p.advance(step_s, False)
        if res.ei_reached:
            break
    assert res.ei_reached and p.done
    ei = p.ei_state
    assert abs(np.linalg.norm(ei.r_m) - R_EI) < 1e-3
    assert ei.t_s == pytest.approx(t_ref, abs=1e-5)    # ~2 mm along the radial rate
    np.testing.assert_allclose(ei.r_m, y_ref[:3], rtol=0, atol=1e-2)
    np.testing.assert_allclose(ei.v_mps, y_ref[3:], rtol=0, atol=1e-5)
    assert res.state.t_s == ei.t_s and res.state.mass_kg == ei.mass_kg
    np.testing.assert_array_equal(res.state.r_m, ei.r_m)
    # stopped plant: further steps are no-ops
    again = p.advance(1.0, False)
    assert again.ei_reached and again.state.t_s == ei.t_s


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_ei_during_burn_records_mass(integrator):
    r0, v0 = _descending_state(height_above_ei_m=2.0e3)
    d = -v0 / np.linalg.norm(v0)
    t_ref, y_ref = _reference_ei(r0, v0, burn_dir=d)
    p = Plant(r0, v0, gravity_model="j2", integrator=integrator)
    res = p.advance(60.0, True, d)
    assert res.ei_reached
    assert abs(np.linalg.norm(res.state.r_m) - R_EI) < 1e-3
    assert res.state.t_s == pytest.approx(t_ref, abs=1e-5)
    np.testing.assert_allclose(res.state.v_mps, y_ref[3:], rtol=0, atol=1e-5)
    assert res.burn_time_s == pytest.approx(res.state.t_s, abs=1e-12)
    assert res.state.mass_kg == pytest.approx(OMS.mass_kg - OMS.mass_flow_kgps * t_ref, abs=1e-6)


def test_ascending_through_ei_is_not_an_event():
    r0, v0 = _descending_state(height_above_ei_m=-1.0e3, fpa_deg=+2.0)
    res = Plant(r0, v0).advance(10.0, False)
    assert not res.ei_reached and np.linalg.norm(res.state.r_m) > R_EI


def test_orbit_above_ei_never_triggers():
    r0, v0 = CASES["circular-1"].state(MU)
    p = Plant(r0, v0, gravity_model="j2j3j4")
    assert not p.advance(_period(r0, v0), False).ei_reached and not p.done


# --- (e) validation ----------------------------------------------------------------------------
@pytest.fixture
def plant():
    r0, v0 = CASES["circular-15"].state(MU)
    return Plant(r0, v0)


D_OK = np.array([1.0, 0.0, 0.0])


@pytest.mark.parametrize("kw,msg", [
    (dict(dt_s=float("nan"), engine_on=False), "dt_s must be finite"),
    (dict(dt_s=float("inf"), engine_on=False), "dt_s must be finite"),
    (dict(dt_s=-1.0, engine_on=False), "dt_s must be >= 0"),
    (dict(dt_s="x", engine_on=False), "dt_s must be a float"),
    (dict(dt_s=1.0, engine_on=True), "direction is required"),
    (dict(dt_s=1.0, engine_on=False, switch_after_s=0.5), "direction is required"),
    (dict(dt_s=1.0, engine_on=True, direction=[np.nan, 0, 0]), "direction must be finite"),
    (dict(dt_s=1.0, engine_on=True, direction=[np.inf, 0, 0]), "direction must be finite"),
    (dict(dt_s=1.0, engine_on=True, direction=[1.0, 0.0]), "direction must be a 3-vector"),
    (dict(dt_s=1.0, engine_on=True, direction=[1.0 + 2e-6, 0, 0]), "direction must be a unit"),
    (dict(dt_s=1.0, engine_on=True, direction=[0.5, 0, 0]), r"\|d\| = 0.5"),
    (dict(dt_s=1.0, engine_on=True, direction=D_OK, switch_after_s=float("nan")),
     "switch_after_s must be finite"),
])
def test_bad_advance_inputs_raise(plant, kw, msg):
    before = plant.state
    with pytest.raises(ValueError, match=msg):
        plant.advance(**kw)
    assert plant.state.t_s == before.t_s and plant.mass_kg == before.mass_kg


def test_nearly_unit_direction_is_accepted(plant):
    plant.advance(1.0, True, [1.0 + 5e-7, 0.0, 0.0])
    assert plant.total_burn_time_s == 1.0


def test_zero_dt_is_a_no_op(plant):
    s0 = plant.state
    res = plant.advance(0.0, True, D_OK)
    np.testing.assert_array_equal(res.state.r_m, s0.r_m)
    assert res.state.mass_kg == s0.mass_kg and res.burn_time_s == 0.0


@pytest.mark.parametrize("kw,msg", [
    (dict(r_m=[np.nan, 7e6, 0.0]), "r_m must be finite"),
    (dict(v_mps=[0.0, np.inf, 0.0]), "v_mps must be finite"),
    (dict(r_m=[7e6, 0.0]), "r_m must be a 3-vector"),
    (dict(gravity_model="egm2008"), "unknown gravity model"),
    (dict(integrator="rk4"), "unknown integrator"),
    (dict(mass_kg=OMS.dry_mass_kg - 1.0), "below the dry mass"),
    (dict(mass_kg=float("nan")), "mass_kg must be finite"),
    (dict(vehicle=dataclasses.replace(OMS, dry_mass_kg=0.0)), "dry_mass_kg must be > 0"),
    (dict(mu_m3ps2=-1.0), "mu_m3ps2 must be > 0"),
    (dict(max_step_s=0.0), "max_step_s must be > 0"),
])
def test_bad_constructor_inputs_raise(kw, msg):
    args = dict(r_m=[7e6, 0.0, 0.0], v_mps=[0.0, 7.5e3, 0.0])
    args.update(kw)
    with pytest.raises(ValueError, match=msg):
        Plant(args.pop("r_m"), args.pop("v_mps"), **args)
