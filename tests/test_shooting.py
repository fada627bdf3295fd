"""Shooting system: exact Jacobian vs finite differences; BC converges; layout counts."""
import numpy as np
import pytest

from deorbit_guidance.cases import CASES
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.planning import Solver
from deorbit_guidance.shooting import ShootingProblem
from deorbit_guidance.targets import TargetSpec


@pytest.fixture(scope="module")
def solved():
    cfg = GuidanceConfig(targets=TargetSpec("set5"), sequence="BC")
    r, v = CASES["circular-5"].state(cfg.profile.mu_m3ps2)
    plan = Solver(cfg, "BC", None).solve(0.0, r, v, cfg.vehicle.mass_kg)
    return plan


@pytest.mark.parametrize("seq,n", [("BC", 20), ("CBC", 33), ("BCB", 33), ("BCBC", 46)])
def test_unknown_count_is_13_n_minus_1_plus_7(seq, n):
    p = ShootingProblem(np.ones(3), np.ones(3), 1.0, None, seq, None, [1] * len(seq))
    assert p.n == n


def test_jacobian_matches_central_differences(solved):
    inner = solved._inner
    from deorbit_guidance.targets import TerminalConditions
    term = TerminalConditions(TargetSpec("set5"), inner.scales.velocity_mps)
    prob = ShootingProblem(inner.r0, inner.v0, inner.m0, inner.eng, inner.seq, term, inner.n_seg)
    z = inner.z + 1e-3 * np.random.default_rng(0).normal(size=inner.z.size)   # off the root
    F, J = prob.jacobian(z)
    assert np.max(np.abs(F - prob.residual(z))) < 1e-15
    fd = np.zeros_like(J)
    for j in range(z.size):
        e = np.zeros(z.size)
        e[j] = 1e-7
        fd[:, j] = (prob.residual(z + e) - prob.residual(z - e)) / 2e-7
    assert np.max(np.abs(J - fd)) < 1e-6 * max(1.0, np.max(np.abs(J)))


def test_bc_solution_meets_the_targets(solved):
    assert solved.converged, solved.reason
    assert abs(solved.ei["altitude_m"] - 120e3) < 10.0
    assert abs(solved.ei["fpa_deg"] + 1.0) < 1e-3
    assert abs(solved.ei["speed_mps"] - 7879.5) < 0.1
    assert 250.0 < solved.burn_time_s < 300.0


def test_arcs_read_back_is_not_changed_by_the_callers_buffer(solved):
    """The last real evaluation is reused when the plan is read back; MINPACK reuses its x
    buffer between calls, so the reused arcs must not be views of the caller's z."""
    inner = solved._inner
    from deorbit_guidance.targets import TerminalConditions
    term = TerminalConditions(TargetSpec("set5"), inner.scales.velocity_mps)
    prob = ShootingProblem(inner.r0, inner.v0, inner.m0, inner.eng, inner.seq, term, inner.n_seg)
    buf = inner.z.copy()
    want = prob.arcs(buf.copy())[0][1].r.copy()
    ShootingProblem._last = (None, None)
    prob.arcs(buf)
    saved = buf.copy()
    buf[:] = 0.0                                       # the caller reuses its buffer
    got = prob.arcs(saved)[0][1].r
    assert np.array_equal(got, want)
