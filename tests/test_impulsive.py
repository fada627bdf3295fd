"""Impulsive deorbit baselines: Robertson (Table 4.2), transfer apogee (Table 4.3), Stern's
optimal impulsive point on elliptic orbits (free / fixed / related EI speed), CLI."""
import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from deorbit_guidance import cli
from deorbit_guidance.baselines import (
    EIRelation,
    circular_impulse,
    circular_impulse_thesis_model,
    optimal_impulse_elliptic,
    optimal_impulse_for_case,
    stern_quartic_min_dv,
    transfer_apogee_altitude_m,
    transfer_orbit,
)
from deorbit_guidance.baselines.thesis_tables import TABLE_4_2, TABLE_4_3, THESIS_MODEL_EI_ALTITUDE_OFFSET_M
from deorbit_guidance.cases import CASES, elements_to_state
from deorbit_guidance.constants import MU_THESIS_M3PS2, MU_WGS84_M3PS2, R_REF_M

MU = MU_WGS84_M3PS2
R_EI = R_REF_M + 120e3
DATA = Path(__file__).resolve().parent / "data"      # vendored thesis tables (tests/data/README.md)
HE_THESIS = 120e3 + THESIS_MODEL_EI_ALTITUDE_OFFSET_M


# ------------------------------------------------------------------------- helpers

def _read_csv(name):
    rows = []
    with open(DATA / name, encoding="utf-8") as fh:
        for row in csv.reader(line for line in fh if not line.startswith("#")):
            rows.append(row)
    return rows[1:]


def _propagate_to_ei(r_vec, v_vec, r_target=R_EI, mu=MU, t_max=3.0e4):
    """DOP853 inverse-square to the first descending crossing of r_target: (t, speed, fpa deg)."""
    def rhs(t, y):
        r = y[:3]
        return np.concatenate([y[3:], -mu * r / np.linalg.norm(r) ** 3])

    def hit(t, y):
        return np.linalg.norm(y[:3]) - r_target
    hit.terminal, hit.direction = True, -1
    sol = solve_ivp(rhs, (0.0, t_max), np.concatenate([r_vec, v_vec]), method="DOP853",
                    rtol=1e-12, atol=1e-6, events=hit)
    assert sol.t_events[0].size == 1, "EI radius not reached"
    y = sol.y_events[0][0]
    r, v = y[:3], y[3:]
    fpa = math.degrees(math.asin(np.dot(r, v) / (np.linalg.norm(r) * np.linalg.norm(v))))
    return float(sol.t_events[0][0]), float(np.linalg.norm(v)), fpa


def _inplane_state(r1, radial, along):
    return np.array([r1, 0.0, 0.0]), np.array([radial, along, 0.0])


def _brute_fixed(case, nu_deg, v_ei, fpa_ei_deg, mu=MU):
    """Independent 3-D evaluation of the impulse at ν onto the transfer orbit through EI with
    (v_ei, fpa_ei_deg); both may be arrays (broadcast).  inf where unreachable."""
    r, v = elements_to_state(R_REF_M + case.perigee_altitude_m, case.eccentricity, case.inclination_deg,
                             case.raan_deg, case.arg_perigee_deg, nu_deg, mu)
    rn = np.linalg.norm(r)
    ur = r / rn
    hv = np.cross(r, v)
    ut = np.cross(hv / np.linalg.norm(hv), ur)
    v_ei = np.asarray(v_ei, float)[..., None]
    vt = R_EI * v_ei * np.cos(np.radians(np.asarray(fpa_ei_deg, float)))[..., None] / rn   # momentum
    v1sq = v_ei ** 2 + 2 * mu * (1 / rn - 1 / R_EI)                                      # energy
    vr2 = v1sq - vt * vt
    vr = np.sqrt(np.maximum(vr2, 0.0))
    best = np.minimum(np.linalg.norm(vr * ur + vt * ut - v, axis=-1),
                      np.linalg.norm(-vr * ur + vt * ut - v, axis=-1))
    best = np.where(vr2[..., 0] < 0, np.inf, best)
    return float(best) if best.ndim == 0 else best


