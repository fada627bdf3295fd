"""The convex method's failures in our own words and within its budget (issue 31): a first
plan that runs out of budget or does not converge is exit 1 with one stderr line naming the
reason, no library warning, and the budget ends near its value (Clarabel's own time limit
inside each SOCP, checked between the successive iterations)."""
import time

import pytest

import deorbit_guidance.convex.guidance as convex_guidance
import deorbit_guidance.convex.socp as socp
from deorbit_guidance.cli.main import main

pytestmark = pytest.mark.slow

BUDGET_S = 0.5      # well below the convex first plan of circular-15 (a 4-s budget no longer ran out)
ARGS = ["solve", "--method", "convex", "--case", "circular-15", "--targets", "set3"]


def test_a_budget_limited_convex_solve_exits_1_near_its_budget(monkeypatch, capsys):
    monkeypatch.setattr(convex_guidance, "FIRST_BUDGET_S", BUDGET_S)
    from deorbit_guidance.cases import get_case
    from deorbit_guidance.config import GuidanceConfig
    from deorbit_guidance.convex import ConvexGuidance
    from deorbit_guidance.targets import TargetSpec
    cfg = GuidanceConfig(targets=TargetSpec("set3"), method="convex")
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    ConvexGuidance(cfg).update(0.0, r, v, cfg.vehicle.mass_kg)     # imports, the SOCPs compiled once
    longest = [0.0]
    solve = socp.BurnSOCP.solve

    def timed(self, *a, **k):
        t0 = time.perf_counter()
        try:
            return solve(self, *a, **k)
        finally:
            longest[0] = max(longest[0], time.perf_counter() - t0)
    monkeypatch.setattr(socp.BurnSOCP, "solve", timed)
    g = ConvexGuidance(cfg)
    t = time.perf_counter()
    out = g.update(0.0, r, v, cfg.vehicle.mass_kg)
    took = time.perf_counter() - t
    assert g.first_plan is None and out.reason.startswith("budget exceeded"), out.reason
    # within 10 %, give or take the one SOCP solve the stop-early rule predicts from the last:
    # on a loaded machine (CI's other worker) one solve can take far longer than the one before
    # it (CI once: 4.53 s, the last solve 0.01 s), so the longest solve of this run bounds it
    one_socp = longest[0]
    assert took <= 1.1 * BUDGET_S + one_socp, f"a {BUDGET_S:g}-s budget took {took:.2f} s (longest SOCP {one_socp:.2f} s)"
    rc = main(ARGS)
    err = capsys.readouterr().err
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("deorbit: solve did not converge: budget exceeded"), err


def test_a_valid_request_the_convex_method_cannot_meet_exits_1_with_the_reason(capsys):
    """1,000 kg of propellant on board where the deorbit needs about 2,450: not bad input."""
    rc = main(ARGS + ["--mass", "51000"])
    err = capsys.readouterr().err
    assert rc == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("deorbit: solve did not converge: "), err
    assert "propellant" in lines[0] and "Warning" not in err
