"""The DDS fault hooks (issue 15): the state fault relay, the launcher's fault options, and the
guidance node's checkpoint (what a respawned node resumes)."""
import json

import pytest

from deorbit_guidance.cli.sim import parse_fault, parse_state_fault
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.errors import UsageError
from deorbit_guidance.restart import KeptPlan, fingerprint, save_checkpoint
from domains import domain_id


def test_state_fault_options():
    assert parse_state_fault("") == []
    assert parse_state_fault("drop=0.1,seed=15") == ["--drop", "0.1", "--seed", "15"]
    assert parse_state_fault("delay=0.2") == ["--delay-s", "0.2"]
    assert parse_state_fault("dup, reorder") == ["--duplicate", "--reorder"]
    for bad in ("drop=1", "drop=-0.1", "delay=11", "dup=2", "late", "seed=x", "drop=nan"):
        with pytest.raises(UsageError, match="state-fault"):
            parse_state_fault(bad)
    assert parse_fault("killrec@2082") == ("killrec", 2082.0, 0.0)
    assert parse_fault("stoprec@2082:3") == ("stoprec", 2082.0, 3.0)
    with pytest.raises(UsageError, match="stoprec@SIM_S:WALL_S"):
        parse_fault("pause@2082")


class _Pub:
    def __init__(self):
        self.sent = []

    def publish(self, m):
        self.sent.append(m)


@pytest.fixture
def relay(monkeypatch, tmp_path):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context

    from sim_node.fault_relay import FaultRelay
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id(47))
    made = []

    def make(**kw):
        n = FaultRelay(context=ctx, **kw)
        n.pub = _Pub()
        made.append(n)
        return n
    yield make
    for n in made:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _states(n):
    from deorbit_msgs.msg import VehicleState
    out = []
    for k in range(n):
        m = VehicleState()
        m.sequence = k
        out.append(m)
    return out


@pytest.mark.ros
def test_relay_drops_a_seeded_tenth(relay):
    r = relay(drop=0.1, seed=15)
    for m in _states(2000):
        r._on_state(m)
    assert r.received == 2000 and 150 < r.dropped < 250 and r.sent == 2000 - r.dropped
    again = relay(drop=0.1, seed=15)
    for m in _states(2000):
        again._on_state(m)
    assert [m.sequence for m in again.pub.sent] == [m.sequence for m in r.pub.sent]


@pytest.mark.ros
def test_relay_duplicates_and_reorders(relay):
    r = relay(duplicate=True, reorder=True)
    for m in _states(3):
        r._on_state(m)
    assert [m.sequence for m in r.pub.sent] == [0, 0, 1, 1, 0, 2, 2, 1]


@pytest.mark.ros
def test_relay_delays(relay):
    import time
    r = relay(delay_s=0.2)
    (m,) = _states(1)
    r._on_state(m)
    assert r.pub.sent == [] and 0.0 < r.next_due_s() <= 0.2
    time.sleep(0.21)
    r.flush()
    assert r.pub.sent == [m] and r.next_due_s() is None


def _kept(config):
    return KeptPlan((1.0, 0.0, 0.0), "CBC", (("coast", 10.0, 5.0), ("burn", 15.0, 100.0), ("coast", 115.0, 900.0)),
                    7, 10.0, None, fingerprint(config))


@pytest.mark.ros
def test_guidance_node_resumes_its_checkpoint(monkeypatch, tmp_path):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from deorbit_guidance.guidance import Guidance
    from deorbit_guidance.nodes.guidance_node import GuidanceNode
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    cfg = GuidanceConfig()
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    save_checkpoint(good, _kept(cfg))
    bad.write_text(json.dumps({**_kept(cfg).to_dict(), "config": {"site.name": "elsewhere"}}))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id(47))
    try:
        nodes = {}
        for name, path in (("good", good), ("bad", bad), ("none", tmp_path / "missing.json")):
            nodes[name] = GuidanceNode(guidance_factory=Guidance, context=ctx,
                                       parameter_overrides=[Parameter("checkpoint_path", value=str(path))])
        assert nodes["good"].guidance._kept == _kept(cfg)
        assert nodes["bad"].guidance._kept is None and nodes["none"].guidance._kept is None
        for n in nodes.values():
            n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
