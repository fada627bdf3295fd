"""Direct-method reference (validation/direct_method.py): self-consistency checks.

Fast cases only (a few seconds each). The comparison with the indirect solver lives elsewhere.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from deorbit_guidance.cases import CASES
from deorbit_guidance.constants import MU_WGS84_M3PS2 as MU
from deorbit_guidance.constants import SHUTTLE_TARGETING, VEHICLES
from validation.direct_method import (
    convert_steering,
    propagate_plan,
    retrograde_fpa_baseline,
    solve_direct,
    steering_angle,
    u_hac_along_orbit,
)

VEH = VEHICLES["shuttle-oms"]
ROOT = Path(__file__).resolve().parents[1]


def _state(case):
    return CASES[case].state(MU)


def _repropagate(res, r0, v0, targets, u_hac=None):
    coasts_before_final = res.coast_times_s[:-1] if res.sequence in ("CBC", "BC", "BCBC") else res.coast_times_s
    return propagate_plan(r0, v0, VEH.mass_kg, VEH, MU, res.sequence, targets, res.burn_times_s,
                          coasts_before_final, res.alpha_coeffs, res.beta_coeffs or None, u_hac=u_hac,
                          steering=res.steering)


@pytest.fixture(scope="module")
def set5_c15():
    r0, v0 = _state("circular-15")
    return r0, v0, solve_direct(r0, v0, VEH.mass_kg, VEH, MU, "BC", "set5")


def test_set5_meets_constraints_when_repropagated(set5_c15):
    r0, v0, res = set5_c15
    assert res.success and res.constraint_violation < 1e-6
    chk = _repropagate(res, r0, v0, "set5")
    assert chk["ok"] and chk["violation"] < 1e-6
    ei = chk["ei"]
    assert abs(ei["speed_mps"] - 7879.5) < 1e-3
    assert abs(ei["fpa_deg"] + 1.0) < 1e-5
    assert abs(ei["altitude_m"] - 120e3) < 0.1
    assert chk["path_margin_m"] > 0.0
    # bookkeeping: EI time = burn + final coast; propellant = mdot * burn time
    assert abs(ei["time_s"] - (res.total_burn_s + res.coast_times_s[-1])) < 1e-6
    assert abs(res.propellant_kg - VEH.mass_flow_kgps * res.total_burn_s) < 1e-9
    assert abs(ei["mass_kg"] - (VEH.mass_kg - res.propellant_kg)) < 1e-6


def test_set5_burn_time_physically_sensible(set5_c15):
    """340 km is at the single-impulse limit for (-1 deg, 7879.5 m/s): a short, almost pure
    braking burn (cf. Shuttle ISS deorbits: ~2.5 min, < 100 m/s)."""
    r0, v0, res = set5_c15
    assert 120.0 < res.total_burn_s < 180.0
    assert res.delta_v_mps < 100.0
    for a in res.thrust_angle_deg[0]:
        assert abs(a - 180.0) < 10.0


def test_independent_si_repropagation(set5_c15):
    """Re-fly the plan with a separate SI, mass-as-state integrator written here (thrust
    direction from the reported steering law in the local horizontal frame)."""
    from scipy.integrate import solve_ivp
    r0, v0, res = set5_c15
    n0 = np.cross(r0, v0)
    n0 /= np.linalg.norm(n0)
    tb = res.burn_times_s[0]

    def rhs(t, y):
        r, v, m = y[:3], y[3:6], y[6]
        rn = np.linalg.norm(r)
        acc = -MU * r / rn ** 3
        if t < tb:
            ur = r / rn
            uh = np.cross(n0, ur)
            uh /= np.linalg.norm(uh)
            a = float(steering_angle(res.steering, res.alpha_coeffs[0], t / tb))
            acc = acc + VEH.thrust_n / m * (math.cos(a) * uh + math.sin(a) * ur)
            return np.concatenate([v, acc, [-VEH.mass_flow_kgps]])
        return np.concatenate([v, acc, [0.0]])

    y0 = np.concatenate([r0, v0, [VEH.mass_kg]])
    burn = solve_ivp(rhs, (0.0, tb), y0, method="DOP853", rtol=1e-12, atol=1e-9)
    rei = 6378e3 + 120e3

    def hit(t, y):
        return np.linalg.norm(y[:3]) - rei
    hit.terminal, hit.direction = True, -1
    coast = solve_ivp(rhs, (tb, tb + 6000.0), burn.y[:, -1], method="DOP853", rtol=1e-12, atol=1e-9,
                      events=hit)
    y = coast.y_events[0][0]
    r, v = y[:3], y[3:6]
    fpa = math.degrees(math.asin(r @ v / (np.linalg.norm(r) * np.linalg.norm(v))))
    assert abs(np.linalg.norm(v) - 7879.5) < 2e-3
    assert abs(fpa + 1.0) < 2e-5
    assert abs(y[6] - (VEH.mass_kg - res.propellant_kg)) < 1e-6
    assert abs(coast.t_events[0][0] - res.ei["time_s"]) < 1e-3


def test_orderings_against_pure_braking_baseline(set5_c15):
    """Pure horizontal braking meeting only the FPA is a feasible point of the FPA-only problem,
    so the direct FPA-only optimum must not exceed it; adding the speed condition (set5) can
    only cost more than FPA-only."""
    r0, v0, res5 = set5_c15
    base = retrograde_fpa_baseline(r0, v0, VEH.mass_kg, VEH, MU, "set5")
    resf = solve_direct(r0, v0, VEH.mass_kg, VEH, MU, "BC", "fpa", starts=3)
    assert resf.success
    assert resf.total_burn_s <= base + 1e-6
    assert res5.total_burn_s >= resf.total_burn_s - 1e-6
    # the braking baseline itself meets the FPA
    chk = propagate_plan(r0, v0, VEH.mass_kg, VEH, MU, "BC", "fpa", [base], [], [[-1.0, 0.0]])
    assert abs(chk["ei"]["fpa_deg"] + 1.0) < 1e-5


def test_cbc_equals_bc_on_circular_orbit(set5_c15):
    """Rotational symmetry: with the initial coast left free (not pinned) CBC finds the BC
    optimum, and the same burn after any coast reaches identical EI conditions."""
    r0, v0, res_bc = set5_c15
    res = solve_direct(r0, v0, VEH.mass_kg, VEH, MU, "CBC", "set5", starts=[], pin_symmetric_coast=False,
                       guess={"burn_times_s": [150.0], "coast_times_s": [700.0]})
    assert res.success
    assert abs(res.total_burn_s - res_bc.total_burn_s) < 1e-3
    shifted = propagate_plan(r0, v0, VEH.mass_kg, VEH, MU, "CBC", "set5", res_bc.burn_times_s, [1234.5],
                             res_bc.alpha_coeffs, steering=res_bc.steering)
    assert shifted["violation"] < 1e-6
    assert abs(shifted["coast_final_s"] - res_bc.coast_times_s[-1]) < 1e-3


def test_guess_seed_and_parameterisations_agree(set5_c15):
    r0, v0, res = set5_c15
    seeded = solve_direct(r0, v0, VEH.mass_kg, VEH, MU, "BC", "set5", starts=[],
                          guess={"burn_times_s": res.burn_times_s})
    assert seeded.success and abs(seeded.total_burn_s - res.total_burn_s) < 1e-4
    # angle-polynomial steering reaches the same optimum here (nearly constant direction)
    ang = solve_direct(r0, v0, VEH.mass_kg, VEH, MU, "BC", "set5", steering="angle", starts=3)
    assert ang.success and abs(ang.total_burn_s - res.total_burn_s) < 1e-2
    # a richer parameterisation can only help (up to solver tolerance)
    rich = solve_direct(r0, v0, VEH.mass_kg, VEH, MU, "BC", "set5", n_angle_coeffs=4, starts=[],
                        guess={"burn_times_s": res.burn_times_s, "alpha_coeffs": res.alpha_coeffs,
                               "steering": res.steering})
    assert rich.success and rich.total_burn_s <= res.total_burn_s + 1e-4


def test_set3_targets_follow_range_angle():
    """Set 3: EI FPA and speed equal gamma*(Theta), V*(Theta) with Theta recomputed here from the
    EI position and u_hac (chosen so that Theta lies on the linear branch)."""
    r0, v0 = _state("circular-15")
    u_hac = u_hac_along_orbit(r0, v0, 200.0)
    res = solve_direct(r0, v0, VEH.mass_kg, VEH, MU, "BC", "set3", u_hac=u_hac, starts=4)
    assert res.success
    chk = _repropagate(res, r0, v0, "set3", u_hac=u_hac)
    r = np.array(chk["ei"]["r_m"])
    theta = math.acos(float(r @ u_hac) / np.linalg.norm(r))
    assert 1.1 < theta < 1.4
    g, _, v, _ = SHUTTLE_TARGETING.evaluate(theta)
    assert abs(chk["ei"]["fpa_deg"] - math.degrees(g)) < 1e-5
    assert abs(chk["ei"]["speed_mps"] - v) < 1e-3
    assert chk["violation"] < 1e-6


def test_bcb_from_500km_guess():
    """Two-burn BCB from 500 km (set3): burn 2 ends on r_EI, no dip below r_EI before EI,
    total far below the single-burn cost (> 1000 s)."""
    r0, v0 = _state("circular-22")
    u_hac = u_hac_along_orbit(r0, v0, 227.0)
    res = solve_direct(r0, v0, VEH.mass_kg, VEH, MU, "BCB", "set3", u_hac=u_hac, starts=[],
                       guess={"burn_times_s": [210.0, 90.0], "coast_times_s": [2000.0]})
    assert res.success
    assert abs(res.ei["altitude_m"] - 120e3) < 0.1
    assert res.path_margin_m >= 0.0
    assert abs(res.ei["time_s"] - (sum(res.burn_times_s) + sum(res.coast_times_s))) < 1e-6
    assert 200.0 < res.total_burn_s < 800.0


def test_steering_conversion_roundtrip():
    a = np.array([0.3, -0.8, 0.1])
    vec = convert_steering("angle", a, "vector", 6)
    tau = np.linspace(0, 1, 11)
    err = np.abs(np.unwrap(steering_angle("vector", vec, tau)) - steering_angle("angle", a, tau))
    assert err.max() < 1e-3
    padded = convert_steering("vector", vec, "vector", 8)
    assert np.allclose(steering_angle("vector", padded, tau), steering_angle("vector", vec, tau))


def test_cli_json():
    out = subprocess.run([sys.executable, "-m", "validation.direct_method", "--case", "circular-15",
                          "--targets", "set5", "--sequence", "BC", "--starts", "2", "--json"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["success"] and d["case"] == "circular-15"
    assert abs(d["ei"]["fpa_deg"] + 1.0) < 1e-5
