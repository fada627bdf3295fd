"""The burn sequences: one registry entry per sequence, saying what it is and what the planner
does with it.

A sequence's name is its arcs in order, B for a burn and C for a coast ("CBC": coast, burn,
coast); the names are the public values (CLI, ROS parameter `guidance.sequence`, JSON, bags).
This module is the only one that reads those letters: every other module asks the entry
(`sequence("CBC").coast_first`) or builds a name from arc kinds (`from_kinds`). Adding a sequence
is one entry in SEQUENCES plus its tests. A name outside the registry that is still a pattern of
B and C (what is left of a flown plan, "C" or "CB") gets a pattern-only entry: its arcs, no
planner capabilities.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

BURN, COAST = "burn", "coast"          # arc kinds, as in Plan.arcs
_LETTER = {BURN: "B", COAST: "C"}
_KIND = {v: k for k, v in _LETTER.items()}
AUTO = "auto"                          # guidance.sequence value: the planner picks among AUTO_CANDIDATES


@dataclass(frozen=True)
class SequenceGuess:
    """Cold-start guess data (guess.reduced_plan): a single-burn sequence is guessed from one
    transfer burn (after the manual coast when `lead_coast`); a two-burn one from lowering
    burns down `perigees` (radius of each intermediate perigee over the reference radius)."""
    lead_coast: bool = False
    perigees: tuple[float, ...] = ()


@dataclass(frozen=True)
class Sequence:
    """One burn/coast sequence and what the planner can do with it."""
    name: str
    configurable: bool = False         # a value of guidance.sequence / --sequence
    auto_rank: int | None = None       # tried by sequence "auto", in increasing rank
    guess: SequenceGuess | None = None  # cold-start guess data; None: not cold-started on its own
    cold_pitches: tuple[float, ...] = ()  # thrust pitches (rad) the cold start retries with (fpa-only guess)
    cold_end: str | None = None        # the cold start's speed continuation may end as this when the
                                       # final coast reaches zero (BC -> B)
    bound: str | None = None           # with no positive final coast found, the plan may be this one on
                                       # the zero-final-coast bound (BCBC -> BCB, degenerate_final_coast)
    seeded: bool = False               # the opportunity model's seed (a BC plan) warm-starts its search
    convex: bool = False               # the convex (SOCP) solver plans it
    cold_fallback: bool = False        # a failed indirect cold start may fall back to the convex plan
    kinds: tuple[str, ...] = field(init=False)
    burns: tuple[bool, ...] = field(init=False)     # per arc: a burn (True) or a coast

    def __post_init__(self):
        if not self.name or any(c not in _KIND for c in self.name):
            raise ValueError(f"bad sequence {self.name!r}: a non-empty string of B (burn) and C (coast)")
        object.__setattr__(self, "kinds", tuple(_KIND[c] for c in self.name))
        object.__setattr__(self, "burns", tuple(k == BURN for k in self.kinds))

    @property
    def n_arcs(self) -> int:
        return len(self.kinds)

    @property
    def n_burns(self) -> int:
        return sum(self.burns)

    @property
    def coast_first(self) -> bool:
        """Starts with a coast before the first burn (the manual coast, solved outside)."""
        return self.n_arcs > 1 and self.kinds[0] == COAST

    @property
    def starts_with_burn(self) -> bool:
        return self.kinds[0] == BURN

    @property
    def ends_with_burn(self) -> bool:
        """The last burn ends at EI (no final coast)."""
        return self.kinds[-1] == BURN

    @property
    def ends_with_coast(self) -> bool:
        return self.kinds[-1] == COAST

    @property
    def inner(self) -> str:
        """The name without a leading coast (what the shooting solves)."""
        return self.name[1:] if self.coast_first else self.name

    @property
    def with_final_coast(self) -> str:
        """The name with a final coast (itself when it has one)."""
        return self.name if self.ends_with_coast else self.name + _LETTER[COAST]

    @property
    def auto_candidate(self) -> bool:
        return self.auto_rank is not None

    def is_burn(self, arc: int) -> bool:
        """Arc `arc` (0-based; False past the end) is a burn."""
        return 0 <= arc < self.n_arcs and self.burns[arc]

    def is_tail_of(self, name: str) -> bool:
        """This sequence is what is left of `name` once some of its leading arcs are flown."""
        return name.endswith(self.name)


SEQUENCES: dict[str, Sequence] = {s.name: s for s in (
    Sequence("BC", configurable=True, auto_rank=1, guess=SequenceGuess(), cold_pitches=(0.0, 0.15, -0.15),
             cold_end="B", convex=True, cold_fallback=True, seeded=True),
    Sequence("CBC", configurable=True, auto_rank=0, guess=SequenceGuess(lead_coast=True), convex=True,
             seeded=True),
    Sequence("BCB", configurable=True, auto_rank=2, guess=SequenceGuess(perigees=(1.012, 1.006, 1.0))),
    Sequence("BCBC", configurable=True, auto_rank=3, guess=SequenceGuess(perigees=(1.035, 1.027, 1.02, 1.012)),
             bound="BCB"),
    Sequence("B"),                     # BC's zero-final-coast bound: solved, never configured
)}
NAMES = tuple(n for n, s in SEQUENCES.items() if s.configurable)       # shooting.SEQUENCES
CHOICES = NAMES + (AUTO,)                                               # config.SEQUENCE_CHOICES
AUTO_CANDIDATES = tuple(sorted((n for n, s in SEQUENCES.items() if s.auto_candidate),
                               key=lambda n: SEQUENCES[n].auto_rank or 0))


@lru_cache(maxsize=256)
def sequence(name: str) -> Sequence:
    """The entry of `name`: the registered one, else a pattern-only entry of its arcs
    (ValueError when it is no pattern of B and C; "auto" is a choice, not a sequence)."""
    if name in SEQUENCES:
        return SEQUENCES[name]
    if not isinstance(name, str):
        raise ValueError(f"bad sequence {name!r}: a string of B (burn) and C (coast)")
    return Sequence(name)


def is_sequence(name) -> bool:
    """`name` is a sequence name (registered or a pattern of B and C)."""
    try:
        sequence(name)
    except (ValueError, TypeError):
        return False
    return True


def is_auto(name: str) -> bool:
    """`guidance.sequence` asks the planner to pick the sequence (planning.plan_auto)."""
    return name == AUTO


def from_kinds(kinds, need_burn: bool = False) -> str:
    """The name of the arcs `kinds` ("burn"/"coast"); "" for no arcs, or with `need_burn` for
    arcs without a burn."""
    name = "".join(_LETTER[k] for k in kinds)
    return "" if need_burn and _LETTER[BURN] not in name else name


def kind_of(letter: str) -> str:
    """The arc kind of one letter of a name."""
    return _KIND[letter]
