"""Bad input to the nodes over DDS: faults are reported with a reason, the nodes keep running.

* guidance node: NaN state, frame 'map', mass 0 -> GuidanceStatus PHASE_FAULT + reason and an
  invalid ThrustCommand for that stamp; a good state afterwards is still answered.
* guidance node: out-of-range / inconsistent parameter sets are refused with a reason; a
  params file with an out-of-range value stops the node with exit code 2.
* sim node: bad ThrustCommands (NaN, wrong frame, non-unit direction, valid=False) are
  rejected (logged, counted), the node keeps stepping and reports no command timeout.

Each test runs its nodes in a domain of its own; all waits are on matching or messages.
"""
import importlib.util
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

from deorbit_msgs.msg import EntryInterfaceReport, GuidanceStatus, ThrustCommand, VehicleState
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from deorbit_guidance.cases import get_case
from ros_harness import PY, REPO, RosProbe
from sim_node.node import EI_QOS, STATE_QOS

pytestmark = [pytest.mark.ros, pytest.mark.slow]    # nodes as processes over DDS

HAVE_GUIDANCE = importlib.util.find_spec("deorbit_guidance.guidance") is not None
FAKE = str(REPO / "tests" / "helpers" / "fake_guidance.py")


def guidance_cmd():
    """The real guidance node when the core exists, else the node around a scripted fake."""
    if HAVE_GUIDANCE:
        return [PY, "-m", "deorbit_guidance.nodes.guidance_node"]
    return [PY, FAKE]


def _state(stamp_s, r, v, mass, frame="eci"):
    m = VehicleState()
    m.header.stamp.sec = int(stamp_s)
    m.header.frame_id = frame
    m.position_m.x, m.position_m.y, m.position_m.z = (float(c) for c in r)
    m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z = (float(c) for c in v)
    m.mass_kg = float(mass)
    return m


def test_guidance_node_faults_on_bad_states_and_recovers(tmp_path):
    r, v = get_case("circular-15").state()
    with RosProbe(tmp_path, offset=1) as p:
        g = p.start("guidance_node", guidance_cmd())
        statuses, commands = {}, {}
        pub = p.node.create_publisher(VehicleState, "deorbit/vehicle_state", STATE_QOS)
        p.node.create_subscription(GuidanceStatus, "deorbit/guidance_status",
                                   lambda m: statuses.setdefault(m.state_stamp.sec, m), STATE_QOS)
        p.node.create_subscription(ThrustCommand, "deorbit/thrust_command",
                                   lambda m: commands.setdefault(m.state_stamp.sec, m), STATE_QOS)
        p.wait(lambda: pub.get_subscription_count() > 0
               and p.node.count_publishers("deorbit/guidance_status") > 0
               and p.node.count_publishers("deorbit/thrust_command") > 0,
               30, "guidance node matched", [g])
        bad = {
            1: (_state(1, [math.nan, r[1], r[2]], v, 90000.0), "non-finite"),
            2: (_state(2, r, v, 90000.0, frame="map"), "frame"),
            3: (_state(3, r, v, 0.0), "mass"),
        }
        for stamp, (msg, _) in bad.items():
            pub.publish(msg)
            p.wait(lambda stamp=stamp: stamp in statuses and stamp in commands, 20, f"answer to {stamp}", [g])
        for stamp, (_, word) in bad.items():
            s = statuses[stamp]
            assert s.phase == GuidanceStatus.PHASE_FAULT, (stamp, s)
            assert word in s.reason, (stamp, s.reason)
            assert commands[stamp].valid is False
        # still alive and answering a good state (stamped after the bad ones: stamps going
        # backwards are refused)
        pub.publish(_state(4, r, v, 95254.38))
        p.wait(lambda: 4 in statuses and 4 in commands, 120, "answer to a good state", [g])
        assert statuses[4].phase != GuidanceStatus.PHASE_FAULT, statuses[4].reason
        assert commands[4].valid is True
        d = commands[4].direction_eci
        assert abs(math.sqrt(d.x ** 2 + d.y ** 2 + d.z ** 2) - 1.0) < 1e-9
        assert g.proc.poll() is None

        # parameters: refused with a reason; a valid change is accepted
        cli = p.node.create_client(SetParameters, "/guidance_node/set_parameters")
        p.wait(lambda: cli.service_is_ready(), 20, "parameter service", [g])

        def set_params(**kw):
            req = SetParameters.Request()
            req.parameters = [Parameter(k.replace("__", "."), value=val).to_parameter_msg()
                              for k, val in kw.items()]
            fut = cli.call_async(req)
            p.wait(fut.done, 20, f"set_parameters {kw}", [g])
            return fut.result().results[0]

        res = set_params(site__lat_deg=95.0)
        assert not res.successful and "out of range" in res.reason, res
        res = set_params(targets__set="set9")
        assert not res.successful and "set9" in res.reason, res
        res = set_params(limits__burn_time_min_s=5000.0)          # above burn_time_max_s
        assert not res.successful and "burn_time" in res.reason, res
        res = set_params(guidance__sequence="XYZ")
        assert not res.successful and "sequence" in res.reason, res
        res = set_params(targets__set="set5")
        assert res.successful, res.reason
        assert g.proc.poll() is None
    assert "Traceback" not in g.text(), g.text()


