"""Target sets 1-5: constraint gradients, multiplier-free transversality, zero crossrange."""
import math

import numpy as np
import pytest

from deorbit_guidance.constants import FT_M, SHUTTLE_TARGETING, TargetingFunctions
from deorbit_guidance.targets import SET_NAMES, TargetSpec, TerminalConditions

VU = 7905.37
U_HAC = np.array([0.2, -0.9, 0.45]) / np.linalg.norm([0.2, -0.9, 0.45])


def _ei_state(crossrange=0.05):
    """A plausible EI state with Θ ≈ 1.25 rad and the given out-of-plane offset of 1_HAC."""
    r_ei = (6378 + 120) / 6378
    # plane through r and a point near U_HAC
    r_hat = np.array([0.6, 0.3, 0.2])
    r_hat /= np.linalg.norm(r_hat)
    h = np.cross(r_hat, U_HAC)
    h /= np.linalg.norm(h)
    t_hat = np.cross(h, r_hat)
    g = math.radians(-1.1)
    tilt = crossrange
    t_dir = math.cos(tilt) * t_hat + math.sin(tilt) * h
    return r_ei * r_hat, 0.997 * (math.sin(g) * r_hat + math.cos(g) * t_dir)


@pytest.mark.parametrize("name", SET_NAMES)
def test_gradients_match_finite_differences(name):
    tc = TerminalConditions(TargetSpec(name, range_angle_rad=1.25,
                                       functions=TargetingFunctions(theta_lo_rad=1.0, theta_hi_rad=1.5)),
                            VU, None if name == "set5" else U_HAC)
    r, v = _ei_state()
    psi, G = tc.psi_grad(r[None], v[None])
    x = np.r_[r, v]
    fd = np.zeros((6, tc.k))
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1e-7
        p = tc.psi_grad((x + e)[None, :3], (x + e)[None, 3:])[0][0]
        m = tc.psi_grad((x - e)[None, :3], (x - e)[None, 3:])[0][0]
        fd[j] = (p - m) / 2e-7
    assert np.max(np.abs(G[0] - fd)) < 1e-7


@pytest.mark.parametrize("name", SET_NAMES)
@pytest.mark.parametrize("crossrange", [0.05, 0.0])
def test_transversality_vanishes_exactly_on_span_and_has_full_rank(name, crossrange):
    tc = TerminalConditions(TargetSpec(name), VU, None if name == "set5" else U_HAC)
    r, v = _ei_state(crossrange)
    _, G = tc.psi_grad(r[None], v[None])
    G = G[0]
    rng = np.random.default_rng(1)
    lam = G @ rng.normal(size=tc.k)
    res = tc.residual(r[None], v[None], lam[None, :3], lam[None, 3:])[0]
    assert np.max(np.abs(res[tc.k:])) < 1e-12
    # rank: the 6-k conditions are independent linear functionals of λ
    rows = []
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1.0
        rows.append(tc.residual(r[None], v[None], e[None, :3], e[None, 3:])[0][tc.k:])
    assert np.linalg.matrix_rank(np.array(rows), tol=1e-8) == 6 - tc.k


def test_targeting_function_values_match_thesis():
    g, gp, v, vp = SHUTTLE_TARGETING.evaluate(1.1)
    assert math.degrees(g) == pytest.approx(-1.6002, abs=1e-4)
    assert v == pytest.approx(25800.48 * FT_M, abs=1e-6)
    g, _, v, _ = SHUTTLE_TARGETING.evaluate(2.0)           # saturated
    assert math.degrees(g) == pytest.approx(-0.8052, abs=1e-4) and v == pytest.approx(25868.52 * FT_M, abs=1e-6)
    # corrected (3.104): γ = -1.6 deg on the line V - 85.5849 γ - 25937.43 ft/s
    assert SHUTTLE_TARGETING.speed_for_fpa_mps(-1.6) == pytest.approx((85.5849 * -1.6 + 25937.43) * FT_M, abs=1e-3)
    _, gp, _, vp = SHUTTLE_TARGETING.evaluate(1.25)
    assert gp == pytest.approx(math.radians(2.65)) and vp == pytest.approx(226.8 * FT_M)


def test_smoothed_functions_are_continuous_at_the_kinks():
    tf = TargetingFunctions(smooth_rad=0.02)
    for th in (1.1, 1.4):
        a, b = tf.evaluate(th - 1e-9), tf.evaluate(th + 1e-9)
        assert abs(a[0] - b[0]) < 1e-9 and abs(a[1] - b[1]) < 1e-6


def test_bad_spec_is_rejected():
    with pytest.raises(ValueError, match="unknown target set"):
        TargetSpec("set9")
    with pytest.raises(ValueError, match="needs the targeted"):
        TerminalConditions(TargetSpec("set3"), VU, None)
