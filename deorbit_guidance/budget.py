"""Compute budgets: every solve runs against a wall-clock deadline and an iteration cap.

A `Budget` is made once per top-level request (the first plan, one re-solve) and passed
down; the Newton, Powell and Levenberg-Marquardt loops, the continuation and the outer
searches `charge()` it per Jacobian or per step, and it raises `BudgetExceeded` once either
limit is passed. The entry points (Solver.solve, plan_deorbit, plan_auto) catch it and
return a not-converged plan whose reason starts with "budget exceeded", so no input can
make a solve run past its budget (no project imports: layer 0).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

# (the defaults per request live in GuidanceLimits: first_plan_*, resolve_*)


class BudgetExceeded(Exception):
    """A solve ran out of its wall-clock time or iteration budget (message says which)."""


@dataclass
class Budget:
    """Deadline (monotonic clock) and iteration cap of one request; sticky once exceeded."""
    wall_s: float = math.inf
    max_iterations: float = math.inf
    label: str = "solve"
    iterations: int = 0
    started: float = field(default_factory=time.monotonic)
    exceeded: str = ""

    def __post_init__(self):
        for name in ("wall_s", "max_iterations"):
            val = float(getattr(self, name))
            if not (val > 0.0) or math.isnan(val):
                raise ValueError(f"budget {name} must be > 0, got {val!r}")

    @property
    def deadline(self) -> float:
        return self.started + self.wall_s

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self.started

    def remaining_s(self) -> float:
        return self.deadline - time.monotonic()

    def check(self) -> None:
        """Raise BudgetExceeded if the deadline or the iteration cap has been passed."""
        if not self.exceeded:
            if self.iterations > self.max_iterations:
                self.exceeded = (f"budget exceeded: {self.label} used more than "
                                 f"{self.max_iterations:.0f} iterations")
            elif time.monotonic() > self.deadline:
                self.exceeded = (f"budget exceeded: {self.label} ran past its "
                                 f"{self.wall_s:g} s wall-clock budget")
        if self.exceeded:
            raise BudgetExceeded(self.exceeded)

    def charge(self, n: int = 1) -> None:
        """Count n iterations (Jacobians, corrector steps) and check both limits."""
        self.iterations += int(n)
        self.check()


def check(budget: Budget | None, n: int = 0) -> None:
    """Charge `budget` n iterations and check it (no-op for None)."""
    if budget is not None:
        budget.charge(n)


def unlimited() -> Budget:
    return Budget(label="unbounded solve")
