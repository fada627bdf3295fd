"""Burn arcs (linear-gravity closed form, segmented) against numerical integration."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from deorbit_guidance.arcs import burn_arc, burn_segment, coast_arc
from deorbit_guidance.cases import CASES
from deorbit_guidance.constants import MU_WGS84_M3PS2, VEHICLES
from deorbit_guidance.kepler import adjoint_costate, propagate
from deorbit_guidance.units import Engine, Scales

SC = Scales(MU_WGS84_M3PS2, VEHICLES["shuttle-oms"].mass_kg)
ENG = Engine.from_vehicle(VEHICLES["shuttle-oms"], SC)


def _start(case):
    r, v = CASES[case].state()
    r, v = r / SC.length_m, v / SC.velocity_mps
    return r, v, -v / np.linalg.norm(v) * 2.5, 0.3 * r / np.linalg.norm(r) + 0.2 * v


def _reference(r, v, pr, pv, dur, nseg):
    """Inverse-square gravity, thrust along the same closed-form primer per segment."""
    y = np.r_[r, v, 1.0]
    h = dur / nseg
    rr, vv, m, prr, pvv = r, v, 1.0, pr, pv
    for _ in range(nseg):
        rn = np.linalg.norm(rr)
        rdot = rr @ vv / rn
        rdd = (vv @ vv - rdot ** 2) / rn - 1 / rn ** 2 + ENG.thrust / m * (pvv @ rr) / (np.linalg.norm(pvv) * rn)
        w = (rn + rdot * h / 2 + rdd * h * h / 8) ** -1.5
        p0v, p0r = pvv.copy(), prr.copy()

        def f(t, yy, w=w, p0v=p0v, p0r=p0r):
            p = np.cos(w * t) * p0v - np.sin(w * t) * p0r / w
            R = yy[:3]
            return np.r_[yy[3:6], -R / np.linalg.norm(R) ** 3 + ENG.thrust / yy[6] * p / np.linalg.norm(p), -ENG.q]
        y = solve_ivp(f, (0, h), y, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        rr, vv, m, prr, pvv, _ = burn_segment(rr, vv, m, prr, pvv, h, ENG)
    return y, np.r_[rr, vv]


@pytest.mark.parametrize("case,dur_s,nseg,tol_mps", [("circular-15", 150.0, 4, 2e-3),
                                                     ("circular-20", 600.0, 16, 1e-2),
                                                     ("circular-28", 2500.0, 64, 0.2)])
def test_segmented_burn_matches_integration(case, dur_s, nseg, tol_mps):
    r, v, pv, pr = _start(case)
    ref, ours = _reference(r, v, pr, pv, dur_s / SC.time_s, nseg)
    dv = np.linalg.norm(ours[3:] - ref[3:6]) * SC.velocity_mps
    assert dv < tol_mps


def test_costate_closed_form_solves_linear_gravity_adjoint():
    r, v, pv, pr = _start("circular-10")
    h = 0.05
    r1, v1, m1, pr1, pv1, _ = burn_segment(r, v, 1.0, pr, pv, h, ENG)
    rn = np.linalg.norm(r)
    rdot = r @ v / rn
    rdd = (v @ v - rdot ** 2) / rn - 1 / rn ** 2 + ENG.thrust * (pv @ r) / (np.linalg.norm(pv) * rn)
    w = (rn + rdot * h / 2 + rdd * h * h / 8) ** -1.5
    ref = solve_ivp(lambda t, y: np.r_[w * w * y[3:], -y[:3]], (0, h), np.r_[pr, pv], rtol=1e-13, atol=1e-14).y[:, -1]
    assert np.max(np.abs(np.r_[pr1, pv1] - ref)) < 1e-11
    assert abs(m1 - (1.0 - ENG.q * h)) < 1e-15


def test_burn_arc_is_complex_step_safe():
    r, v, pv, pr = _start("circular-10")
    h = 1e-30
    base = burn_arc(r, v, 1.0, pr, pv, 0.2, 4, ENG)
    pert = burn_arc(r + 1j * h * np.array([1.0, 0, 0]), v.astype(complex), 1.0, pr, pv, 0.2, 4, ENG)
    fd = (burn_arc(r + np.array([1e-7, 0, 0]), v, 1.0, pr, pv, 0.2, 4, ENG)[1] -
          burn_arc(r - np.array([1e-7, 0, 0]), v, 1.0, pr, pv, 0.2, 4, ENG)[1]) / 2e-7
    assert np.max(np.abs(pert[1].imag / h - fd)) < 1e-6
    assert np.max(np.abs(pert[1].real - base[1])) < 1e-15


def test_coast_arc_zero_length_is_identity():
    r, v, pv, pr = _start("circular-3")
    r1, v1, pr1, pv1 = coast_arc(r, v, pr, pv, 0.0)
    assert np.allclose(np.r_[r1, v1, pr1, pv1], np.r_[r, v, pr, pv], atol=1e-15)


@pytest.mark.parametrize("j2", [0.0, 1.1e-3])
@pytest.mark.parametrize("cplx", [False, True])
def test_compiled_burn_arc_equals_numpy_segments(j2, cplx):
    """arc_kernels.burn_arc_kernel (via burn_arc) against arcs.burn_segment repeated, on a
    batch of perturbed starts, real and complex (the complex-step Jacobian's input)."""
    rng = np.random.default_rng(3)
    eng = Engine(ENG.thrust, ENG.q, j2)
    r, v, pv, pr = _start("circular-20")
    x = [a + 1e-3 * rng.standard_normal((7, 3)) for a in (r, v, pr, pv)]
    d = 0.6 + 0.01 * rng.standard_normal(7)
    m = 1.0 - 0.01 * rng.random(7)
    if cplx:
        x = [a + 1j * 1e-30 * rng.standard_normal(a.shape) for a in x]
    got = burn_arc(x[0], x[1], m, x[2], x[3], d, 5, eng)
    rr, vv, mm, prr, pvv, jt = x[0], x[1], m, x[2], x[3], 0.0
    for _ in range(5):
        rr, vv, mm, prr, pvv, j = burn_segment(rr, vv, mm, prr, pvv, d / 5, eng)
        jt = jt + j
    for a, b in zip(got, (rr, vv, mm, prr, pvv, jt), strict=True):
        assert np.max(np.abs(np.real(a) - np.real(b))) < 1e-13
        assert np.max(np.abs(np.imag(a) - np.imag(b))) < 1e-13 * 1e-30


@pytest.mark.parametrize("dt", [0.01, 0.3, 2.5, 7.0])
@pytest.mark.parametrize("cplx", [False, True])
def test_compiled_coast_arc_equals_kepler_stm(dt, cplx):
    """arc_kernels.coast_arc_kernel (via coast_arc) against kepler.propagate's STM and
    kepler.adjoint_costate, for short (series) to multi-revolution coasts."""
    rng = np.random.default_rng(4)
    r, v, pv, pr = _start("elliptic-5")
    x = [a + 1e-3 * rng.standard_normal((6, 3)) for a in (r, v, pr, pv)]
    d = dt * (1 + 0.01 * rng.standard_normal(6))
    if cplx:
        x = [a + 1j * 1e-30 * rng.standard_normal(a.shape) for a in x]
        d = d + 1j * 1e-30 * rng.standard_normal(6)
    got = coast_arc(x[0], x[1], x[2], x[3], d)
    r1, v1, stm = propagate(x[0], x[1], d)
    want = (r1, v1, *adjoint_costate(stm, x[2], x[3]))
    for a, b in zip(got, want, strict=True):
        scale = max(1.0, np.max(np.abs(np.real(b))))
        assert np.max(np.abs(np.real(a) - np.real(b))) < 1e-12 * scale
        assert np.max(np.abs(np.imag(a) - np.imag(b))) < 1e-12 * scale * 1e-30 * max(1.0, dt)


def test_peak_turn_rate_matches_the_sampled_primer_direction():
    """A primer passing close to zero mid-burn: the closed-form peak turn rate against
    finite differences of the sampled direction (same linear-gravity primer)."""
    from deorbit_guidance.arcs import peak_turn_rate
    r = np.array([1.1, 0.0, 0.0])
    w = 1.1 ** -1.5
    pv = np.array([0.0, 1.0, 0.0])
    t0 = 0.5
    pr = w / np.tan(w * t0) * pv + np.array([0.0, 0.0, 0.02])   # |p_V(t0)| small, not zero
    got = peak_turn_rate(r, pr, pv, 1.0, samples=4001)
    t = np.linspace(0.0, 1.0, 200001)
    p = np.cos(w * t)[:, None] * pv - (np.sin(w * t) / w)[:, None] * pr
    u = p / np.linalg.norm(p, axis=1)[:, None]
    fd = np.max(np.linalg.norm(np.diff(u, axis=0), axis=1) / np.diff(t))
    assert got > 10.0 and abs(got - fd) / fd < 1e-3


def test_segments_for_refines_only_fast_turns():
    from deorbit_guidance.arcs import segments_for
    assert segments_for(1400.0) == segments_for(1400.0, 2.5) == 35
    assert segments_for(1400.0, 5.0) == 70
    assert segments_for(1400.0, 50.0) == 140          # at most 4 times the length rule
    assert segments_for(1400.0, float("inf")) == 140


def test_peak_turn_rate_of_a_primer_through_zero_is_infinite():
    from deorbit_guidance.arcs import peak_turn_rate
    r = np.array([1.1, 0.0, 0.0])
    w = 1.1 ** -1.5
    pv = np.array([0.0, 1.0, 0.0])
    pr = w / np.tan(w * 0.5) * pv                      # p_V(0.5) = 0 exactly at a sample
    assert peak_turn_rate(r, pr, pv, 1.0, samples=3) == float("inf")