# ------------------------------------------------------------------------- reference data

def test_embedded_tables_match_reference_csv():
    rows = _read_csv("baldwin_table_4_2.csv")
    assert len(rows) == len(TABLE_4_2)
    for got, row in zip(TABLE_4_2, rows, strict=True):
        assert got == pytest.approx(tuple(float(x) for x in row))
    rows = _read_csv("baldwin_table_4_3.csv")
    assert len(rows) == len(TABLE_4_3)
    for (g, v, a, _), row in zip(TABLE_4_3, rows, strict=True):
        assert (g, v, a) == pytest.approx(tuple(float(x) for x in row))
    # Table 2.1 repeats the first 7 rows of Table 4.2 with radii in the first column
    for row, t42 in zip(_read_csv("baldwin_table_2_1.csv"), TABLE_4_2, strict=False):
        assert float(row[0]) - 6378 == t42[0] and float(row[1]) == t42[1]


# ------------------------------------------------------------------------- Table 4.3

@pytest.mark.parametrize("fpa, speed, printed, digest", [(-0.805, 7884.66, 338, 336.8),
                                                         (-1.0, 7879.5, 340, 339.7),
                                                         (-1.6, 7863.87, 364, 363.7)])
def test_table_4_3_apogee(fpa, speed, printed, digest):
    ha = transfer_apogee_altitude_m(speed, fpa) / 1e3
    assert ha == pytest.approx(printed, abs=2.0)
    assert ha == pytest.approx(digest, abs=0.05)


def test_transfer_orbit_is_consistent():
    T = transfer_orbit(7879.5, -1.0)
    assert T.e < 1
    # the orbit passes r_EI with the EI speed (vis-viva) and momentum
    assert math.sqrt(MU * (2 / R_EI - 1 / T.a_m)) == pytest.approx(7879.5, rel=1e-13)
    assert T.apogee_radius_m == pytest.approx(T.a_m * (1 + T.e))      # erratum 4.5
    assert T.perigee_radius_m < R_EI < T.apogee_radius_m
    assert math.isinf(transfer_apogee_altitude_m(11500.0, -1.0))     # above escape speed


# ------------------------------------------------------------------------- Table 4.2

VALID_ROWS = [r for r in TABLE_4_2 if r[0] <= 330]


@pytest.mark.parametrize("h_km, dv_kmps, delta_deg, _t", VALID_ROWS)
def test_table_4_2_dv_within_1mps(h_km, dv_kmps, delta_deg, _t):
    res = circular_impulse(h_km * 1e3, 7879.5, -1.0)
    assert res.exists
    assert res.delta_v_mps == pytest.approx(dv_kmps * 1e3, abs=1.0)
    assert res.delta_deg == pytest.approx(delta_deg, abs=0.6)
    assert res.post_burn_fpa_deg < 0           # descending branch, like the thesis' δ < 0


def test_table_2_1_dv_within_1mps():
    for h_km, dv_kmps, _d, _t in TABLE_4_2[:7]:
        assert circular_impulse(h_km * 1e3, 7879.5, -1.0).delta_v_mps == pytest.approx(dv_kmps * 1e3, abs=1.0)


@pytest.mark.parametrize("mu", [MU_WGS84_M3PS2, MU_THESIS_M3PS2])
def test_340km_row_has_no_solution_with_project_radii(mu):
    """With R_ref = 6378 km for orbit and EI radius the apogee is below 340 km for either μ."""
    ha = transfer_apogee_altitude_m(7879.5, -1.0, mu=mu)
    assert 339.6e3 < ha < 339.7e3
    res = circular_impulse(340e3, 7879.5, -1.0, mu=mu)
    assert not res.exists and "apogee" in res.reason
    assert math.isnan(res.delta_v_mps) and math.isnan(res.time_to_ei_s)


