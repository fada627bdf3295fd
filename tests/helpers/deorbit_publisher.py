"""Publishes deorbit messages over DDS for the recorder tests (tests/test_recording.py).

    python deorbit_publisher.py all  [--count N] [--clock] [--ei]
        N messages of each of VehicleState, ThrustCommand, GuidanceStatus (and /clock with
        --clock), then prints "done <total>". With --ei it then reads a line from stdin and
        publishes one EntryInterfaceReport (transient local), printing "ei sent". Stays until the
        subscriber (the recorder) has gone, so no sample is lost by exiting early.
    python deorbit_publisher.py rate [--hz 20] [--seconds 3]
        VehicleState at a fixed rate, sequence 0.. ; prints "published <n> <t>" after the last
        one (t: time.time() of the last publish) and exits.

Waits until every publisher has matched a subscriber before publishing -- no fixed sleeps; the
test learns what the recorder got from the bag on disk. Gives up after DEORBIT_PUB_TIMEOUT_S
(default 20 s) with exit code 3. `sample(kind, i)` builds the i-th message of a kind
deterministically, so the test can compare what it reads back.
"""
import argparse
import os
import sys
import time

import rclpy
from builtin_interfaces.msg import Time
from deorbit_msgs.msg import EntryInterfaceReport, GuidanceStatus, PlannedArc, ThrustCommand, VehicleState
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

TIMEOUT_S = float(os.environ.get("DEORBIT_PUB_TIMEOUT_S", "20"))
RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
TOPICS = {  # kind -> (topic, class, qos)
    "vehicle_state": ("deorbit/vehicle_state", VehicleState, RELIABLE),
    "thrust_command": ("deorbit/thrust_command", ThrustCommand, RELIABLE),
    "guidance_status": ("deorbit/guidance_status", GuidanceStatus, RELIABLE),
    "entry_interface_report": ("deorbit/entry_interface_report", EntryInterfaceReport, LATCHED),
    "clock": ("/clock", Clock, RELIABLE),
}


def _stamp(i):
    return Time(sec=1000 + i, nanosec=(i * 37_000_001) % 1_000_000_000)


def sample(kind, i):
    """The i-th message of a kind (deterministic)."""
    if kind == "vehicle_state":
        m = VehicleState()
        m.header.stamp = _stamp(i)
        m.header.frame_id = "eci"
        m.position_m.x, m.position_m.y, m.position_m.z = 6.578e6 + i, -1.5e5 * i, 3.25e4
        m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z = -12.5, 7784.125 - i, 0.001 * i
        m.mass_kg = 1234.5678 - 0.5 * i
        m.engine_on = bool(i % 2)
        m.thrust_n = 4448.2 if m.engine_on else 0.0
        m.sequence = i
        return m
    if kind == "thrust_command":
        m = ThrustCommand()
        m.header.stamp = _stamp(i)
        m.header.frame_id = "eci"
        m.engine_on = bool(i % 3 == 0)
        m.direction_eci.x, m.direction_eci.y, m.direction_eci.z = 0.0, -1.0, 0.0
        m.switch_after_s = 0.25 * i - 0.5
        m.hold_s = 1.0
        m.plan_id = 7 + i
        m.state_stamp = _stamp(i)
        m.valid = i != 1
        return m
    if kind == "guidance_status":
        m = GuidanceStatus()
        m.header.stamp = _stamp(i)
        m.header.frame_id = "eci"
        m.phase = GuidanceStatus.PHASE_BURN if i % 2 else GuidanceStatus.PHASE_COAST
        m.converged = i != 2
        m.reason = "converged in %d iterations" % (3 + i)
        m.iterations = 3 + i
        m.solve_time_ms = 12.5 + i
        m.sequence = "CBC"
        m.targets = "set3"
        arcs = [PlannedArc(kind=PlannedArc.KIND_COAST, start_s=0.0, duration_s=100.0 + i),
                PlannedArc(kind=PlannedArc.KIND_BURN, start_s=100.0 + i, duration_s=42.0)]
        m.arcs = arcs[:1 + i % 2]
        m.ei_time_s = 1800.0 - i
        m.ei_altitude_m = 121920.0
        m.ei_speed_mps = 7600.0 + i
        m.ei_fpa_deg = -1.5
        m.ei_range_angle_rad = 1.2
        m.ei_crossrange_km = 0.01 * i
        m.propellant_to_go_kg = 50.0 - i
        m.burn_time_to_go_s = 42.0
        m.plan_id = 7 + i
        m.state_stamp = _stamp(i)
        return m
    if kind == "entry_interface_report":
        m = EntryInterfaceReport()
        m.header.stamp = _stamp(i)
        m.header.frame_id = "eci"
        m.time_s = 2400.5
        m.altitude_m = 121920.0
        m.speed_mps = 7612.25
        m.fpa_deg = -1.49
        m.range_angle_rad = 1.21
        m.crossrange_km = 0.5
        m.propellant_used_kg = 48.0
        m.burn_time_s = 41.5
        m.mass_kg = 1186.0
        m.position_m.x, m.position_m.y, m.position_m.z = 6.5e6, 1.0e5, -2.0e4
        m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z = 100.0, -7600.0, 3.0
        m.case_name = "circular-15"
        m.command_timeouts = 0
        m.reached = True
        return m
    if kind == "clock":
        return Clock(clock=_stamp(i))
    raise ValueError(kind)


