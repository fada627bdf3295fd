"""Kepler propagation and its STM against numerical integration and finite differences."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from deorbit_guidance.kepler import adjoint_costate, propagate, stumpff, time_to_radius

R0 = np.array([1.02, 0.1, 0.3])
V0 = np.array([-0.1, 0.9, 0.2])


def _two_body(t, y):
    r = y[:3]
    return np.r_[y[3:], -r / np.linalg.norm(r) ** 3]


@pytest.mark.parametrize("dt", [1e-4, 0.3, 2.0, 7.0, 15.0])
def test_state_matches_integration(dt):
    r, v, _ = propagate(R0, V0, dt, want_stm=False)
    ref = solve_ivp(_two_body, (0, dt), np.r_[R0, V0], method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    assert np.max(np.abs(np.r_[r, v] - ref)) < 1e-11


@pytest.mark.parametrize("dt", [0.01, 0.7, 3.0, 9.0])
def test_stm_matches_finite_differences(dt):
    _, _, stm = propagate(R0, V0, dt)
    x0 = np.r_[R0, V0]
    fd = np.zeros((6, 6))
    h = 1e-6
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        p = np.concatenate(propagate((x0 + e)[:3], (x0 + e)[3:], dt, want_stm=False)[:2])
        m = np.concatenate(propagate((x0 - e)[:3], (x0 - e)[3:], dt, want_stm=False)[:2])
        fd[:, j] = (p - m) / (2 * h)
    assert np.max(np.abs(stm - fd)) < 1e-7 * max(1.0, np.max(np.abs(stm)))


def test_stm_is_symplectic_and_adjoint_conserves_h0():
    _, _, stm = propagate(R0, V0, 4.0)
    J = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.eye(3), np.zeros((3, 3))]])
    assert np.max(np.abs(stm.T @ J @ stm - J)) < 1e-10
    pr0, pv0 = np.array([0.3, -0.2, 0.5]), np.array([-1.0, 0.4, 0.1])
    r, v, _ = propagate(R0, V0, 4.0)
    pr, pv = adjoint_costate(stm, pr0, pv0)
    h0 = lambda r, v, pr, pv: pr @ v - pv @ r / np.linalg.norm(r) ** 3
    assert abs(h0(r, v, pr, pv) - h0(R0, V0, pr0, pv0)) < 1e-12


def test_adjoint_matches_integrated_costate():
    def rhs(t, y):
        r, v, pr, pv = y[:3], y[3:6], y[6:9], y[9:]
        rn = np.linalg.norm(r)
        G = -(np.eye(3) - 3 * np.outer(r, r) / rn ** 2) / rn ** 3
        return np.r_[v, -r / rn ** 3, -G @ pv, -pr]
    pr0, pv0 = np.array([0.3, -0.2, 0.5]), np.array([-1.0, 0.4, 0.1])
    ref = solve_ivp(rhs, (0, 2.5), np.r_[R0, V0, pr0, pv0], method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    _, _, stm = propagate(R0, V0, 2.5)
    pr, pv = adjoint_costate(stm, pr0, pv0)
    assert np.max(np.abs(np.r_[pr, pv] - ref[6:])) < 1e-10


def test_complex_step_through_propagation():
    h = 1e-30
    r, v, stm = propagate(R0, V0, 3.0)
    rc, vc, _ = propagate(R0 + 1j * h * np.array([1.0, 0, 0]), V0.astype(complex), 3.0, want_stm=False)
    assert np.max(np.abs(np.r_[rc.imag, vc.imag] / h - stm[:, 0])) < 1e-10


def test_stumpff_series_and_closed_form_agree():
    z = np.array([0.4999, 0.5001, -0.4999, -0.5001])
    a = stumpff(z)
    b = stumpff(z * (1 + 1e-12))
    for x, y in zip(a, b, strict=True):
        assert np.max(np.abs(x - y)) < 1e-10


def test_time_to_radius_descending():
    r, v = np.array([1.05, 0, 0]), np.array([0, 0.95, 0.0])     # apogee-ish ellipse
    t = time_to_radius(r, v, 1.0, descending=True)
    rr, vv, _ = propagate(r, v, t, want_stm=False)
    assert abs(np.linalg.norm(rr) - 1.0) < 1e-12 and rr @ vv < 0
    assert np.isnan(time_to_radius(r, v, 0.5))
