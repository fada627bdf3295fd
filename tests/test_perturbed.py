"""The guidance's one J2 model (perturbed.j2_perturbation) against the textbook formula, and its
J2 coasts against scipy's DOP853 on the same equations."""
import ast
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from deorbit_guidance.constants import J2, R_EQ_J2_M
from deorbit_guidance.perturbed import (
    J2_REQ2_M2,
    coast_j2,
    coast_to_radius_j2,
    j2_acceleration,
    j2_nondimensional,
    j2_perturbation,
)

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


def _random_positions(n, seed):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 3))
    return (6.5e6 + 2e6 * rng.random(n))[:, None] * u / np.linalg.norm(u, axis=1)[:, None]


def test_j2_perturbation_is_the_textbook_j2_term():
    """j2_perturbation (SI) against the J2 part of _rhs's folded form, on random positions."""
    for r in _random_positions(50, 5):
        want = _rhs(0.0, np.r_[r, 0.0, 0.0, 0.0])[3:] + MU * r / np.linalg.norm(r) ** 3
        got = np.array(j2_perturbation(r[0], r[1], r[2], MU * J2_REQ2_M2))
        assert np.max(np.abs(got - want)) < 1e-12 * np.max(np.abs(want))


def test_batched_j2_acceleration_is_the_scalar_model_in_solver_units():
    """j2_acceleration (any batch shape, solver units) equals j2_perturbation (SI) row by row,
    rescaled: the nondimensional coefficient and the batching change nothing but units."""
    L = 6378137.0 + 300e3
    r = _random_positions(24, 6).reshape(2, 4, 3, 3)
    got = j2_acceleration(r / L, j2_nondimensional(L)) * (MU / L ** 2)
    assert got.shape == r.shape
    for row, g in zip(r.reshape(-1, 3), got.reshape(-1, 3), strict=True):
        want = np.array(j2_perturbation(row[0], row[1], row[2], MU * J2_REQ2_M2))
        assert np.max(np.abs(g - want)) < 1e-13 * np.max(np.abs(want))


def test_batched_j2_acceleration_is_complex_step_safe():
    """A complex-step derivative of j2_acceleration equals central differences of it."""
    r = _random_positions(3, 7) / 6.7e6
    j2 = j2_nondimensional(6.7e6)
    e = np.array([0.3, -0.5, 0.8])
    out = j2_acceleration(r + 1j * 1e-30 * e, j2)
    cs = out.imag / 1e-30
    fd = (j2_acceleration(r + 1e-6 * e, j2) - j2_acceleration(r - 1e-6 * e, j2)) / 2e-6
    assert np.max(np.abs(cs - fd)) < 1e-8 * np.max(np.abs(cs))
    real = j2_acceleration(r, j2)
    assert np.max(np.abs(out.real - real)) < 1e-15 * np.max(np.abs(real))


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="last axis of 3"):
        j2_acceleration(np.ones((4, 2)), 1e-3)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="length unit"):
            j2_nondimensional(bad)


def test_only_perturbed_reads_the_j2_constants_on_the_guidance_side():
    """One J2 model on the guidance side (docs/architecture.md rule 7): no other module of
    deorbit_guidance imports J2 or R_EQ_J2_M to write its own (the plant's sim_node.gravity
    keeps its own on purpose)."""
    pkg = Path(__file__).resolve().parents[1] / "deorbit_guidance"
    readers = set()
    for path in pkg.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and any(a.name in ("J2", "R_EQ_J2_M") for a in node.names):
                readers.add(path.relative_to(pkg).as_posix())
            elif isinstance(node, ast.Attribute) and node.attr in ("J2", "R_EQ_J2_M"):
                readers.add(path.relative_to(pkg).as_posix())
    assert readers == {"perturbed.py"}
