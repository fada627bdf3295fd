"""Gravity models: a = -grad V (finite differences) and independent textbook J2/J3/J4 forms."""
import math

import numpy as np
import pytest

from deorbit_guidance.constants import J2, J3, J4, MU_WGS84_M3PS2, R_EQ_J2_M
from sim_node.gravity import GRAVITY_MODELS, acceleration, potential

MU = MU_WGS84_M3PS2

# LEO-ish points at various latitudes (incl. near-polar and southern), plus a GEO-ish one
POINTS = [
    np.array([6.7e6, 0.0, 0.0]),
    np.array([4.1e6, -3.2e6, 4.4e6]),
    np.array([-2.0e6, 5.5e6, -3.9e6]),
    np.array([1.0e5, -2.0e5, 6.9e6]),
    np.array([-3.0e7, 2.6e7, 1.5e6]),
]
H_REL = 5e-4          # FD step relative to |r| (balances O(h^4) truncation and round-off)


def _fd_gradient(f, r, h):
    """Five-point central-difference gradient (O(h^4)) of the scalar f at r, step h (m)."""
    g = np.zeros(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        g[i] = (-f(r + 2 * e) + 8 * f(r + e) - 8 * f(r - e) + f(r - 2 * e)) / (12.0 * h)
    return g


@pytest.mark.parametrize("model", GRAVITY_MODELS)
@pytest.mark.parametrize("r", POINTS, ids=range(len(POINTS)))
def test_acceleration_is_minus_gradient_of_potential(model, r):
    a = acceleration(model, r, MU)
    g = _fd_gradient(lambda x: potential(model, x, MU), r, H_REL * np.linalg.norm(r))
    # measured FD error (truncation + round-off of V ~ 6e7 J/kg) is <= 5e-13 relative
    assert np.linalg.norm(a + g) <= 1e-11 * np.linalg.norm(a)


@pytest.mark.parametrize("model", ["j2", "j2j3j4"])
@pytest.mark.parametrize("r", POINTS, ids=range(len(POINTS)))
def test_zonal_part_is_minus_gradient_of_zonal_potential(model, r):
    """Same check on the perturbation alone (|a_pert| ~ 1e-3 |a|), to resolve J3/J4."""
    def dv(x):
        return potential(model, x, MU) - potential("kepler", x, MU)
    da = acceleration(model, r, MU) - acceleration("kepler", r, MU)
    g = _fd_gradient(dv, r, H_REL * np.linalg.norm(r))
    # dv is a difference of full potentials, so its round-off is ~1e-16 * |V|: measured
    # error <= 7e-9 relative to |a_pert|
    assert np.linalg.norm(da + g) <= 1e-7 * np.linalg.norm(da)


@pytest.mark.parametrize("r", POINTS[:4], ids=range(4))
def test_j3j4_part_is_minus_gradient(r):
    """J3+J4 alone (~1e-6 |a| at LEO; at GEO it is ~1e-9 |a|, below FD round-off)."""
    def dv(x):
        return potential("j2j3j4", x, MU) - potential("j2", x, MU)
    da = acceleration("j2j3j4", r, MU) - acceleration("j2", r, MU)
    g = _fd_gradient(dv, r, H_REL * np.linalg.norm(r))
    assert np.linalg.norm(da + g) <= 1e-6 * np.linalg.norm(da)     # measured <= 2e-7


def _j2_thesis_form(r):
    """a_x = -mu x/r^3 [1 - 1.5 J2 (Re/r)^2 (5 z^2/r^2 - 1)], a_z with (5 z^2/r^2 - 3)."""
    x, y, z = r
    rn = math.sqrt(x * x + y * y + z * z)
    k = 1.5 * J2 * (R_EQ_J2_M / rn) ** 2
    zz = z * z / (rn * rn)
    c = -MU / rn ** 3
    return np.array([c * x * (1 - k * (5 * zz - 1)),
                     c * y * (1 - k * (5 * zz - 1)),
                     c * z * (1 - k * (5 * zz - 3))])


def _j3_j4_vallado_form(r):
    """J3 and J4 accelerations as printed in Vallado (Fundamentals of Astrodynamics, 8-30)."""
    x, y, z = r
    rn = math.sqrt(x * x + y * y + z * z)
    c3 = -5.0 * J3 * MU * R_EQ_J2_M ** 3 / (2.0 * rn ** 7)
    a3 = np.array([c3 * x * (3 * z - 7 * z ** 3 / rn ** 2),
                   c3 * y * (3 * z - 7 * z ** 3 / rn ** 2),
                   c3 * (6 * z ** 2 - 7 * z ** 4 / rn ** 2 - 0.6 * rn ** 2)])
    c4 = 15.0 * J4 * MU * R_EQ_J2_M ** 4 / (8.0 * rn ** 7)
    a4 = np.array([c4 * x * (1 - 14 * z ** 2 / rn ** 2 + 21 * z ** 4 / rn ** 4),
                   c4 * y * (1 - 14 * z ** 2 / rn ** 2 + 21 * z ** 4 / rn ** 4),
                   c4 * z * (5 - 70 * z ** 2 / (3 * rn ** 2) + 21 * z ** 4 / rn ** 4)])
    return a3 + a4


@pytest.mark.parametrize("r", POINTS, ids=range(len(POINTS)))
def test_j2_matches_thesis_form(r):
    a = acceleration("j2", r, MU)
    ref = _j2_thesis_form(r)
    assert np.linalg.norm(a - ref) <= 1e-12 * np.linalg.norm(ref)


@pytest.mark.parametrize("r", POINTS, ids=range(len(POINTS)))
def test_j3j4_matches_vallado_form(r):
    da = acceleration("j2j3j4", r, MU) - acceleration("j2", r, MU)
    ref = _j3_j4_vallado_form(r)
    # the difference of two ~10 m/s^2 numbers carries ~1e-15 * 10 absolute round-off
    assert np.linalg.norm(da - ref) <= 1e-9 * np.linalg.norm(ref) + 1e-14


def test_kepler_is_inverse_square():
    r = POINTS[1]
    a = acceleration("kepler", r, MU)
    rn = np.linalg.norm(r)
    np.testing.assert_allclose(a, -MU * r / rn ** 3, rtol=1e-15)
    assert potential("kepler", r, MU) == pytest.approx(-MU / rn, rel=1e-15)


def test_mu_is_a_parameter():
    r = POINTS[2]
    np.testing.assert_allclose(acceleration("j2j3j4", r, 2 * MU),
                               2 * acceleration("j2j3j4", r, MU), rtol=1e-15)


@pytest.mark.parametrize("bad", ["J2", "egm96", "", None])
def test_unknown_model_raises(bad):
    with pytest.raises(ValueError, match="unknown gravity model.*kepler, j2, j2j3j4"):
        acceleration(bad, POINTS[0], MU)
    with pytest.raises(ValueError, match="unknown gravity model"):
        potential(bad, POINTS[0], MU)
