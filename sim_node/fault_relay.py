"""A faulty link between the plant and the guidance (issue 15's DDS fault runs): a relay node.

Subscribes deorbit/vehicle_state and republishes every state on deorbit/vehicle_state_relayed
(the guidance node is remapped onto it), with the faults asked for:

    --drop P        each state lost with probability P (seeded: --seed)
    --delay-s D     each state delivered D seconds of wall time late
    --duplicate     each state delivered twice
    --reorder       after each state the one before it again (an older stamp out of order)

The plant's physics and the guidance are untouched: only what crosses the link changes. The
tally (states in, dropped, sent) is logged at the end.

    python -m sim_node.fault_relay --drop 0.1 --seed 15 --ros-args ...
"""
from __future__ import annotations

import argparse
import heapq
import random
import sys
import time

import rclpy
from deorbit_msgs.msg import VehicleState
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from deorbit_guidance.interfaces import STATE_QOS, STATE_TOPIC
from deorbit_guidance.nodes.qos import qos_profile

RELAYED_STATE_TOPIC = STATE_TOPIC + "_relayed"


class FaultRelay(Node):
    """Relays states with the configured faults; counts what it did."""

    def __init__(self, drop=0.0, delay_s=0.0, duplicate=False, reorder=False, seed=15, **kwargs):
        super().__init__("state_fault_relay", **kwargs)
        self.drop, self.delay_s, self.duplicate, self.reorder = float(drop), float(delay_s), duplicate, reorder
        self.rng = random.Random(seed)
        self.pub = self.create_publisher(VehicleState, RELAYED_STATE_TOPIC, qos_profile(STATE_QOS))
        self.sub = self.create_subscription(VehicleState, STATE_TOPIC, self._on_state, qos_profile(STATE_QOS))
        self.received = self.dropped = self.sent = 0
        self._queue: list = []             # (due wall time, order, message)
        self._order = 0
        self._previous = None

    def _on_state(self, msg):
        self.received += 1
        if self.drop > 0.0 and self.rng.random() < self.drop:
            self.dropped += 1
            return
        out = [msg, msg] if self.duplicate else [msg]
        if self.reorder and self._previous is not None:
            out.append(self._previous)
        self._previous = msg
        due = time.monotonic() + self.delay_s
        for m in out:
            self._order += 1
            heapq.heappush(self._queue, (due, self._order, m))
        self.flush()

    def flush(self):
        """Send every queued state that is due."""
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            self.pub.publish(heapq.heappop(self._queue)[2])
            self.sent += 1

    def next_due_s(self):
        return None if not self._queue else max(0.0, self._queue[0][0] - time.monotonic())


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    ours, ros = (argv[:argv.index("--ros-args")], argv[argv.index("--ros-args"):]) if "--ros-args" in argv \
        else (argv, [])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drop", type=float, default=0.0)
    ap.add_argument("--delay-s", type=float, default=0.0)
    ap.add_argument("--duplicate", action="store_true")
    ap.add_argument("--reorder", action="store_true")
    ap.add_argument("--seed", type=int, default=15)
    a = ap.parse_args(ours)
    if not (0.0 <= a.drop < 1.0 and 0.0 <= a.delay_s <= 10.0):
        print("fault_relay: error: need 0 <= --drop < 1 and 0 <= --delay-s <= 10", file=sys.stderr)
        return 2
    rclpy.init(args=[sys.argv[0], *ros])
    node = FaultRelay(a.drop, a.delay_s, a.duplicate, a.reorder, a.seed)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        while rclpy.ok():
            due = node.next_due_s()
            ex.spin_once(timeout_sec=0.1 if due is None else min(0.1, due))
            node.flush()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.get_logger().info(f"relayed states: {node.received} in, {node.dropped} dropped, {node.sent} sent")
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