def test_340km_row_exists_with_the_thesis_ei_radius():
    """The printed 340 km row is a (grazing) solution if r_EI = 6378.137 + 120 km."""
    assert transfer_apogee_altitude_m(7879.5, -1.0, HE_THESIS) / 1e3 == pytest.approx(340.02, abs=0.01)
    res = circular_impulse(340e3, 7879.5, -1.0, ei_altitude_m=HE_THESIS)
    assert res.exists
    assert res.delta_v_mps == pytest.approx(82.4, abs=0.1)
    assert res.delta_deg == pytest.approx(-2.357, abs=0.3)


@pytest.mark.parametrize("h_km", [340, 350, 360, 370, 380, 390, 400, 1000])
def test_no_solution_above_the_apogee(h_km):
    res = circular_impulse(h_km * 1e3, 7879.5, -1.0)
    assert not res.exists
    assert all(math.isnan(x) for x in (res.delta_v_mps, res.delta_deg, res.post_burn_fpa_deg, res.time_to_ei_s))
    assert res.transfer_apogee_altitude_m == pytest.approx(339.657e3, abs=1.0)


def test_solution_is_continuous_up_to_the_apogee_limit():
    T = transfer_orbit(7879.5, -1.0)
    h = T.apogee_altitude_m - 0.01
    res = circular_impulse(h, 7879.5, -1.0)
    assert res.exists
    v_apo = T.h_m2ps / T.apogee_radius_m
    # at the grazing point the impulse is a pure retro burn V0 - V_apogee
    assert res.delta_v_mps == pytest.approx(math.sqrt(MU / T.apogee_radius_m) - v_apo, abs=0.05)
    assert abs(res.post_burn_fpa_deg) < 0.01


def test_thesis_model_reproduces_table_4_2():
    """EI radius 6378.137+120 km, acos clipped to 1, E = principal atan: every printed value."""
    for h_km, dv_kmps, delta_deg, t_s in TABLE_4_2:
        m = circular_impulse_thesis_model(h_km * 1e3, 7879.5, -1.0, ei_altitude_m=HE_THESIS)
        assert m["delta_v_mps"] == pytest.approx(dv_kmps * 1e3, abs=0.15), h_km
        assert m["delta_deg"] == pytest.approx(delta_deg, abs=0.3 if h_km == 340 else 0.03), h_km
        assert m["time_to_ei_s"] == pytest.approx(t_s, abs=5.0), h_km
        assert m["clipped"] == (h_km >= 350)


def test_time_of_flight_descending_branch_and_thesis_offset():
    assert circular_impulse(200e3).time_to_ei_s == pytest.approx(511.0, abs=1.0)
    assert circular_impulse(210e3).time_to_ei_s == pytest.approx(572.0, abs=1.0)
    half_period = math.pi * math.sqrt(transfer_orbit(7879.5, -1.0).a_m ** 3 / MU)
    for h_km, _dv, _d, t_s in VALID_ROWS[1:]:
        off = t_s - circular_impulse(h_km * 1e3).time_to_ei_s
        assert half_period < off < half_period + 60.0, h_km      # π + 2e in mean anomaly
    times = [circular_impulse(r[0] * 1e3).time_to_ei_s for r in VALID_ROWS]
    assert all(b > a for a, b in zip(times, times[1:], strict=False))


@pytest.mark.parametrize("h_km, speed, fpa", [(200, 7879.5, -1.0), (260, 7879.5, -1.0), (330, 7879.5, -1.0),
                                              (339.6, 7879.5, -1.0), (300, 7863.87, -1.6),
                                              (250, 7884.66, -0.805), (700, 7950.0, -3.0)])