def _wait_matched(node, pubs):
    deadline = time.monotonic() + TIMEOUT_S
    t0 = time.monotonic()
    while any(p.get_subscription_count() == 0 for p in pubs):
        if time.monotonic() > deadline:
            print("pub: no subscriber within %.0f s" % TIMEOUT_S, flush=True)
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    print("pub: matched after %.2f s" % (time.monotonic() - t0), flush=True)
    return True


def run_all(node, args):
    kinds = ["vehicle_state", "thrust_command", "guidance_status"]
    if args.clock:
        kinds.append("clock")
    if args.ei:
        kinds.append("entry_interface_report")
    pubs = {k: node.create_publisher(TOPICS[k][1], TOPICS[k][0], TOPICS[k][2]) for k in kinds}
    if not _wait_matched(node, list(pubs.values())):
        return 3
    total = 0
    for i in range(args.count):
        for k in kinds:
            if k != "entry_interface_report":
                pubs[k].publish(sample(k, i))
                total += 1
    print("done %d" % total, flush=True)
    if args.ei:
        sys.stdin.readline()
        pubs["entry_interface_report"].publish(sample("entry_interface_report", 0))
        print("ei sent", flush=True)
    # stay until the recorder has gone (its subscriptions are removed when it closes)
    deadline = time.monotonic() + TIMEOUT_S
    while any(p.get_subscription_count() > 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            print("pub: subscriber still there after %.0f s" % TIMEOUT_S, flush=True)
            return 3
        rclpy.spin_once(node, timeout_sec=0.05)
    return 0


def run_rate(node, args):
    pub = node.create_publisher(VehicleState, TOPICS["vehicle_state"][0], RELIABLE)
    if not _wait_matched(node, [pub]):
        return 3
    n = int(round(args.hz * args.seconds))
    period = 1.0 / args.hz
    t0 = time.monotonic()
    last = 0.0
    for i in range(n):
        target = t0 + i * period
        while time.monotonic() < target:
            time.sleep(min(0.005, max(0.0, target - time.monotonic())))
        pub.publish(sample("vehicle_state", i))
        last = time.time()
    print("published %d %.6f" % (n, last), flush=True)
    return 0


def main(argv):
    p = argparse.ArgumentParser()
    p.add_argument("mode", choices=["all", "rate"])
    p.add_argument("--count", type=int, default=5)
    p.add_argument("--clock", action="store_true")
    p.add_argument("--ei", action="store_true")
    p.add_argument("--hz", type=float, default=20.0)
    p.add_argument("--seconds", type=float, default=3.0)
    args = p.parse_args(argv[1:])
    rclpy.init()
    node = rclpy.create_node("deorbit_test_publisher_%d" % os.getpid())
    try:
        return run_all(node, args) if args.mode == "all" else run_rate(node, args)
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
