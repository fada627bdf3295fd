"""Guidance node parameters in-process (no DDS traffic): explicit values beat presets, integer
values for float parameters, unknown site names refused, the state's thrust checked against
the node's vehicle model, states further apart than the hold interval reported."""
import sys
import time
from pathlib import Path

import pytest
import rclpy
from deorbit_msgs.msg import VehicleState
from rclpy.context import Context
from rclpy.parameter import Parameter

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import ConfigError
from deorbit_guidance.nodes.guidance_node import GuidanceNode
from domains import domain_id
from fake_guidance import FakeGuidance

pytestmark = pytest.mark.ros


@pytest.fixture
def make_node(monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id(68))
    nodes = []

    def make(**params):
        overrides = [Parameter(k.replace("__", "."), value=v) for k, v in params.items()]
        n = GuidanceNode(guidance_factory=FakeGuidance, context=ctx, parameter_overrides=overrides)
        nodes.append(n)
        return n
    yield make
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_explicit_default_beats_the_preset(make_node):
    n = make_node(profile__name="thesis", profile__earth_angle_deg=0.0)
    assert n.config.profile.earth_angle_deg == 0.0
    assert n.config.profile.crossrange == "target"              # the rest of the preset
    assert make_node(profile__name="thesis").config.profile.earth_angle_deg == 351.06


def test_integer_values_for_float_parameters(make_node):
    n = make_node(site__lat_deg=35, site__lon_deg=-117)
    s = n.config.site
    assert (s.name, s.lat_deg, s.lon_deg) == ("custom", 35.0, -117.0)
    assert n.get_parameter("site.lat_deg").type_ == Parameter.Type.DOUBLE


def test_unknown_site_name_refused(make_node):
    with pytest.raises(ConfigError, match="unknown site 'edwards'"):
        make_node(site__name="edwards")


def test_wrong_engine_and_long_steps_are_reported(make_node):
    n = make_node()
    statuses = []
    n.status_pub.publish = statuses.append
    n.cmd_pub.publish = lambda m: None
    n._matched = True
    r, v = get_case("circular-15").state()

    def state(t, engine_on, thrust_n):
        m = VehicleState()
        m.header.stamp.sec = t
        m.header.frame_id = "eci"
        m.position_m.x, m.position_m.y, m.position_m.z = (float(c) for c in r)
        m.velocity_mps.x, m.velocity_mps.y, m.velocity_mps.z = (float(c) for c in v)
        m.mass_kg, m.engine_on, m.thrust_n = 95000.0, engine_on, thrust_n
        return m
    def answer(msg):
        """The status answering msg (the node solves off the executor thread)."""
        before = len(statuses)
        n._on_state(msg)
        deadline = time.monotonic() + 30.0
        while len(statuses) == before and time.monotonic() < deadline:
            time.sleep(0.005)
        return statuses[-1]
    assert "thrust" not in answer(state(0, False, 0.0)).reason
    assert "wrong engine model" in answer(state(1, True, 26689.3)).reason    # half vehicle.thrust_n
    st = answer(state(3, True, 53378.6))                                     # 2 s after the previous
    assert "2 s apart" in st.reason and "engine model" not in st.reason


def test_config_file_loads_and_gives_the_defaults(monkeypatch, tmp_path):
    from deorbit_guidance.config import GuidanceConfig
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    ctx = Context()
    path = Path(__file__).resolve().parents[1] / "config" / "guidance.yaml"
    rclpy.init(args=["--ros-args", "--params-file", str(path)], context=ctx, domain_id=domain_id(68))
    try:
        n = GuidanceNode(guidance_factory=FakeGuidance, context=ctx)
        assert n.config == GuidanceConfig()
        assert n.get_parameter("autostart").value is True
        assert n.get_parameter("adapters.plan_path").value is False
        n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_exit_now_ignores_a_further_signal_while_it_collects_the_handles(monkeypatch):
    """A SIGINT / SIGTERM raised inside a handle's destructor during exit_now's collection
    ended a respawned node in std::terminate: from exit_now on, both are ignored."""
    import os
    import signal

    from deorbit_guidance.nodes import guidance_node

    seen = {}

    class Exited(Exception):
        pass

    def fake_exit(rc):
        seen.update(rc=rc, handlers=[signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)])
        raise Exited

    before = [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)]
    monkeypatch.setattr(os, "_exit", fake_exit)
    try:
        with pytest.raises(Exited):
            guidance_node.exit_now(3)
    finally:
        for s, h in zip((signal.SIGINT, signal.SIGTERM), before, strict=True):
            signal.signal(s, h)
    assert seen == {"rc": 3, "handlers": [signal.SIG_IGN, signal.SIG_IGN]}
