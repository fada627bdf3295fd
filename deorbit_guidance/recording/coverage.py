"""Which of a run's states its bags hold: the measured recording gap (issue 28, no silent gaps).

    coverage(bag_dirs, topic, t_end_s, step_s=1.0) -> dict

A lockstep plant publishes one state every step_s from t = 0 up to the step in which it
reaches EI (t_end_s); `deorbit sim` records them, and with `--respawn` a recorder that dies
is started again on a new bag (BAG.1, ...). The states of the dead recorder's last moments
(its open chunk and reorder window, ~0.6 s of wall time) and those published until its
successor subscribed are in neither bag. This reads the state stamps of every bag (the
complete records of an unfinished MCAP too, repair.complete_messages, without
changing the bag) and names the steps that no bag holds, as ranges of sim seconds; the run's
verdict is then not ok (closed_loop.verdict, key `recording`).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, Iterable, List, Set

from .recorder_node import cdr_stamp_ns
from .repair import complete_messages


def state_steps(bag_dir, topic: str, step_s: float = 1.0) -> Set[int]:
    """The step indices k (header stamp = k * step_s) of the `topic` messages in a bag's
    complete records (an unfinished bag's too). Empty for a bag with no MCAP file."""
    step_ns = step_s * 1e9
    out: Set[int] = set()
    for t, msg in complete_messages(bag_dir):
        if msg is not None and t == topic:
            ns = cdr_stamp_ns(msg.data)
            if ns is not None:
                out.add(int(round(ns / step_ns)))
    return out


def ranges(steps: Iterable[int]) -> List[List[int]]:
    """Sorted integers as [first, last] runs: [1, 2, 3, 7] -> [[1, 3], [7, 7]]."""
    out: List[List[int]] = []
    for k in sorted(set(steps)):
        if out and k == out[-1][1] + 1:
            out[-1][1] = k
        else:
            out.append([k, k])
    return out


def format_ranges(runs: List[List[float]], unit: str = "s") -> str:
    """[[2063, 3793], [3900, 3900]] -> 't = 2063-3793 s, 3900 s'."""
    parts = [f"{a:g}" if a == b else f"{a:g}-{b:g}" for a, b in runs]
    return "t = " + ", ".join(parts) + f" {unit}" if parts else ""


def coverage(bag_dirs: Iterable, topic: str, t_end_s: float, step_s: float = 1.0) -> Dict:
    """What the bags hold of the states at t = 0, step_s, ... < t_end_s: {"states_expected",
    "states_recorded", "states_missing", "missing_s" ([first, last] sim seconds of each gap),
    "per_bag" (states in each bag), "topic"}."""
    n = max(0, int(math.ceil(t_end_s / step_s - 1e-9)))       # the states before EI: k = 0 .. n-1
    expected = set(range(n))
    per_bag: Dict[str, int] = {}
    seen: Set[int] = set()
    for b in bag_dirs:
        ks = state_steps(b, topic, step_s) & expected
        per_bag[str(Path(b))] = len(ks)
        seen |= ks
    missing = expected - seen
    out = {"topic": topic, "states_expected": n, "states_recorded": len(seen),
           "states_missing": len(missing),
           "missing_s": [[a * step_s, b * step_s] for a, b in ranges(missing)],
           "per_bag": per_bag}
    out["reason"] = gap_reason(out) or f"every state recorded ({n} in {len(per_bag)} bag(s))"
    return out


def gap_reason(cov: Dict) -> str:
    """The verdict's line for a recording with a gap ('' without one)."""
    if not cov.get("states_missing"):
        return ""
    return (f"recording gap: {cov['states_missing']} of {cov['states_expected']} states in no bag "
            f"({format_ranges(cov['missing_s'])})")
