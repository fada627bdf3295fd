"""The EI target sets: one registry entry per set, saying which terminal constraints it has and
so what the planner can do with it (targets.py holds the formulas, docs/targets.md the math).

The names are the public values (CLI `--targets`, ROS parameter `targets.set`, JSON, bags). No
other module compares them: each asks the entry (`TargetSpec.set.fixes_range`). Adding a set is
one entry here, its formulas in targets.TerminalConditions (by its `condition`) and its tests.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass


class Condition(enum.Enum):
    """How a set constrains the EI speed and flight-path angle."""
    FUNCTIONS = "functions"    # γ*(Θ), V*(Θ): the targeting functions of the range angle (2 rows)
    RELATION = "relation"      # f(V, γ) = V - a·γ - b = 0 (1 row)
    FIXED = "fixed"            # a fixed speed and γ (2 rows)
    LINE = "line"              # the Shuttle target line v_r = c1 + c2·v_h (1 row)


_ROWS = {Condition.FUNCTIONS: 2, Condition.RELATION: 1, Condition.FIXED: 2, Condition.LINE: 1}


@dataclass(frozen=True)
class TargetSet:
    """One EI target set: the EI radius always, then a zero crossrange, a fixed range angle
    Θ = Θ* and the speed/angle condition, each when the set has it."""
    name: str
    condition: Condition
    zero_crossrange: bool = False      # V·(r × 1_HAC) = 0
    fixes_range: bool = False          # Θ = Θ* (the EI range window cannot pin Θ then)

    @property
    def n_constraints(self) -> int:
        """k, the terminal constraints ψ = 0."""
        return 1 + self.zero_crossrange + self.fixes_range + _ROWS[self.condition]

    @property
    def transversality_rows(self) -> int:
        """6 - k, the multiplier-free transversality conditions."""
        return 6 - self.n_constraints

    @property
    def targeting_functions(self) -> bool:
        """The EI conditions are the targeting functions of the achieved range angle."""
        return self.condition is Condition.FUNCTIONS

    @property
    def uses_site(self) -> bool:
        """The constraints need the targeted landing-site direction."""
        return self.zero_crossrange or self.fixes_range or self.targeting_functions

    @property
    def has_ideal(self) -> bool:
        """A γ*, V* to compare an achieved EI against (TargetSpec.ideal)."""
        return self.condition in (Condition.FUNCTIONS, Condition.FIXED)

    @property
    def ideal_needs_range(self) -> bool:
        """The ideal γ*, V* depend on the achieved range angle."""
        return self.targeting_functions

    @property
    def two_branches(self) -> bool:
        """The burn-start search has two branches of plans (EI conditions that depend on Θ)."""
        return self.targeting_functions

    @property
    def pinnable(self) -> bool:
        """The EI range window may hold Θ_EI (a set that fixes Θ has it held already)."""
        return not self.fixes_range


TARGET_SETS: dict[str, TargetSet] = {s.name: s for s in (
    TargetSet("set1", Condition.FUNCTIONS, zero_crossrange=True),
    TargetSet("set2", Condition.RELATION, zero_crossrange=True, fixes_range=True),
    TargetSet("set3", Condition.FUNCTIONS),
    TargetSet("set4", Condition.RELATION, fixes_range=True),
    TargetSet("set5", Condition.FIXED),
    TargetSet("line", Condition.LINE),
)}
NAMES = tuple(TARGET_SETS)


def target_set(name: str) -> TargetSet:
    """The entry of `name` (ValueError naming the choices otherwise)."""
    try:
        return TARGET_SETS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown target set {name!r}; use one of {', '.join(NAMES)}") from None
