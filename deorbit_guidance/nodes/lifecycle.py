"""A managed (lifecycle) node on rclpy's public API only.

rclpy's LifecycleNode serves the lifecycle_msgs services itself, and its change_state service
lets the state machine's error for a transition the current state does not have (configure
while active) raise out of the service callback, which stops the node's executor; the only
way to catch that was to override the name-mangled `_LifecycleNodeMixin__on_change_state`
and catch `rclpy.impl`'s RCLError. ManagedNode instead creates the node with the public
`enable_communication_interface=False` and serves the same services itself
(`<node>/change_state`, `get_state`, `get_available_states`, `get_available_transitions`,
`get_transition_graph`, and the `<node>/transition_event` topic) through the public
`trigger_*` methods: a transition the current state lacks is refused with success false, the
node lives on. The callbacks (on_configure, ...) are rclpy's, unchanged.

rclpy has no public getter of the current state, so ManagedNode follows it from the
callbacks' results as rclpy's state machine moves: SUCCESS to the transition's goal, FAILURE
back to the start, ERROR (or a callback that raised) through on_error to unconfigured
(on_error here returns SUCCESS, as rclpy's; a subclass must keep that). Every transition must
go through ManagedNode (trigger_* or the service), which both do.
"""
from __future__ import annotations

import threading

from lifecycle_msgs.msg import State, Transition, TransitionDescription, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

T, S = Transition, State
LABELS = {S.PRIMARY_STATE_UNCONFIGURED: "unconfigured", S.PRIMARY_STATE_INACTIVE: "inactive",
          S.PRIMARY_STATE_ACTIVE: "active", S.PRIMARY_STATE_FINALIZED: "finalized",
          S.TRANSITION_STATE_CONFIGURING: "configuring", S.TRANSITION_STATE_CLEANINGUP: "cleaningup",
          S.TRANSITION_STATE_SHUTTINGDOWN: "shuttingdown", S.TRANSITION_STATE_ACTIVATING: "activating",
          S.TRANSITION_STATE_DEACTIVATING: "deactivating"}
# transition id -> (label, start state, goal state, the state while its callback runs), as
# rcl_lifecycle's default state machine
TRANSITIONS = {
    T.TRANSITION_CONFIGURE: ("configure", S.PRIMARY_STATE_UNCONFIGURED, S.PRIMARY_STATE_INACTIVE,
                             S.TRANSITION_STATE_CONFIGURING),
    T.TRANSITION_CLEANUP: ("cleanup", S.PRIMARY_STATE_INACTIVE, S.PRIMARY_STATE_UNCONFIGURED,
                           S.TRANSITION_STATE_CLEANINGUP),
    T.TRANSITION_ACTIVATE: ("activate", S.PRIMARY_STATE_INACTIVE, S.PRIMARY_STATE_ACTIVE,
                            S.TRANSITION_STATE_ACTIVATING),
    T.TRANSITION_DEACTIVATE: ("deactivate", S.PRIMARY_STATE_ACTIVE, S.PRIMARY_STATE_INACTIVE,
                              S.TRANSITION_STATE_DEACTIVATING),
    T.TRANSITION_UNCONFIGURED_SHUTDOWN: ("shutdown", S.PRIMARY_STATE_UNCONFIGURED, S.PRIMARY_STATE_FINALIZED,
                                         S.TRANSITION_STATE_SHUTTINGDOWN),
    T.TRANSITION_INACTIVE_SHUTDOWN: ("shutdown", S.PRIMARY_STATE_INACTIVE, S.PRIMARY_STATE_FINALIZED,
                                     S.TRANSITION_STATE_SHUTTINGDOWN),
    T.TRANSITION_ACTIVE_SHUTDOWN: ("shutdown", S.PRIMARY_STATE_ACTIVE, S.PRIMARY_STATE_FINALIZED,
                                   S.TRANSITION_STATE_SHUTTINGDOWN),
}


class TransitionRefused(RuntimeError):
    """The transition asked for does not start from the node's current state."""


def _state(state_id: int) -> State:
    return State(id=state_id, label=LABELS[state_id])


def _description(tid: int) -> TransitionDescription:
    label, start, goal, _ = TRANSITIONS[tid]
    return TransitionDescription(transition=Transition(id=tid, label=label), start_state=_state(start),
                                 goal_state=_state(goal))