def test_guidance_node_refuses_bad_params_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("guidance_node:\n  ros__parameters:\n    site:\n      lat_deg: 95.0\n")
    with RosProbe(tmp_path, offset=2) as p:
        g = p.start("guidance_node", guidance_cmd() + ["--ros-args", "--params-file", str(bad)])
        rc = g.proc.wait(timeout=60)
        out = g.text()
    assert rc == 2, out
    assert "bad parameters" in out and "site.lat_deg" in out, out
    assert "Traceback" not in out, out


def _command(stamp, direction=(1.0, 0.0, 0.0), frame="eci", valid=True, engine_on=False):
    c = ThrustCommand()
    c.header.frame_id = frame
    c.engine_on = engine_on
    c.direction_eci.x, c.direction_eci.y, c.direction_eci.z = direction
    c.switch_after_s = -1.0
    c.hold_s = 1.0
    c.state_stamp.sec = stamp
    c.valid = valid
    return c


def test_sim_node_rejects_bad_commands_and_keeps_running(tmp_path):
    params = tmp_path / "sim.yaml"
    params.write_text("sim_node:\n  ros__parameters:\n    case: circular-15\n"
                      "    command_timeout_s: 20.0\n    max_time_s: 5.0\n")
    with RosProbe(tmp_path, offset=3) as p:
        states, reports = {}, []
        cmd_pub = p.node.create_publisher(ThrustCommand, "deorbit/thrust_command", STATE_QOS)
        p.node.create_subscription(VehicleState, "deorbit/vehicle_state",
                                   lambda m: states.setdefault(m.header.stamp.sec, m), STATE_QOS)
        p.node.create_subscription(EntryInterfaceReport, "deorbit/entry_interface_report",
                                   reports.append, EI_QOS)
        s = p.start("sim_node", [PY, "-m", "sim_node.node", "--ros-args", "--params-file",
                                 str(params)])
        p.wait(lambda: cmd_pub.get_subscription_count() > 0, 30, "sim node matched", [s])
        script = {
            0: _command(0, direction=(math.nan, 0.0, 0.0)),
            1: _command(1, frame="map"),
            2: _command(2, direction=(1.1, 0.0, 0.0), engine_on=True),
            3: _command(3, valid=False),
            4: _command(4),                                    # a good one
        }
        for stamp, cmd in script.items():
            p.wait(lambda stamp=stamp: stamp in states, 30, f"state {stamp}", [s])
            cmd_pub.publish(cmd)
        p.wait(lambda: reports, 30, "EI report (run stopped at max_time_s)", [s])
        rep = reports[0]
        assert rep.reached is False
        # a rejected command leaves the engine without a fresh valid one: each such step is a
        # command timeout at the safe action (engine off), not a wait for a late command
        assert rep.command_timeouts == 4
        assert rep.burn_time_s == 0.0             # the non-unit 'engine on' command was not used
        assert s.proc.poll() is None              # still running after the bad commands
        log = s.text()
        assert log.count("rejected ThrustCommand") == 4, log
        for word in ("non-finite", "frame_id 'map'", "not a unit vector", "flagged invalid",
                     "(rejected 4)"):
            assert word in log, (word, log)

        cli = p.node.create_client(SetParameters, "/sim_node/set_parameters")
        p.wait(lambda: cli.service_is_ready(), 20, "sim parameter service", [s])
        req = SetParameters.Request()
        req.parameters = [Parameter("speed_factor", value=-3.0).to_parameter_msg()]
        fut = cli.call_async(req)
        p.wait(fut.done, 20, "set speed_factor", [s])
        res = fut.result().results[0]
        assert not res.successful and "out of range" in res.reason, res
        assert s.stop() == 0
    assert "Traceback" not in s.text()
