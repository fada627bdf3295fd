"""Restart mid-flight (issue 15): a restarted guidance resumes the kept plan (deorbit_guidance.restart).

Quick: the checkpoint round trip and its refusals; a resumed guidance answers the next state as
the original would. Slow: whole in-process flights with the guidance replaced by a fresh one,
resumed from the checkpoint, mid-coast, mid-burn, after the burn and between the burns of BCB."""
import dataclasses
import json

import numpy as np
import pytest

from deorbit_guidance.cases import get_case
from deorbit_guidance.closed_loop import fly
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import Site
from deorbit_guidance.guidance import Guidance
from deorbit_guidance.guidance_protocol import GuidanceWrapper
from deorbit_guidance.interfaces import GuidanceOutput, Phase
from deorbit_guidance.kepler import coast_si
from deorbit_guidance.restart import CheckpointError, KeptPlan, load_checkpoint, save_checkpoint
from deorbit_guidance.targets import TargetSpec

CFG = GuidanceConfig(site=Site("bag-site", 28.615, -120.0), targets=TargetSpec("set3"), sequence="CBC")


@pytest.fixture(scope="module")
def first():
    """A guidance with its first plan at t = 0 of circular-15, and the state."""
    g = Guidance(CFG)
    r, v = get_case("circular-15").state(CFG.profile.mu_m3ps2)
    out = g.update(0.0, r, v, CFG.vehicle.mass_kg)
    assert out.valid
    return g, r, v


def _roundtrip(kept):
    return KeptPlan.from_dict(json.loads(json.dumps(kept.to_dict())))


def test_checkpoint_round_trip_keeps_the_plan(first, tmp_path):
    g, _, _ = first
    kept = g.kept()
    assert kept.sequence == "CBC" and kept.solved is not None and kept.plan_id == 1
    path = tmp_path / "ck.json"
    save_checkpoint(path, kept)
    back = load_checkpoint(path, CFG)
    assert back == kept
    p = back.plan(CFG)
    assert p.converged and np.array_equal(p.solved.z, g.plan.solved.z)
    assert [(a.kind, a.start_s, a.duration_s) for a in p.arcs] == \
        [(a.kind, pytest.approx(a.start_s, abs=1e-9), a.duration_s) for a in g.plan.arcs]
    assert load_checkpoint(tmp_path / "none.json", CFG) is None


def test_checkpoint_refusals(first, tmp_path):
    g, _, _ = first
    path = tmp_path / "ck.json"
    save_checkpoint(path, g.kept())
    other = GuidanceConfig(site=Site("bag-site", 28.615, -110.0), targets=TargetSpec("set3"), sequence="CBC")
    with pytest.raises(CheckpointError, match="another configuration.*site.lon_deg"):
        load_checkpoint(path, other)
    for text, words in (("{", "not JSON"), ("[]", "not a JSON object"), ('{"version": 1}', "malformed"),
                        ('{"version": 9}', "version")):
        path.write_text(text)
        with pytest.raises(CheckpointError, match=words):
            load_checkpoint(path, CFG)
    d = g.kept().to_dict()
    d["target_unit"] = [1.0, 1.0, 0.0]
    with pytest.raises(CheckpointError, match="unit vector"):
        KeptPlan.from_dict(d)
    d = g.kept().to_dict()
    d["arcs"][0][0] = "burn"
    with pytest.raises(CheckpointError, match="end of its sequence"):
        KeptPlan.from_dict(d)
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(CheckpointError):
        load_checkpoint(path, CFG)


def test_remaining_sequence_of_a_kept_plan(first):
    kept = first[0].kept()
    (_, c0, cd), (_, b0, bd), _ = kept.arcs
    assert kept.remaining(c0 + 1) == "CBC" and not kept.burn_started(c0 + 1)
    assert kept.remaining(b0 + 1) == "BC" and kept.burn_started(b0 + 1)
    assert kept.remaining(b0 + bd + 1) == ""


def test_resumed_guidance_answers_as_the_original_would(first):
    g, r, v = first
    kept = _roundtrip(g.kept())
    t1 = 1.0
    r1, v1 = coast_si(r, v, t1, CFG.profile.mu_m3ps2)
    g2 = Guidance(CFG)
    g2.resume(kept)
    a = g2.update(t1, r1, v1, CFG.vehicle.mass_kg)
    b = g.update(t1, r1, v1, CFG.vehicle.mass_kg)
    assert a.valid and a.phase == b.phase and a.engine_on == b.engine_on
    assert np.allclose(a.direction_eci, b.direction_eci) and a.plan_id == b.plan_id
    assert np.allclose([x[2] for x in a.arcs], [x[2] for x in b.arcs])
    assert "resumed plan 1" in a.reason and g2.sequence_flown == "CBC"
    assert np.array_equal(g2.target_point, g.target_point)


