"""cli.launch.status_fields: the three fields the launcher reads from each raw GuidanceStatus
(state_stamp, phase, reason) equal the deserialized message's, whatever the plan it carries."""
import pytest

from deorbit_guidance.cli.launch import status_fields


@pytest.mark.parametrize("frame, reason, arcs", [("eci", "", 0), ("", "final coast held: 2 mrad", 3),
                                                  ("eci-x", "ünïcode reason", 1)])
def test_status_fields_equal_the_deserialized_message(frame, reason, arcs):
    pytest.importorskip("rclpy")
    msgs = pytest.importorskip("deorbit_msgs.msg")
    from rclpy.serialization import deserialize_message, serialize_message
    s = msgs.GuidanceStatus()
    s.header.stamp.sec, s.header.stamp.nanosec = 27446, 5
    s.header.frame_id = frame
    s.phase, s.converged, s.reason, s.sequence = 3, True, reason, "CBC"
    s.arcs = [msgs.PlannedArc(kind=k % 2, start_s=10.0 * k, duration_s=1.5) for k in range(arcs)]
    s.state_stamp.sec, s.state_stamp.nanosec = 27445, 999_000_000
    data = serialize_message(s)
    back = deserialize_message(data, msgs.GuidanceStatus)
    f = status_fields(data)
    assert (f.phase, f.reason) == (back.phase, back.reason)
    assert f.t_s == back.state_stamp.sec + back.state_stamp.nanosec * 1e-9