class ManagedNode(LifecycleNode):
    """A LifecycleNode whose lifecycle services refuse an impossible transition (success
    false) instead of stopping the node; see the module docstring."""

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, enable_communication_interface=False, **kwargs)
        self._lifecycle_state = S.PRIMARY_STATE_UNCONFIGURED
        self._lifecycle_lock = threading.Lock()     # a multi-threaded executor's two requests
        self._transition_pub = self.create_publisher(TransitionEvent, "~/transition_event", 10)
        self.create_service(ChangeState, "~/change_state", self._on_change_state)
        self.create_service(GetState, "~/get_state", self._on_get_state)
        self.create_service(GetAvailableStates, "~/get_available_states", self._on_get_available_states)
        self.create_service(GetAvailableTransitions, "~/get_available_transitions",
                            self._on_get_available_transitions)
        self.create_service(GetAvailableTransitions, "~/get_transition_graph", self._on_get_transition_graph)

    @property
    def lifecycle_state(self) -> State:
        """The current primary state (lifecycle_msgs/State)."""
        return _state(self._lifecycle_state)

    # --- transitions (public rclpy API underneath) ---------------------------------------------
    def trigger_configure(self):
        return self._transition(T.TRANSITION_CONFIGURE, super().trigger_configure)

    def trigger_cleanup(self):
        return self._transition(T.TRANSITION_CLEANUP, super().trigger_cleanup)

    def trigger_activate(self):
        return self._transition(T.TRANSITION_ACTIVATE, super().trigger_activate)

    def trigger_deactivate(self):
        return self._transition(T.TRANSITION_DEACTIVATE, super().trigger_deactivate)

    def trigger_shutdown(self):
        tid = next((t for t, (label, start, _, _) in TRANSITIONS.items()
                    if label == "shutdown" and start == self._lifecycle_state), None)
        if tid is None:
            raise TransitionRefused(f"no shutdown from {LABELS[self._lifecycle_state]}")
        return self._transition(tid, super().trigger_shutdown)

    def on_error(self, state) -> TransitionCallbackReturn:
        return TransitionCallbackReturn.SUCCESS          # to unconfigured (see the module docstring)

    def _transition(self, tid: int, trigger) -> TransitionCallbackReturn:
        """Run one transition from the state it starts at (TransitionRefused otherwise; while it
        runs the state is its transition state, so a request meanwhile is refused too)."""
        label, start, goal, during = TRANSITIONS[tid]
        with self._lifecycle_lock:
            if start != self._lifecycle_state:
                raise TransitionRefused(f"transition {label} ({tid}) does not start from "
                                        f"{LABELS[self._lifecycle_state]}")
            self._lifecycle_state = during
        try:
            ret = trigger()
        except BaseException:
            self._lifecycle_state = start        # rclpy refused it before any callback ran
            raise
        self._lifecycle_state = {TransitionCallbackReturn.SUCCESS: goal,
                                 TransitionCallbackReturn.FAILURE: start}.get(ret, S.PRIMARY_STATE_UNCONFIGURED)
        self._transition_pub.publish(TransitionEvent(
            timestamp=self.get_clock().now().nanoseconds, transition=Transition(id=tid, label=label),
            start_state=_state(start), goal_state=_state(self._lifecycle_state)))
        return ret

    def _by_request(self, transition: Transition) -> int | None:
        """The transition id a request names (by id, or by label from the current state)."""
        if transition.label:
            return next((t for t, (label, start, _, _) in TRANSITIONS.items()
                         if label == transition.label and start == self._lifecycle_state), None)
        return transition.id if transition.id in TRANSITIONS else None

    # --- the lifecycle_msgs services ------------------------------------------------------------
    def _on_change_state(self, req, resp):
        tid = self._by_request(req.transition)
        triggers = {T.TRANSITION_CONFIGURE: self.trigger_configure, T.TRANSITION_CLEANUP: self.trigger_cleanup,
                    T.TRANSITION_ACTIVATE: self.trigger_activate, T.TRANSITION_DEACTIVATE: self.trigger_deactivate}
        if tid is None or TRANSITIONS[tid][1] != self._lifecycle_state:
            self.get_logger().warn(f"lifecycle transition {req.transition.id} {req.transition.label!r} refused: "
                                   f"not available in state {LABELS[self._lifecycle_state]}")
            resp.success = False
            return resp
        try:
            ret = triggers.get(tid, self.trigger_shutdown)()
        except TransitionRefused as exc:             # another request got there first
            self.get_logger().warn(f"lifecycle transition refused: {exc}")
            resp.success = False
            return resp
        resp.success = ret == TransitionCallbackReturn.SUCCESS
        return resp

    def _on_get_state(self, req, resp):
        resp.current_state = self.lifecycle_state
        return resp

    def _on_get_available_states(self, req, resp):
        resp.available_states = [_state(s) for s in LABELS]       # primary and transition states
        return resp

    def _on_get_available_transitions(self, req, resp):
        resp.available_transitions = [_description(t) for t, (_, start, _, _) in TRANSITIONS.items()
                                      if start == self._lifecycle_state]
        return resp

    def _on_get_transition_graph(self, req, resp):
        resp.available_transitions = [_description(t) for t in TRANSITIONS]
        return resp
