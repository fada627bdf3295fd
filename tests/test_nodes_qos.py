"""nodes.qos: the contract's QosSpec as rclpy profiles (the same the nodes used to spell out)."""
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from deorbit_guidance.interfaces import (
    EI_QOS,
    LOOP_PUBLISHED_QOS,
    RECORDED_EVERY_S,
    RECORDER_WINDOW_S,
    STATE_QOS,
    QosSpec,
)
from deorbit_guidance.nodes.qos import qos_profile

pytestmark = pytest.mark.ros


def test_contract_profiles():
    keep = HistoryPolicy.KEEP_LAST
    assert qos_profile(STATE_QOS) == QoSProfile(history=keep, depth=10,
                                                reliability=ReliabilityPolicy.RELIABLE,
                                                durability=DurabilityPolicy.VOLATILE)
    assert qos_profile(EI_QOS) == QoSProfile(history=keep, depth=1,
                                             reliability=ReliabilityPolicy.RELIABLE,
                                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
    # the loop's publishers keep more than the window a lagging recorder may be behind
    assert qos_profile(LOOP_PUBLISHED_QOS) == QoSProfile(history=keep, depth=256,
                                                         reliability=ReliabilityPolicy.RELIABLE)
    assert LOOP_PUBLISHED_QOS.depth > RECORDER_WINDOW_S + RECORDED_EVERY_S


def test_best_effort_and_depth():
    q = qos_profile(QosSpec(depth=1000, reliable=False))
    assert q.depth == 1000 and q.reliability == ReliabilityPolicy.BEST_EFFORT
    assert q.durability == DurabilityPolicy.VOLATILE


def test_executor_kind_from_the_environment(monkeypatch):
    import pytest

    from deorbit_guidance.nodes.executor import EXECUTOR_ENV, executor_kind
    monkeypatch.delenv(EXECUTOR_ENV, raising=False)
    assert executor_kind() == "events"
    monkeypatch.setenv(EXECUTOR_ENV, "Single")
    assert executor_kind() == "single"
    monkeypatch.setenv(EXECUTOR_ENV, "multi")
    with pytest.raises(ValueError, match="DEORBIT_EXECUTOR"):
        executor_kind()
