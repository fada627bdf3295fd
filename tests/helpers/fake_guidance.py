"""Test-only stand-in for deorbit_guidance.guidance.Guidance (plumbing tests).

A scripted policy: coast until BURN_START_S, burn retrograde (direction fixed at the burn
start) for BURN_S, then coast to EI. Same update() signature and output fields as the real
Guidance. Run as a guidance node:  python tests/helpers/fake_guidance.py --ros-args ...
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

BURN_START_S = 20.5
BURN_S = 180.25


@dataclass
class FakeOutput:
    engine_on: bool
    direction_eci: np.ndarray
    switch_after_s: float
    valid: bool = True
    phase: int = 2
    converged: bool = True
    reason: str = "fake"
    iterations: int = 0
    solve_time_ms: float = 0.0
    plan_id: int = 1
    arcs: list = field(default_factory=list)
    ei: dict | None = None
    propellant_to_go_kg: float = 0.0
    burn_time_to_go_s: float = 0.0


class FakeGuidance:
    def __init__(self, config=None):
        self.config = config
        self.target_point = None
        self._dir = None
        self.calls = 0

    def update(self, t_s, r_m, v_mps, mass_kg):
        self.calls += 1
        t0, t1 = BURN_START_S, BURN_START_S + BURN_S
        if self._dir is None or t_s < t0:
            self._dir = -np.asarray(v_mps, float) / np.linalg.norm(v_mps)
        d = self._dir
        if t_s + 1.0 <= t0:
            return FakeOutput(False, d, -1.0, phase=2, burn_time_to_go_s=BURN_S)
        if t_s < t0:
            return FakeOutput(False, d, t0 - t_s, phase=2, burn_time_to_go_s=BURN_S)
        if t_s + 1.0 <= t1:
            return FakeOutput(True, d, -1.0, phase=3, burn_time_to_go_s=t1 - t_s)
        if t_s < t1:
            return FakeOutput(True, d, t1 - t_s, phase=3, burn_time_to_go_s=t1 - t_s)
        return FakeOutput(False, d, -1.0, phase=4)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from deorbit_guidance.nodes.guidance_node import main
    sys.exit(main(guidance_factory=FakeGuidance))
