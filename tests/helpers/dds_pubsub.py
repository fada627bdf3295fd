"""DDS smoke helper: one process publishes a deorbit_msgs/VehicleState, another receives it.

    python dds_pubsub.py sub   # waits for one VehicleState equal to sample_state(), exits 0
    python dds_pubsub.py pub   # waits for a subscriber, publishes until it leaves, exits 0

Both give up after DDS_SMOKE_TIMEOUT_S (default 20 s) with a non-zero exit code. Run with
ROS_DOMAIN_ID / ROS_AUTOMATIC_DISCOVERY_RANGE / ROS_LOG_DIR set by the caller
(tests/test_dds_smoke.py). No fixed sleeps: the publisher waits for matching.
"""
import os
import sys
import time

import rclpy
from deorbit_msgs.msg import VehicleState
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

TOPIC = "dds_smoke/vehicle_state"
TIMEOUT_S = float(os.environ.get("DDS_SMOKE_TIMEOUT_S", "20"))
QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)


def sample_state(sequence=7):
    m = VehicleState()
    m.header.stamp.sec = 1234
    m.header.stamp.nanosec = 500_000_000
    m.header.frame_id = "eci"
    m.position_m.x, m.position_m.y, m.position_m.z = 6_378_137.0 + 200e3, -1.5e5, 3.25e4
    m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z = -12.5, 7784.125, 0.001
    m.mass_kg = 1234.5678
    m.engine_on = True
    m.thrust_n = 4448.2
    m.sequence = sequence
    return m


def run_sub(node):
    got = []
    node.create_subscription(VehicleState, TOPIC, got.append, QOS)
    deadline = time.monotonic() + TIMEOUT_S
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if not got:
        print("sub: no VehicleState within %.0f s" % TIMEOUT_S, flush=True)
        return 1
    msg = got[0]
    if msg != sample_state(sequence=msg.sequence):
        print("sub: received a different message: %r" % (msg,), flush=True)
        return 1
    print("sub: received VehicleState sequence=%d" % msg.sequence, flush=True)
    return 0


def run_pub(node):
    pub = node.create_publisher(VehicleState, TOPIC, QOS)
    t0 = time.monotonic()
    deadline = t0 + TIMEOUT_S
    while pub.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            print("pub: no subscriber within %.0f s" % TIMEOUT_S, flush=True)
            return 2
        rclpy.spin_once(node, timeout_sec=0.05)
    print("pub: matched after %.2f s" % (time.monotonic() - t0), flush=True)
    seq = 0
    # Publish until the subscriber has gone (it exits after its first message).
    while pub.get_subscription_count() > 0:
        if time.monotonic() > deadline:
            print("pub: subscriber still there after %.0f s" % TIMEOUT_S, flush=True)
            return 3
        pub.publish(sample_state(sequence=seq))
        seq += 1
        rclpy.spin_once(node, timeout_sec=0.05)
    print("pub: subscriber left after %d messages" % seq, flush=True)
    return 0


def main(argv):
    role = argv[1] if len(argv) > 1 else ""
    if role not in ("pub", "sub"):
        print(__doc__, file=sys.stderr)
        return 64
    rclpy.init()
    node = rclpy.create_node("dds_smoke_%s_%d" % (role, os.getpid()))
    try:
        return run_pub(node) if role == "pub" else run_sub(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        print("%s: interrupted" % role, flush=True)
        return 130
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
