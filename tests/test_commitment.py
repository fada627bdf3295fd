"""The guidance keeps its opportunity, says when it re-targets, and says when it flies a stale
plan open loop (guidance.Guidance, issue 26): ROS-free, the planner replaced where the test is
about the cycle's logic."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import deorbit_guidance.guidance as gmod
from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.guidance import RECOVER_AFTER, Guidance
from deorbit_guidance.planning import plan_deorbit
from deorbit_guidance.planning.opportunities import list_opportunities
from deorbit_guidance.restart import KeptPlan
from deorbit_guidance.solution import Plan
from deorbit_guidance.targets import TargetSpec
from sim_node.plant import Plant

CFG = GuidanceConfig(targets=TargetSpec("set3"), sequence="BC")
R, V = get_case("circular-15").state(CFG.profile.mu_m3ps2)
M = CFG.vehicle.mass_kg


@pytest.fixture(scope="module")
def opps():
    return list_opportunities(0.0, R, V, M, CFG)


@pytest.fixture(scope="module")
def first(opps):
    return plan_deorbit(0.0, R, V, M, CFG, opportunity=opps[0])


def test_a_plan_from_scratch_stays_on_the_committed_opportunity(monkeypatch, opps, first):
    asked = []

    def planner(t_s, r, v, m, config, opportunity=None):
        asked.append(opportunity)
        return replace(first) if opportunity in (None, opps[0]) else Plan(False, "x", "BC", "set3", t_s)
    monkeypatch.setattr(gmod, "plan_deorbit", planner)
    g = Guidance(CFG)
    g.update(0.0, R, V, M)
    assert g.committed == opps[0] and g.committed.seed is None and asked == [None]     # kept as data
    g.plan = None                       # e.g. a resume that failed: the next update plans from scratch
    g.update(10.0, R, V, M)
    assert asked == [None, opps[0]] and g.retargets == []


def test_leaving_the_committed_opportunity_is_a_logged_re_target(monkeypatch, opps, first):
    later = replace(first, opportunity=opps[1])

    def planner(t_s, r, v, m, config, opportunity=None):
        if opportunity is None:
            return later if t_s > 0 else replace(first)
        return Plan(False, "its burn no longer meets the EI range window", "BC", "set3", t_s)
    monkeypatch.setattr(gmod, "plan_deorbit", planner)
    g = Guidance(CFG)
    g.update(0.0, R, V, M)
    g.plan = None
    g.update(10.0, R, V, M)
    assert len(g.retargets) == 1 and g.committed == opps[1]
    assert "#0" in g.retargets[0] and "#1" in g.retargets[0] and "EI range window" in g.retargets[0]
    kept = g.kept()
    assert kept.retargets == 1 and kept.committed().index == opps[1].index
    again = KeptPlan.from_dict(kept.to_dict())
    assert again.committed() == kept.committed()


def test_failed_re_solves_are_flown_stale_and_recovered(monkeypatch, first):
    """Every re-solve in the burn fails: the output says the plan is flown open loop and how
    old it is; after RECOVER_AFTER failures the rest of the plan is solved cold from the
    current state (restart.resume_plan) and the guidance flies that."""
    g = Guidance(CFG)
    monkeypatch.setattr(gmod, "plan_deorbit", lambda *a, **k: replace(first))
    g.update(0.0, R, V, M)
    ign = g.manual_end_s
    plant = Plant(R, V, mass_kg=M, mu_m3ps2=CFG.profile.mu_m3ps2)
    plant.advance(ign + 0.5, False, np.array([1.0, 0.0, 0.0]), -1.0)   # into the burn (engine off: the plan is old)

    def failing(*a, **k):
        return Plan(False, "shooting did not converge", "BC", "set3", a[0])
    monkeypatch.setattr(g._solver, "solve", failing)
    outs = []
    for _ in range(RECOVER_AFTER + 1):
        st = plant.state
        out = g.update(st.t_s, st.r_m, st.v_mps, st.mass_kg)
        outs.append(out)
        plant.advance(1.0, out.engine_on, out.direction_eci, out.switch_after_s)
    stale = outs[:RECOVER_AFTER - 1]
    assert all(o.stale_s >= 0 and o.valid and "open loop" in o.reason and "did not converge" in o.reason
               for o in stale)
    assert stale[-1].stale_s > stale[0].stale_s
    assert g.stale_cycles == RECOVER_AFTER - 1
    rec = outs[RECOVER_AFTER - 1]
    assert rec.reason.startswith("recovered") and rec.stale_s < 0 and g.recoveries == 1