def test_circular_impulse_checked_by_dop853(h_km, speed, fpa):
    res = circular_impulse(h_km * 1e3, speed, fpa)
    assert res.exists
    r1 = R_REF_M + h_km * 1e3
    # the impulse applied to the circular velocity gives the post-burn state
    r, v = _inplane_state(r1, res.impulse_radial_mps, math.sqrt(MU / r1) + res.impulse_along_mps)
    assert np.linalg.norm(v) == pytest.approx(res.post_burn_speed_mps, rel=1e-12)
    t, s, g = _propagate_to_ei(r, v)
    assert s == pytest.approx(speed, abs=1e-4)
    assert g == pytest.approx(fpa, abs=1e-7)
    assert t == pytest.approx(res.time_to_ei_s, abs=1e-3)


# ------------------------------------------------------------------------- elliptic optimum

ELLIPTIC_1_5 = [CASES[f"elliptic-{k}"] for k in range(1, 6)]


@pytest.mark.parametrize("nu_deg", [0.0, 30.0, 95.0, 180.0, 250.0, 359.0])
@pytest.mark.parametrize("e", [0.0, 0.02, 0.1])
def test_free_speed_inner_solution_matches_stern_quartic(nu_deg, e):
    from deorbit_guidance.baselines.stern import _orbit_args, _Problem
    p, e_, r2, mu, _ = _orbit_args(200e3, e, 120e3, MU, R_REF_M)
    prob = _Problem("free", p, e_, r2, mu, g2=math.radians(-1.0))
    dv = prob.solve_at(math.radians(nu_deg))[0]
    dq, zq, roots = stern_quartic_min_dv(200e3, e, nu_deg, -1.0)
    assert roots
    assert dv == pytest.approx(dq, abs=1e-6)


@pytest.mark.parametrize("case", ELLIPTIC_1_5, ids=lambda c: c.name)
def test_fixed_speed_optimum_beats_brute_force(case):
    res = optimal_impulse_for_case(case, ei_fpa_deg=-1.0, ei_speed_mps=7879.5)
    assert res.exists
    grid = np.arange(0.0, 360.0, 0.05)
    brute = np.array([_brute_fixed(case, x, 7879.5, -1.0) for x in grid])
    assert res.delta_v_mps <= brute.min() + 1e-6
    assert res.delta_v_mps == pytest.approx(brute.min(), abs=0.01)
    assert _brute_fixed(case, res.nu_deg, 7879.5, -1.0) == pytest.approx(res.delta_v_mps, abs=1e-6)
    assert _brute_fixed(case, res.mirror_nu_deg, 7879.5, -1.0) == pytest.approx(res.delta_v_mps, abs=1e-6)
    assert res.time_to_ei_s < res.mirror_time_to_ei_s


@pytest.mark.parametrize("case", ELLIPTIC_1_5, ids=lambda c: c.name)
def test_free_speed_optimum_beats_brute_force(case):
    res = optimal_impulse_for_case(case, ei_fpa_deg=-1.0)
    assert res.exists
    speeds = np.linspace(7700.0, 8400.0, 351)
    best = math.inf
    for nu in np.arange(0.0, 360.0, 0.5):
        best = min(best, _brute_fixed(case, nu, speeds, -1.0).min())
    assert res.delta_v_mps <= best + 1e-6
    # thesis: with free EI speed the optimum is at apogee for these orbits (e > 0.01)
    assert res.nu_deg == pytest.approx(180.0, abs=1e-3)


def test_free_speed_apogee_ei_speed_fig_5_2():
    """Thesis Fig. 5.2: e = 0.06, h_p = 200 km, -1 deg: apogee deorbit gives 8.0827 km/s."""
    res = optimal_impulse_for_case(CASES["elliptic-3"], ei_fpa_deg=-1.0)
    assert res.ei_speed_mps == pytest.approx(8082.7, abs=0.5)


def test_free_speed_optimum_at_apogee_cases_1_20():
    for k in range(1, 21):
        res = optimal_impulse_for_case(CASES[f"elliptic-{k}"], ei_fpa_deg=-1.0, n_grid=181)
        assert res.exists and res.nu_deg == pytest.approx(180.0, abs=1e-3), k


