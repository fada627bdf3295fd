"""nodes.lifecycle.ManagedNode (issue 27, item 6): the lifecycle services on rclpy's public API;
a transition the current state lacks is refused (success false) and the node lives on; the state
follows the callbacks' results as rclpy's state machine does. In-process, no DDS traffic."""
import sys
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402

from deorbit_guidance.nodes.lifecycle import ManagedNode, TransitionRefused  # noqa: E402
from domains import domain_id  # noqa: E402

pytestmark = pytest.mark.ros


class Probe(ManagedNode):
    configure_returns = TransitionCallbackReturn.SUCCESS

    def __init__(self, **kw):
        self.calls = []
        super().__init__("lifecycle_probe", **kw)

    def on_configure(self, state):
        self.calls.append(("configure", state.label))
        self.during = (self._on_get_state(GetState.Request(), GetState.Response()).current_state.label,
                       change(self, Transition.TRANSITION_CONFIGURE))     # a request meanwhile
        if self.configure_returns == "raise":
            raise RuntimeError("boom")
        return self.configure_returns

    def on_activate(self, state):
        self.calls.append(("activate", state.label))
        return super().on_activate(state)


@pytest.fixture
def node(monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id(73))
    made = []

    def make():
        made.append(Probe(context=ctx))
        return made[-1]
    yield make
    for n in made:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def change(n, tid=0, label=""):
    return n._on_change_state(ChangeState.Request(transition=Transition(id=tid, label=label)),
                              ChangeState.Response()).success


def test_services_drive_the_callbacks_and_refuse_what_the_state_lacks(node):
    n = node()
    assert n.lifecycle_state.id == State.PRIMARY_STATE_UNCONFIGURED
    assert not change(n, Transition.TRANSITION_ACTIVATE)              # not configured yet
    assert change(n, Transition.TRANSITION_CONFIGURE)
    assert change(n, label="activate")
    assert n.calls == [("configure", "unconfigured"), ("activate", "inactive")]
    assert n.during == ("configuring", False)          # a request while configuring: refused
    assert not change(n, Transition.TRANSITION_CONFIGURE)             # configure while active
    assert not change(n, 99)
    got = n._on_get_state(GetState.Request(), GetState.Response()).current_state
    assert (got.id, got.label) == (State.PRIMARY_STATE_ACTIVE, "active")
    avail = n._on_get_available_transitions(GetAvailableTransitions.Request(),
                                            GetAvailableTransitions.Response()).available_transitions
    assert {t.transition.label for t in avail} == {"deactivate", "shutdown"}
    assert change(n, Transition.TRANSITION_DEACTIVATE) and change(n, label="shutdown")
    assert n.lifecycle_state.id == State.PRIMARY_STATE_FINALIZED


def test_failure_goes_back_and_an_error_to_unconfigured(node):
    n = node()
    n.configure_returns = TransitionCallbackReturn.FAILURE
    assert n.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert n.lifecycle_state.id == State.PRIMARY_STATE_UNCONFIGURED
    n.configure_returns = "raise"
    assert not change(n, Transition.TRANSITION_CONFIGURE)
    assert n.lifecycle_state.id == State.PRIMARY_STATE_UNCONFIGURED
    n.configure_returns = TransitionCallbackReturn.SUCCESS
    assert n.trigger_configure() == TransitionCallbackReturn.SUCCESS     # rclpy agrees: a valid transition
    assert n.lifecycle_state.id == State.PRIMARY_STATE_INACTIVE
    with pytest.raises(TransitionRefused, match="does not start from inactive"):
        n.trigger_deactivate()
