"""One contract for every guidance kind (guidance_protocol.GuidanceBase): the optimal, convex and
Shuttle-style guidance and the test double answer the same members with the same meaning, so
the loops, nodes, replay and Monte Carlo never probe for them."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.guidance import make_guidance
from deorbit_guidance.guidance_protocol import GuidanceBase, GuidanceWrapper
from deorbit_guidance.interfaces import GuidanceOutput, Phase

sys.path.insert(0, str(Path(__file__).parent / "helpers"))
from fake_guidance import FakeGuidance  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KINDS = {"optimal": {}, "convex": {"method": "convex"}, "shuttle": {"mode": "shuttle"}}


def _make(kind):
    if kind == "fake":
        return FakeGuidance(GuidanceConfig())
    return make_guidance(GuidanceConfig(**KINDS[kind]))


def _state(cfg):
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    return r, v, cfg.vehicle.mass_kg


@pytest.mark.parametrize("kind", [*KINDS, "fake"])
def test_before_the_first_plan_every_kind_says_it_has_none(kind):
    g = _make(kind)
    assert isinstance(g, GuidanceBase)
    assert not g.has_plan and g.plan is None and g.first_plan is None and g.target_point is None
    assert g.plan_id == 0 and g.sequence_flown is None and g.committed is None
    assert g.retargets == [] and g.stale_cycles == 0 and g.recoveries == 0
    assert g.will_solve(0.0)                       # the first update plans
    hold = g.hold_answer(0.0)
    assert isinstance(hold, GuidanceOutput) and not hold.valid and hold.reason
    assert g.kept() is None
    s = g.plan_summary()
    assert math.isnan(s["planned_propellant_kg"]) and s["opportunity"] is None and s["retargets"] == 0


@pytest.mark.parametrize("kind", KINDS)
def test_a_bad_state_is_a_fault_output_not_an_exception(kind):
    g = _make(kind)
    r, v, m = _state(g.config)
    out, reason = g.step(0.0, r * 0.5, v, m)       # below the Earth's surface
    assert out is not None and out.phase == Phase.FAULT and not out.valid
    assert reason == out.reason and reason
    assert not g.has_plan


@pytest.mark.parametrize("kind", [*KINDS, "fake"])
def test_step_turns_an_exception_into_a_reason(kind, monkeypatch):
    g = _make(kind)

    def boom(*_):
        raise RuntimeError("injected")
    monkeypatch.setattr(g, "update", boom)
    out, reason = g.step(0.0, [7e6, 0, 0], [0, 7.5e3, 0], 1.0e4)
    assert out is None and reason == "guidance update failed: RuntimeError: injected"


def test_only_the_optimal_guidance_resumes():
    assert {k: _make(k).can_resume for k in [*KINDS, "fake"]} == {
        "optimal": True, "convex": False, "shuttle": False, "fake": False}
    with pytest.raises(NotImplementedError, match="ShuttleGuidance cannot resume"):
        _make("shuttle").resume(object())


def test_a_wrapper_forwards_the_whole_contract():
    inner = FakeGuidance(GuidanceConfig())
    w = GuidanceWrapper(inner)
    r, v, m = _state(inner.config)
    out, _ = w.step(0.0, r, v, m)
    assert inner.calls == 1 and out.valid
    inner.target_point, inner.plan_id, inner.sequence_flown = np.ones(3), 7, "BC"
    assert w.plan_id == 7 and w.sequence_flown == "BC" and np.all(w.target_point == 1.0)
    assert w.config is inner.config and w.can_resume is False and w.has_plan is False
    inner.retargets.append("t = 5 s: injected")
    assert w.plan_summary()["retarget_log"] == ["t = 5 s: injected"]
    # every public member of the contract is forwarded, not inherited from the base's defaults
    members = {n for n in dir(GuidanceBase) if not n.startswith("_")} - {"step", "update"}
    members |= {"config", "plan", "first_plan", "target_point", "plan_id", "sequence_flown", "committed",
                "retargets", "stale_cycles", "recoveries"}
    assert {n for n in members if n not in vars(GuidanceWrapper)} == set()


@pytest.fixture(scope="module")
def planned():
    """Each real kind after its first update from circular-15 (t = 0)."""
    out = {}
    for kind in KINDS:
        g = _make(kind)
        r, v, m = _state(g.config)
        res, reason = g.step(0.0, r, v, m)
        out[kind] = (g, res, reason)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_after_the_first_plan_every_kind_reports_it_alike(planned, kind):
    g, out, reason = planned[kind]
    assert out is not None and out.valid and out.phase != Phase.FAULT, reason
    assert g.has_plan and g.plan_id >= 1 and g.sequence_flown == "CBC"
    assert g.target_point is not None and abs(np.linalg.norm(g.target_point) - 1.0) < 1e-12
    s = g.plan_summary()
    assert s["planned_propellant_kg"] > 0 and s["planned_burn_time_s"] > 0
    assert s["planned_ei_time_s"] > 0 and s["retargets"] == 0
    hold = g.hold_answer(1.0)
    if kind == "shuttle":      # the targeting is no drawable plan: no answer without a solve
        assert g.plan is None and not hold.valid
    else:
        assert hold.valid and hold.plan_id == g.plan_id and g.plan is not None and g.plan.converged
    assert (g.kept() is not None) == g.can_resume


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_a_plan_handed_out_is_not_changed_by_later_cycles(planned, kind):
    """What a guidance keeps between cycles is its own state: the first plan it handed out reads
    the same after three more cycles (on circular-15's leading coast: no re-solve runs there)."""
    from deorbit_guidance.kepler import coast_si
    g, _, _ = planned[kind]
    before = json.dumps(g.first_plan.as_dict(), sort_keys=True, default=str)
    r, v, m = _state(g.config)
    for t in (1.0, 2.0, 3.0):
        rt, vt = coast_si(r, v, t, g.config.profile.mu_m3ps2)
        g.step(t, rt, vt, m)
    assert json.dumps(g.first_plan.as_dict(), sort_keys=True, default=str) == before


def test_no_module_probes_a_guidance_or_a_plan():
    """The contract is called, never probed: no getattr/hasattr on a guidance or a plan object."""
    out = subprocess.run(["grep", "-rnE", r"(getattr|hasattr)\((self\.)?(guidance|g|plan|fp|first_plan|out)\b",
                          "--include=*.py", "deorbit_guidance", "sim_node"],
                         cwd=ROOT, capture_output=True, text=True, check=False)
    assert out.returncode == 1 and out.stdout == "", out.stdout