@pytest.mark.parametrize("case", ELLIPTIC_1_5[::2], ids=lambda c: c.name)
def test_relation_optimum_beats_brute_force(case):
    rel = EIRelation.shuttle()
    assert (rel.s_lo, rel.s_hi) == pytest.approx((-1.6002, -0.8052), abs=1e-4)
    res = optimal_impulse_for_case(case, relation=rel)
    assert res.exists
    gs = np.linspace(rel.s_lo, rel.s_hi, 81)
    vs = np.array([rel.at(g)[0] for g in gs])
    best = min(_brute_fixed(case, nu, vs, gs).min() for nu in np.arange(0.0, 360.0, 0.25))
    assert res.delta_v_mps <= best + 1e-6
    v, g = rel.at(res.relation_parameter)
    assert (res.ei_speed_mps, res.ei_fpa_deg) == pytest.approx((v, g))


def test_relation_gamma_of_speed():
    """Green & Stern form: γ = g(V) given as a function of speed."""
    rel = EIRelation.fpa_of_speed(lambda v: -1.0 - (v - 7860.0) / 100.0, 7860.0, 7900.0)
    res = optimal_impulse_for_case(CASES["elliptic-2"], relation=rel)
    assert res.exists
    assert res.ei_fpa_deg == pytest.approx(-1.0 - (res.ei_speed_mps - 7860.0) / 100.0)
    t, s, g = _propagate_to_ei(*_inplane_state(R_REF_M + res.burn_altitude_m,
                                               *_post_burn_components(res)))
    assert s == pytest.approx(res.ei_speed_mps, abs=1e-3) and g == pytest.approx(res.ei_fpa_deg, abs=1e-6)


def _post_burn_components(res):
    g = math.radians(res.post_burn_fpa_deg)
    return res.post_burn_speed_mps * math.sin(g), res.post_burn_speed_mps * math.cos(g)


@pytest.mark.parametrize("kw", [dict(ei_fpa_deg=-1.0), dict(ei_fpa_deg=-1.0, ei_speed_mps=7879.5),
                                dict(relation=EIRelation.shuttle())], ids=["free", "fixed", "shuttle"])
@pytest.mark.parametrize("name", ["elliptic-1", "elliptic-5", "elliptic-12"])
def test_elliptic_optimum_ei_conditions_by_dop853(kw, name):
    case = CASES[name]
    res = optimal_impulse_for_case(case, **kw)
    assert res.exists
    r1 = R_REF_M + res.burn_altitude_m
    # post-burn = pre-burn + impulse, consistent with the pre-burn orbit at ν
    p = (R_REF_M + case.perigee_altitude_m) * (1 + case.eccentricity)
    nu = math.radians(res.nu_deg)
    assert r1 == pytest.approx(p / (1 + case.eccentricity * math.cos(nu)), rel=1e-12)
    vr = math.sqrt(MU / p) * case.eccentricity * math.sin(nu) + res.impulse_radial_mps
    vt = math.sqrt(MU * p) / r1 + res.impulse_along_mps
    assert (vr, vt) == pytest.approx(_post_burn_components(res), abs=1e-6)
    t, s, g = _propagate_to_ei(*_inplane_state(r1, vr, vt))
    assert s == pytest.approx(res.ei_speed_mps, abs=1e-3)
    assert g == pytest.approx(res.ei_fpa_deg, abs=1e-6)
    if "ei_speed_mps" in kw:
        assert res.ei_speed_mps == 7879.5
    if "relation" not in kw:
        assert res.ei_fpa_deg == pytest.approx(-1.0, abs=1e-12)
    assert t == pytest.approx(res.time_to_ei_s, rel=1e-7)


