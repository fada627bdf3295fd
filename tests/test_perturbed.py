"""J2 coasts of the J2-aware guidance against scipy's DOP853 on the same equations."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from deorbit_guidance.constants import J2, R_EQ_J2_M
from deorbit_guidance.perturbed import coast_j2, coast_to_radius_j2

MU = 3.986004418e14
R_EI = 6378e3 + 120e3


def _rhs(t, y):
    r = y[:3]
    rn = np.linalg.norm(r)
    z2 = (r[2] / rn) ** 2
    k = 1.5 * J2 * (R_EQ_J2_M / rn) ** 2
    a = -MU / rn ** 3 * r * np.array([1 - k * (5 * z2 - 1), 1 - k * (5 * z2 - 1), 1 - k * (5 * z2 - 3)])
    return np.r_[y[3:], a]


def _reference(r, v, t_end, event=None):
    return solve_ivp(_rhs, (0, t_end), np.r_[r, v], method="DOP853", rtol=1e-13, atol=1e-6, events=event)


def _deorbit_state(alt_km=300.0, dv=60.0):
    """Burnout state: 50 deg inclined circular orbit braked by dv m/s (a final coast to EI)."""
    rn = 6378e3 + alt_km * 1e3
    vc = math.sqrt(MU / rn)
    i = math.radians(50.0)
    r = rn * np.array([math.cos(0.3), math.sin(0.3) * math.cos(i), math.sin(0.3) * math.sin(i)])
    t = np.array([-math.sin(0.3), math.cos(0.3) * math.cos(i), math.cos(0.3) * math.sin(i)])
    return r, (vc - dv) * t


@pytest.mark.parametrize("dv", [80.0, 100.0, 150.0])
def test_coast_to_ei_matches_dop853(dv):
    r, v = _deorbit_state(dv=dv)
    t, rj, vj = coast_to_radius_j2(r, v, R_EI, MU, 1500.0)

    def ev(t, y):
        return np.linalg.norm(y[:3]) - R_EI
    ev.terminal, ev.direction = True, -1
    ref = _reference(r, v, 10000.0, ev)
    y = ref.y_events[0][0]
    assert abs(t - ref.t_events[0][0]) < 1e-5
    assert abs(np.linalg.norm(rj) - R_EI) < 1e-3
    assert np.linalg.norm(rj - y[:3]) < 0.02 and np.linalg.norm(vj - y[3:]) < 2e-5


def test_manual_coast_matches_dop853():
    r, v = _deorbit_state(dv=0.0)
    rj, vj = coast_j2(r, v, 8 * 3600.0, MU)
    y = _reference(r, v, 8 * 3600.0).y[:, -1]
    assert np.linalg.norm(rj - y[:3]) < 1.0 and np.linalg.norm(vj - y[3:]) < 1e-3


def test_orbit_that_stays_above_ei_has_no_crossing():
    r, v = _deorbit_state(dv=0.0)
    assert coast_to_radius_j2(r, v, R_EI, MU, 3000.0) is None