def test_a_kept_plan_of_another_flight_is_not_resumed(first, monkeypatch):
    """Kept after this state, or with less mass than the vehicle has: planned from scratch
    (the first plan is stubbed: only the refusal is under test)."""
    g, r, v = first
    monkeypatch.setattr(Guidance, "_first", lambda self, *a: GuidanceOutput(valid=True, reason="first plan"))
    for change in ({"made_s": 100.0}, {"mass_kg": CFG.vehicle.mass_kg - 50.0}):
        g2 = Guidance(CFG)
        g2.resume(dataclasses.replace(g.kept(), **change))
        out = g2.update(1.0, *coast_si(r, v, 1.0, CFG.profile.mu_m3ps2), CFG.vehicle.mass_kg)
        assert out.valid and "not resumed" in out.reason and g2.resumed_from is None


def test_resume_after_the_last_burn_coasts(first):
    g, r, v = first
    kept = g.kept()
    _, b0, bd = kept.arcs[1]
    g2 = Guidance(CFG)
    g2.resume(kept)
    out = g2.update(b0 + bd + 5.0, r, v, CFG.vehicle.mass_kg)   # (the state does not matter: no solve)
    assert out.valid and not out.engine_on and out.phase == Phase.FINAL_COAST


class _Restarted(GuidanceWrapper):
    """A guidance replaced at t >= at_s by a fresh one resumed from a checkpoint round trip
    (what a killed and respawned guidance node does)."""

    def __init__(self, cfg, at_s, cold=False):
        super().__init__(Guidance(cfg))
        self.cfg, self.at_s, self.out, self.cold = cfg, at_s, None, cold

    @property
    def g(self):
        return self.inner

    def update(self, t, r, v, m):
        if self.out is None and t >= self.at_s:
            kept = _roundtrip(self.inner.kept())
            if self.cold:           # no solved problem: the remaining sequence solved cold
                kept = dataclasses.replace(kept, solved=None)
            self.inner = Guidance(self.cfg)
            self.inner.resume(kept)
            self.out = self.inner.update(t, r, v, m)
            return self.out
        return self.inner.update(t, r, v, m)


@pytest.fixture(scope="module")
def nominal_burn_s():
    r, v = get_case("circular-15").state(CFG.profile.mu_m3ps2)
    rep = fly(CFG, r, v, max_time_s=8000.0)
    assert rep["ok"]
    return rep["burn_time_s"]


@pytest.mark.slow
@pytest.mark.parametrize("at_s, phase, cold", [(1424.0, Phase.MANUAL_COAST, False), (2000.0, Phase.COAST, False),
                                               (2082.0, Phase.BURN, False),
                                               (2166.0, Phase.BURN, False), (2300.0, Phase.FINAL_COAST, False),
                                               (2082.0, Phase.BURN, True)])
def test_restart_reaches_ei_within_tolerance(at_s, phase, cold, nominal_burn_s):
    """circular-15: manual coast to 1990 s, burn from 2024 s to 2168 s. Cold (no solved problem kept): the burn in
    progress solved cold toward the kept target point gives the same plan (Bellman)."""
    r, v = get_case("circular-15").state(CFG.profile.mu_m3ps2)
    g = _Restarted(CFG, at_s, cold)
    rep = fly(CFG, r, v, guidance=g, max_time_s=8000.0)
    assert g.out is not None and g.out.phase == phase and g.out.valid
    assert rep["ok"], rep["verdict"]["reasons"]
    assert rep["burn_time_s"] == pytest.approx(nominal_burn_s, abs=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("at_s, ahead", [(250.0, "BCB"), (1400.0, "CB"), (2530.0, "B")])
def test_restart_of_a_two_burn_sequence_mid_burn_and_between_burns(at_s, ahead):
    """circular-22 BCB (the golden bag's): burns at 145-347 s and 2487-2575 s (EI)."""
    cfg = GuidanceConfig.from_params({"site.name": "bag-site", "site.lat_deg": 28.615, "site.lon_deg": 23.0,
                                      "targets.set": "set3", "guidance.sequence": "BCB", "profile.name": "thesis"})
    r, v = get_case("circular-22").state(cfg.profile.mu_m3ps2)
    g = _Restarted(cfg, at_s)
    rep = fly(cfg, r, v, guidance=g, max_time_s=8000.0)
    assert g.out is not None and g.out.valid and f"({ahead} ahead)" in g.out.reason
    assert rep["ok"], rep["verdict"]["reasons"]
