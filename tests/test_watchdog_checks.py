"""The watchdog is checked where a solve can run long (issue 29: a solve stops within 50 ms of
its wall budget): also inside the solver's continuations that are not part of the iteration
count (the EI range pin, the held final coast, the burn-time slope: budget.WatchOnly), without
changing what the counted iterations decide."""
import math
import time

import pytest

from deorbit_guidance import shooting
from deorbit_guidance.budget import Budget, BudgetExceeded, WatchdogExpired, watch_only
from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.planning import plan_deorbit
from deorbit_guidance.planning import solver as solver_mod

SITE = {"site.name": "custom", "site.lat_deg": 28.615, "site.lon_deg": -120.0}


class Clock:
    """A monotonic clock that can be sent past a budget's deadline."""
    def __init__(self):
        self.offset = 0.0

    def __call__(self):
        return time.monotonic() + self.offset


def test_watch_fires_only_on_the_deadline_and_counts_nothing():
    clk = Clock()
    b = Budget(10.0, 3, "t", clock=clk)
    b.iterations = 5                      # past the cap: watch() is not the iteration budget
    b.watch()
    w = watch_only(b)
    w.charge(7)
    w.check()
    assert b.iterations == 5 and not b.exceeded
    clk.offset = 11.0
    with pytest.raises(WatchdogExpired):
        w.check()
    assert b.watchdog_fired and b.exceeded.startswith("watchdog")
    with pytest.raises(WatchdogExpired):      # sticky
        b.watch()
    assert watch_only(None) is None
    b2 = Budget(10.0, 3, "t")
    b2.iterations = 9
    with pytest.raises(BudgetExceeded):
        b2.check()
    b2.watch()                                # an iteration overrun is not the watchdog's


def test_watchdog_expiring_inside_the_ei_range_pin_stops_the_solve_at_its_next_residual(monkeypatch):
    """The deadline passes as the outer loop enters Solver.pin_range (its continuation's
    Jacobians are not counted): the request fails as a watchdog fault at the next residual,
    instead of finishing the continuation first (before: its 14 further batched residuals here;
    measured up to 0.76 s between two checks in a J2-aware first plan, circular-15)."""
    cfg = GuidanceConfig.from_params(SITE)
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    clk = Clock()
    seen = {"pins": 0, "after": 0}
    orig_pin, orig_res = solver_mod.Solver.pin_range, shooting.ShootingProblem.residual

    def pin_range(self, *a, **k):
        seen["pins"] += 1
        clk.offset = 1e6                  # the deadline has passed
        return orig_pin(self, *a, **k)

    def residual(self, z):
        if clk.offset:
            seen["after"] += 1
        return orig_res(self, z)

    monkeypatch.setattr(solver_mod.Solver, "pin_range", pin_range)
    monkeypatch.setattr(shooting.ShootingProblem, "residual", residual)
    budget = Budget(60.0, math.inf, "the first plan", clock=clk)
    plan = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg, budget=budget)
    assert seen["pins"] == 1
    assert not plan.converged and plan.watchdog and plan.reason.startswith("watchdog"), plan.reason
    assert seen["after"] <= 1, seen             # the first residual after the deadline raised
