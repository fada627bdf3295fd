"""Test-only stand-in for deorbit_guidance.guidance.Guidance (plumbing tests).

A scripted policy: coast until BURN_START_S, burn retrograde (direction fixed at the burn
start) for BURN_S, then coast to EI. A GuidanceBase (the contract every guidance kind
implements), with no plan to draw or resume. Run as a guidance node:  python tests/helpers/fake_guidance.py --ros-args ...
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from deorbit_guidance.guidance_protocol import GuidanceBase  # noqa: E402
from deorbit_guidance.interfaces import GuidanceOutput, Phase  # noqa: E402

BURN_START_S = 20.5
BURN_S = 180.25


def _out(on, d, switch, phase, burn_to_go=0.0):
    return GuidanceOutput(engine_on=on, direction_eci=d, switch_after_s=switch, valid=True, phase=phase,
                          converged=True, reason="fake", plan_id=1, burn_time_to_go_s=burn_to_go)


class FakeGuidance(GuidanceBase):
    def __init__(self, config=None):
        super().__init__(config)
        self._dir = None
        self.calls = 0

    def update(self, t_s, r_m, v_mps, mass_kg):
        self.calls += 1
        t0, t1 = BURN_START_S, BURN_START_S + BURN_S
        if self._dir is None or t_s < t0:
            self._dir = -np.asarray(v_mps, float) / np.linalg.norm(v_mps)
        d = self._dir
        if t_s + 1.0 <= t0:
            return _out(False, d, -1.0, Phase.COAST, BURN_S)
        if t_s < t0:
            return _out(False, d, t0 - t_s, Phase.COAST, BURN_S)
        if t_s + 1.0 <= t1:
            return _out(True, d, -1.0, Phase.BURN, t1 - t_s)
        if t_s < t1:
            return _out(True, d, t1 - t_s, Phase.BURN, t1 - t_s)
        return _out(False, d, -1.0, Phase.FINAL_COAST)


if __name__ == "__main__":
    from deorbit_guidance.nodes.guidance_node import main
    sys.exit(main(guidance_factory=FakeGuidance))
