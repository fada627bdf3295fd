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


def test_a_respawned_node_gets_a_participant_id_no_process_of_the_run_had(tmp_path):
    """cli.launch.respawn_env: the nth restarted node's Fast DDS default profile names
    participant id 15 + n, so it does not take the dead process's id and with it its
    shared-memory port (which the plant may keep writing into, mapped from before: the
    respawned guidance then hears no state, the run crawls at one command timeout per step)."""
    import xml.etree.ElementTree as ET

    from deorbit_guidance.cli.launch import LOCAL_PARTICIPANT_IDS, PROFILES_ENV, respawn_env
    env = {"ROS_DOMAIN_ID": "57"}
    ids = []
    for n in (1, 2, 3):
        e = respawn_env(env, tmp_path, n)
        assert e["ROS_DOMAIN_ID"] == "57" and PROFILES_ENV not in env
        root = ET.parse(e[PROFILES_ENV]).getroot()
        (pid,) = [el.text for el in root.iter() if el.tag.endswith("participantID")]
        ids.append(int(pid))
    assert ids == [16, 17, 18] and max(ids) < LOCAL_PARTICIPANT_IDS
    assert respawn_env(dict(env, **{PROFILES_ENV: "/mine.xml"}), tmp_path, 1)[PROFILES_ENV] == "/mine.xml"


def test_a_respawned_guidance_that_answers_no_state_ends_the_run_naming_it():
    """cli.launch.RespawnWatch: after a respawn, a status for a later state clears the watch;
    none within the limit is a failure with its reason (not a run that waits out a command
    timeout at every step until the launcher's --timeout-s)."""
    from deorbit_guidance.cli.launch import RespawnWatch
    now = [100.0]
    w = RespawnWatch(60.0, clock=lambda: now[0])
    assert w.failure() is None
    w.respawned(2080.0)
    w.status(2080.0)                  # the dead node's last answer, late: not the new node's
    now[0] += 59.0
    assert w.failure() is None
    now[0] += 2.0
    assert "respawned guidance_node answered no state within 60 s" in w.failure()
    w.status(2081.0)
    assert w.failure() is None
    w.respawned(2500.0)
    w.status(2501.0)
    now[0] += 1000.0
    assert w.failure() is None
