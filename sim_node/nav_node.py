"""ROS 2 navigation node: the plant's true state in, the navigated state the guidance sees out.

Subscribes `true_state_topic` (default deorbit/true_state: start the sim node with
`-r deorbit/vehicle_state:=deorbit/true_state`) and publishes the contract's state topic
(deorbit/vehicle_state) with the same header, engine flag and thrust, and the position,
velocity and mass of `sim_node.navigation.Navigation.measure` - the model `deorbit montecarlo`
runs in-process, built from the same dispersion YAML and run seed, so both give the same
navigated states. A state is published only once `min_subscribers` subscribers (guidance,
recorder) have matched, so none of them misses the first state (states are buffered meanwhile).

    python -m sim_node.nav_node --ros-args -p dispersions.file:=config/dispersions.yaml \
        -p dispersions.seed:="'1234'"
"""
from __future__ import annotations

import sys
from collections import deque

import rclpy
from deorbit_msgs.msg import VehicleState
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from deorbit_guidance import interfaces
from deorbit_guidance.interfaces import STATE_TOPIC, stamp_to_s
from deorbit_guidance.nodes.executor import spin_until_shutdown
from deorbit_guidance.nodes.qos import qos_profile

from .dispersions import DispersionError, draw, load_spec
from .errors import ParameterError
from .navigation import Navigation

TRUE_STATE_TOPIC = "deorbit/true_state"
STATE_QOS = qos_profile(interfaces.STATE_QOS)


class NavNode(Node):
    """True state -> navigated state (see the module doc)."""

    def __init__(self, **kwargs):
        super().__init__("nav_node", **kwargs)
        ro = dict(read_only=True)
        self.declare_parameter("dispersions.file", "", ParameterDescriptor(
            description="dispersion YAML (navigation initial error + process)", **ro))
        self.declare_parameter("dispersions.seed", "", ParameterDescriptor(
            description="the run's seed (decimal string, 64 bits)", **ro))
        self.declare_parameter("true_state_topic", TRUE_STATE_TOPIC, ParameterDescriptor(
            description="the plant's true state", **ro))
        self.declare_parameter("min_subscribers", 1, ParameterDescriptor(
            description="navigated-state subscribers to wait for before publishing",
            integer_range=[IntegerRange(from_value=0, to_value=100, step=1)], **ro))
        p = self.get_parameter
        path, seed = p("dispersions.file").value, p("dispersions.seed").value
        if not path:
            raise ParameterError("dispersions.file is required")
        try:
            seed = int(seed)
        except ValueError:
            raise ParameterError(f"dispersions.seed must be a decimal integer, got {seed!r}") from None
        try:
            spec = load_spec(path)
        except DispersionError as exc:
            raise ParameterError(str(exc)) from None
        self.nav = Navigation.from_draws(spec.nav_process, draw(spec, seed), seed)
        self.min_subscribers = int(p("min_subscribers").value)
        self.pending: deque = deque()
        self.forwarded = 0
        self.pub = self.create_publisher(VehicleState, STATE_TOPIC, STATE_QOS)
        self.sub = self.create_subscription(VehicleState, p("true_state_topic").value,
                                            self._on_true_state, STATE_QOS)
        self.timer = self.create_timer(0.01, self._flush)
        self.get_logger().info(f"navigation from {path}, seed {seed}, model "
                               f"{spec.nav_process.model}")

    def _on_true_state(self, msg: VehicleState):
        t = stamp_to_s(msg.header.stamp.sec, msg.header.stamp.nanosec)
        r = (msg.position_m.x, msg.position_m.y, msg.position_m.z)
        v = (msg.velocity_mps.x, msg.velocity_mps.y, msg.velocity_mps.z)
        try:
            rn, vn, mn = self.nav.measure(t, r, v, msg.mass_kg)
        except ValueError as exc:
            self.get_logger().warn(f"state at t={t:.3f} s dropped: {exc}")
            return
        out = VehicleState()
        out.header = msg.header
        out.position_m.x, out.position_m.y, out.position_m.z = (float(c) for c in rn)
        out.velocity_mps.x, out.velocity_mps.y, out.velocity_mps.z = (float(c) for c in vn)
        out.mass_kg = float(mn)
        out.engine_on = msg.engine_on
        out.thrust_n = msg.thrust_n
        out.sequence = msg.sequence
        self.pending.append(out)
        self._flush()

    def _flush(self):
        if self.pending and self.pub.get_subscription_count() < self.min_subscribers:
            return
        while self.pending:
            self.pub.publish(self.pending.popleft())
            self.forwarded += 1


def main(args=None):
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = NavNode()
        except ParameterError as exc:
            rclpy.logging.get_logger("nav_node").fatal(f"bad parameters: {exc}")
            return 2
        spin_until_shutdown(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