def test_fixed_speed_trend_and_existence():
    """Fixed EI speed: optimum off apogee, nearer perigee as e grows; none above the apogee."""
    nus = []
    for case in ELLIPTIC_1_5:
        res = optimal_impulse_for_case(case, ei_speed_mps=7879.5)
        d = min(res.nu_deg, 360 - res.nu_deg)
        assert 0 < d < 90
        nus.append(d)
    assert all(b < a for a, b in zip(nus, nus[1:], strict=False))
    for k in range(16, 31):                       # h_p >= 350 km > 339.66 km apogee
        res = optimal_impulse_for_case(CASES[f"elliptic-{k}"], ei_speed_mps=7879.5, n_grid=64)
        assert not res.exists and "apogee" in res.reason
        assert math.isnan(res.delta_v_mps)
    # the Shuttle line reaches apogees up to ~364 km: 350 km perigee is feasible, 400 km is not
    assert optimal_impulse_for_case(CASES["elliptic-16"], relation=EIRelation.shuttle()).exists
    assert not optimal_impulse_for_case(CASES["elliptic-21"], relation=EIRelation.shuttle()).exists


def test_zero_eccentricity_matches_robertson():
    for h in (200e3, 280e3, 339e3):
        c = circular_impulse(h)
        o = optimal_impulse_elliptic(h, 0.0, ei_speed_mps=7879.5, n_grid=32)
        assert o.delta_v_mps == pytest.approx(c.delta_v_mps, abs=1e-9)
        assert o.time_to_ei_s == pytest.approx(c.time_to_ei_s, rel=1e-9)
    assert not optimal_impulse_elliptic(350e3, 0.0, ei_speed_mps=7879.5, n_grid=32).exists


# ------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("call, match", [
    (lambda: circular_impulse(-1.0), "altitude must be >= 0"),
    (lambda: circular_impulse(100e3), "above the EI altitude"),
    (lambda: circular_impulse(250e3, 0.0), "speed must be > 0"),
    (lambda: circular_impulse(250e3, -5.0), "speed must be > 0"),
    (lambda: circular_impulse(250e3, 7879.5, 0.0), r"\(-90, 0\)"),
    (lambda: circular_impulse(250e3, 7879.5, 1.0), r"\(-90, 0\)"),
    (lambda: circular_impulse(250e3, 7879.5, -1.0, ei_altitude_m=-1.0), "EI altitude"),
    (lambda: circular_impulse(float("nan")), "finite"),
    (lambda: circular_impulse("abc"), "number"),
    (lambda: circular_impulse(250e3, mu=-1.0), "mu"),
    (lambda: transfer_apogee_altitude_m(-1.0, -1.0), "speed"),
    (lambda: transfer_apogee_altitude_m(7879.5, 0.5), "flight-path"),
    (lambda: optimal_impulse_elliptic(200e3, 1.0), "eccentricity"),
    (lambda: optimal_impulse_elliptic(200e3, -0.1), "eccentricity"),
    (lambda: optimal_impulse_elliptic(100e3, 0.02), "perigee altitude"),
    (lambda: optimal_impulse_elliptic(-1.0, 0.02), "perigee altitude"),
    (lambda: optimal_impulse_elliptic(200e3, 0.02, ei_fpa_deg=0.0), "flight-path"),
    (lambda: optimal_impulse_elliptic(200e3, 0.02, ei_speed_mps=0.0), "speed"),
    (lambda: optimal_impulse_elliptic(200e3, 0.02, ei_speed_mps=7879.5, relation=EIRelation.shuttle()),
     "not both"),
    (lambda: EIRelation.speed_of_fpa(lambda g: 7800.0, -0.5, -1.0), "fpa_lo_deg < fpa_hi_deg"),
    (lambda: EIRelation.speed_of_fpa(lambda g: 7800.0, -1.0, 0.5), "flight-path"),
    (lambda: optimal_impulse_elliptic(200e3, 0.02, relation=EIRelation.speed_of_fpa(lambda g: -1.0, -2, -1)),
     "speed"),
])
def test_bad_input_raises_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# ------------------------------------------------------------------------- CLI

