"""Compute budgets: every solve runs against an iteration cap and a wall-clock watchdog.

A `Budget` is made once per top-level request (the first plan, one re-solve) and passed
down; the Newton, Powell and Levenberg-Marquardt loops, the continuation and the outer
searches `charge()` it per Jacobian or per step, and it raises `BudgetExceeded` once either
limit is passed. The iteration cap is the budget that decides: the same request stops at
the same point on any machine under any load. The wall-clock limit is only a watchdog: its
expiry raises `WatchdogExpired`, a fault the entry points report as such (Plan.watchdog),
never a quietly different plan. The entry points (Solver.solve, plan_deorbit, plan_auto)
catch both and return a not-converged plan whose reason starts with "budget exceeded" or
"watchdog", so no input can make a solve run past its budget (no project imports: layer 0).
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

# (the defaults per request live in GuidanceLimits: first_plan_*, resolve_*)


class BudgetExceeded(Exception):
    """A solve ran out of its iteration budget, or its watchdog fired (message says which)."""


class WatchdogExpired(BudgetExceeded):
    """A solve ran past its wall-clock limit: a fault (the machine, not the problem), so the
    request fails as a whole instead of returning what the search had found by then."""


@dataclass
class Budget:
    """Iteration cap and watchdog deadline (`clock`, monotonic) of one request; sticky once
    exceeded."""
    wall_s: float = math.inf
    max_iterations: float = math.inf
    label: str = "solve"
    iterations: int = 0
    clock: Callable[[], float] = field(default=time.monotonic, repr=False)
    started: float = math.nan
    exceeded: str = ""
    watchdog_fired: bool = False

    def __post_init__(self):
        for name in ("wall_s", "max_iterations"):
            val = float(getattr(self, name))
            if not (val > 0.0) or math.isnan(val):
                raise ValueError(f"budget {name} must be > 0, got {val!r}")
        if math.isnan(self.started):
            self.started = self.clock()

    @property
    def deadline(self) -> float:
        return self.started + self.wall_s

    @property
    def elapsed_s(self) -> float:
        return self.clock() - self.started

    def remaining_s(self) -> float:
        """Time left before the watchdog fires."""
        return self.deadline - self.clock()

    def remaining_iterations(self) -> float:
        return self.max_iterations - self.iterations

    def check(self) -> None:
        """Raise BudgetExceeded past the iteration cap, WatchdogExpired past the deadline."""
        if not self.exceeded:
            if self.iterations > self.max_iterations:
                self.exceeded = (f"budget exceeded: {self.label} used more than "
                                 f"{self.max_iterations:.0f} iterations")
            elif self.clock() > self.deadline:
                self._fire()
        if self.exceeded:
            raise (WatchdogExpired if self.watchdog_fired else BudgetExceeded)(self.exceeded)

    def _fire(self) -> None:
        self.watchdog_fired = True
        self.exceeded = (f"watchdog: {self.label} ran past its {self.wall_s:g} s wall-clock limit "
                         f"after {self.iterations} iterations (a fault of the computer, not the plan)")

    def charge(self, n: int = 1) -> None:
        """Count n iterations (Jacobians, corrector steps) and check both limits."""
        self.iterations += int(n)
        self.check()

    def watch(self) -> None:
        """Check the watchdog only: raise WatchdogExpired past the deadline (or once it has
        fired). Neither counts nor checks iterations, so work outside the counted iterations
        (an uncounted continuation, see WatchOnly) can be stopped on time without changing
        what the iteration cap decides when the watchdog does not fire."""
        if not self.exceeded and self.clock() > self.deadline:
            self._fire()
        if self.watchdog_fired:
            raise WatchdogExpired(self.exceeded)


class WatchOnly:
    """A budget's watchdog alone, for a ShootingProblem / Context whose Jacobians are not
    part of the request's iteration count (the solver's continuations in the EI range pin,
    the held final coast and the burn-time slope): check() and charge() only watch(). Their
    Jacobians then stop within one residual of the deadline (issue 29: a solve ends within
    50 ms of its wall budget), and the counted iterations, which decide the plan, are the
    same as without it."""

    def __init__(self, budget: Budget):
        self.budget = budget

    def check(self) -> None:
        self.budget.watch()

    def charge(self, n: int = 1) -> None:
        self.budget.watch()


def watch_only(budget: Budget | None) -> WatchOnly | None:
    """WatchOnly(budget), None for None."""
    return None if budget is None else WatchOnly(budget)


def check(budget: Budget | None, n: int = 0) -> None:
    """Charge `budget` n iterations and check it (no-op for None)."""
    if budget is not None:
        budget.charge(n)


def unlimited() -> Budget:
    return Budget(label="unbounded solve")
