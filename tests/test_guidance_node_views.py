"""The guidance node's lifecycle and standard-message views over DDS (domain 66).

Started with `autostart: false` and every `adapters.*` switch on, the node:
* stays unconfigured (no command publisher) until configured; after configure it still has
  no command publisher; after activate it answers a nav_msgs/Odometry state with a
  ThrustCommand, a geometry_msgs/Vector3Stamped thrust, a GuidanceTarget (latched), a
  nav_msgs/Path to EI and a diagnostic_msgs/DiagnosticArray on /diagnostics;
* deactivated, answers states with valid engine-off commands and an IDLE status.
Every wait is on matching or on a message.
"""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

from deorbit_msgs.msg import GuidanceStatus, GuidanceTarget, ThrustCommand
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from deorbit_guidance.cases import get_case
from ros_harness import PY, RosProbe, domain_id, ros_env

pytestmark = [pytest.mark.slow, pytest.mark.ros]

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _odom(t_s, r, v, frame="eci"):
    m = Odometry()
    m.header.stamp.sec = int(t_s)
    m.header.frame_id = frame
    m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = (float(c) for c in r)
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = (float(c) for c in v)
    return m


def test_lifecycle_and_standard_views(tmp_path):
    yaml_path = tmp_path / "g.yaml"
    yaml_path.write_text("/**:\n  ros__parameters:\n    autostart: false\n"
                         "    adapters.odometry_in: true\n    adapters.thrust_vector_out: true\n"
                         "    adapters.plan_path: true\n    adapters.diagnostics: true\n"
                         "    site.lat_deg: 28.615\n    site.lon_deg: -120\n")   # an integer value
    r, v = get_case("circular-15").state()
    probe = RosProbe(tmp_path)
    probe.domain = domain_id(66)
    probe.env = ros_env(tmp_path, probe.domain)
    with probe as p:
        g = p.start("guidance_node", [PY, "-m", "deorbit_guidance.nodes.guidance_node",
                                      "--ros-args", "--params-file", str(yaml_path)])
        n = p.node
        got = {"cmd": {}, "status": {}, "vec": {}, "diag": [], "path": [], "target": []}
        n.create_subscription(ThrustCommand, "deorbit/thrust_command",
                              lambda m: got["cmd"].setdefault(m.state_stamp.sec, m), QOS)
        n.create_subscription(GuidanceStatus, "deorbit/guidance_status",
                              lambda m: got["status"].setdefault(m.state_stamp.sec, m), QOS)
        n.create_subscription(Vector3Stamped, "deorbit/thrust_vector",
                              lambda m: got["vec"].setdefault(m.header.stamp.sec, m), QOS)
        n.create_subscription(DiagnosticArray, "/diagnostics", got["diag"].append, QOS)
        n.create_subscription(PathMsg, "deorbit/plan_path", got["path"].append, LATCHED)
        n.create_subscription(GuidanceTarget, "deorbit/guidance_target", got["target"].append,
                              LATCHED)
        odom = n.create_publisher(Odometry, "deorbit/odometry", QOS)
        change = n.create_client(ChangeState, "/guidance_node/change_state")
        get = n.create_client(GetState, "/guidance_node/get_state")
        p.wait(lambda: change.service_is_ready() and get.service_is_ready(), 60,
               "lifecycle services", [g])

        def call(client, req):
            fut = client.call_async(req)
            p.wait(fut.done, 60, f"{type(req).__name__}", [g])
            return fut.result()

        assert call(get, GetState.Request()).current_state.id == State.PRIMARY_STATE_UNCONFIGURED
        assert call(change, ChangeState.Request(transition=Transition(
            id=Transition.TRANSITION_CONFIGURE))).success
        p.wait(lambda: odom.get_subscription_count() > 0, 60, "odometry subscription", [g])
        assert n.count_publishers("deorbit/thrust_command") == 0      # not active yet
        assert call(change, ChangeState.Request(transition=Transition(
            id=Transition.TRANSITION_ACTIVATE))).success
        p.wait(lambda: n.count_publishers("deorbit/thrust_command") > 0, 60, "command publisher",
               [g])
        # a transition the current state does not have is refused, the node lives on
        assert not call(change, ChangeState.Request(transition=Transition(
            id=Transition.TRANSITION_CONFIGURE))).success
        assert call(get, GetState.Request()).current_state.id == State.PRIMARY_STATE_ACTIVE
        p.wait(lambda: n.count_publishers("/diagnostics") > 0
               and n.count_publishers("deorbit/thrust_vector") > 0, 60, "views", [g])

        odom.publish(_odom(0, r, v))
        p.wait(lambda: 0 in got["cmd"] and 0 in got["status"] and 0 in got["vec"]
               and got["diag"] and got["path"] and got["target"], 300, "answer to t=0", [g])
        c, s = got["cmd"][0], got["status"][0]
        assert c.valid and s.phase != GuidanceStatus.PHASE_FAULT, s.reason
        assert s.sequence == "CBC"
        vec = got["vec"][0].vector
        assert got["vec"][0].header.frame_id == "eci"
        assert math.isclose(math.hypot(vec.x, vec.y, vec.z), 53378.6 if c.engine_on else 0.0)
        d = got["diag"][-1].status[0]
        vals = {kv.key: kv.value for kv in d.values}
        assert vals["phase"] in ("MANUAL_COAST", "COAST") and "solve_time_ms" in vals
        path = got["path"][-1]
        assert path.header.frame_id == "eci" and len(path.poses) > 10
        end = path.poses[-1].pose.position
        assert abs(math.hypot(end.x, end.y, end.z) - 6498000.0) < 1.0     # ends at EI
        t_end = path.poses[-1].header.stamp.sec
        assert abs(t_end - s.ei_time_s) < 30.0, (t_end, s.ei_time_s)
        tgt = got["target"][-1]
        assert tgt.sequence == "CBC" and tgt.site_lon_deg == -120.0
        assert abs(np.linalg.norm([tgt.target_unit_eci.x, tgt.target_unit_eci.y,
                                   tgt.target_unit_eci.z]) - 1.0) < 1e-9

        assert call(change, ChangeState.Request(transition=Transition(
            id=Transition.TRANSITION_DEACTIVATE))).success
        odom.publish(_odom(1, r, v))
        p.wait(lambda: 1 in got["cmd"] and 1 in got["status"], 60, "inactive answer", [g])
        c1, s1 = got["cmd"][1], got["status"][1]
        assert c1.valid and not c1.engine_on and c1.switch_after_s < 0
        assert s1.phase == GuidanceStatus.PHASE_IDLE and "inactive" in s1.reason