def _run(argv, capsys):
    rc = cli.main(["impulsive", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("argv", [["--altitude-km", "-5"], ["--altitude-km", "100"],
                                  ["--altitude-km", "250", "--ei-fpa", "1"],
                                  ["--altitude-km", "250", "--ei-speed", "0"],
                                  ["--altitude-km", "nan"], ["--case", "nope"],
                                  ["--case", "elliptic-1", "--ei-relation", "free", "--ei-speed", "7800"],
                                  ["--case", "elliptic-1", "--ei-relation", "shuttle", "--ei-fpa", "-1"],
                                  ["--table", "4.3", "--ei-speed", "7800"],
                                  ["--altitude-km", "300", "--mu", "abc"]])
def test_cli_bad_input_exits_2_with_one_line(argv, capsys):
    rc, out, err = _run(argv, capsys)
    assert rc == 2 and out == ""
    assert err.startswith("deorbit: error: ") and err.count("\n") == 1


@pytest.mark.parametrize("argv", [["--table", "5.1"], [], ["--altitude-km"]])
def test_cli_argparse_errors_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["impulsive", *argv])
    assert exc.value.code == 2


def test_cli_table_4_2_json(capsys):
    rc, out, _ = _run(["--table", "4.2", "--json"], capsys)
    assert rc == 0
    d = json.loads(out)
    assert [r["altitude_km"] for r in d["rows"]] == [r[0] for r in TABLE_4_2]
    for r in d["rows"]:
        assert r["exists"] == (r["altitude_km"] <= 330)
        if r["exists"]:
            assert abs(r["delta_v_mps"] - r["printed"]["delta_v_mps"]) < 1.0
        else:
            assert r["delta_v_mps"] is None
        assert abs(r["thesis_model"]["time_to_ei_s"] - r["printed"]["time_to_ei_s"]) < 5.0


def test_cli_table_4_3_and_text(capsys):
    rc, out, _ = _run(["--table", "4.3", "--json"], capsys)
    d = json.loads(out)
    assert rc == 0 and len(d["rows"]) == 3
    for r in d["rows"]:
        assert abs(r["apogee_altitude_m"] / 1e3 - r["printed_apogee_altitude_km"]) < 2.0
    rc, out, _ = _run(["--table", "4.2"], capsys)
    assert rc == 0 and "339.657" in out and "(clipped)" in out


def test_cli_altitude_and_cases(capsys):
    rc, out, _ = _run(["--altitude-km", "250", "--json"], capsys)
    d = json.loads(out)
    assert rc == 0 and d["exists"] and d["delta_v_mps"] == pytest.approx(156.42, abs=0.01)
    rc, out, err = _run(["--altitude-km", "350", "--json"], capsys)
    d = json.loads(out)        # no solution: still the JSON, and exit 1 with one stderr line
    assert rc == 1 and not d["exists"] and d["delta_v_mps"] is None
    assert err.count("\n") == 1 and "no solution" in err
    rc, out, _ = _run(["--case", "circular-6", "--json"], capsys)
    assert json.loads(out)["delta_v_mps"] == pytest.approx(156.42, abs=0.01)
    rc, out, _ = _run(["--case", "elliptic-3", "--json"], capsys)
    d = json.loads(out)
    assert rc == 0 and d["mode"] == "fixed" and d["case"] == "elliptic-3"
    assert d["delta_v_mps"] == pytest.approx(
        optimal_impulse_for_case(CASES["elliptic-3"], ei_speed_mps=7879.5).delta_v_mps)
    rc, out, _ = _run(["--case", "elliptic-3", "--ei-relation", "free"], capsys)
    assert rc == 0 and "free EI speed" in out
    rc, out, _ = _run(["--case", "elliptic-16", "--ei-relation", "shuttle", "--json"], capsys)
    assert rc == 0 and json.loads(out)["exists"]
