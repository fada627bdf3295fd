"""deorbit_msgs: generated interfaces import, carry their constants, and CDR round-trip exactly."""
import importlib
import math
import os
import sys
from pathlib import Path

import pytest
from builtin_interfaces.msg import Time
from deorbit_msgs.msg import EntryInterfaceReport, GuidanceStatus, PlannedArc, ThrustCommand, VehicleState
from geometry_msgs.msg import Vector3
from rclpy.serialization import deserialize_message, serialize_message

pytestmark = pytest.mark.ros

MSG_NAMES = ["VehicleState", "ThrustCommand", "PlannedArc", "GuidanceStatus",
             "EntryInterfaceReport"]


def _v(x, y, z):
    return Vector3(x=x, y=y, z=z)


def _header(m, sec, nsec):
    m.header.stamp.sec = sec
    m.header.stamp.nanosec = nsec
    m.header.frame_id = "eci"
    return m


def vehicle_state():
    m = _header(VehicleState(), 1_000_123, 999_999_999)
    m.position_m = _v(6_578_137.123456789, -1.0e-300, 2.0**52 + 0.5)
    m.velocity_mps = _v(-7784.261839, 1e-12, math.pi)
    m.mass_kg = 1234.5678901234
    m.engine_on = True
    m.thrust_n = 4448.221615260501
    m.sequence = 2**32 - 1
    return m


def thrust_command():
    m = _header(ThrustCommand(), 42, 1)
    m.engine_on = False
    m.direction_eci = _v(0.6, -0.8, 0.0)
    m.switch_after_s = 0.37512345
    m.hold_s = 1.0
    m.plan_id = 123_456
    m.state_stamp = Time(sec=41, nanosec=999_000_000)
    m.valid = True
    return m


def planned_arc(kind=PlannedArc.KIND_BURN, start=12.25, dur=183.5):
    return PlannedArc(kind=kind, start_s=start, duration_s=dur)


def guidance_status():
    m = _header(GuidanceStatus(), 7, 250_000_000)
    m.phase = GuidanceStatus.PHASE_FINAL_COAST
    m.converged = True
    m.reason = "converged: |F| < 1e-10 after Newton step (damping 0.5)"
    m.iterations = 17
    m.solve_time_ms = 12.345678
    m.sequence = "CBCBC"
    m.targets = "set3"
    m.arcs = [planned_arc(PlannedArc.KIND_COAST, 0.0, 812.5),
              planned_arc(PlannedArc.KIND_BURN, 812.5, 203.125),
              planned_arc(PlannedArc.KIND_COAST, 1015.625, 1e-9)]
    m.ei_time_s = 2450.125
    m.ei_altitude_m = 121_920.0
    m.ei_speed_mps = 7_620.5
    m.ei_fpa_deg = -1.51234
    m.ei_range_angle_rad = 1.2345678901
    m.ei_crossrange_km = -0.0042
    m.propellant_to_go_kg = 88.75
    m.burn_time_to_go_s = 151.0625
    m.plan_id = 9
    m.state_stamp = Time(sec=6, nanosec=999_999_999)
    return m


def entry_interface_report():
    m = _header(EntryInterfaceReport(), 2456, 500_000_000)
    m.time_s = 2456.5
    m.altitude_m = 121_919.99
    m.speed_mps = 7_621.0
    m.fpa_deg = -1.5
    m.range_angle_rad = 1.25
    m.crossrange_km = 0.125
    m.propellant_used_kg = 201.3
    m.burn_time_s = 342.75
    m.mass_kg = 1033.2678
    m.position_m = _v(1.0e6, -6.4e6, 3.0e5)
    m.velocity_mps = _v(7000.0, 1100.5, -250.25)
    m.case_name = "circular-15"
    m.command_timeouts = 3
    m.reached = True
    return m


SAMPLES = {
    "VehicleState": vehicle_state,
    "ThrustCommand": thrust_command,
    "PlannedArc": planned_arc,
    "GuidanceStatus": guidance_status,
    "EntryInterfaceReport": entry_interface_report,
}


@pytest.mark.parametrize("name", MSG_NAMES)
def test_roundtrip_exact(name):
    msg = SAMPLES[name]()
    assert msg != type(msg)(), "sample must differ from the default message"
    data = serialize_message(msg)
    back = deserialize_message(data, type(msg))
    assert back == msg
    # every field, bit for bit (floats compared exactly, not approximately)
    for field in msg.get_fields_and_field_types():
        assert getattr(back, field) == getattr(msg, field), field
    # A second trip gives the same message and size. The bytes themselves are not compared: CDR
    # alignment padding is not zeroed by the serializer, so equal messages can differ there.
    again = serialize_message(back)
    assert len(again) == len(data)
    assert deserialize_message(again, type(msg)) == msg


def test_float_bits_survive():
    m = vehicle_state()
    back = deserialize_message(serialize_message(m), VehicleState)
    assert back.position_m.y == -1.0e-300
    assert back.position_m.z == 2.0**52 + 0.5
    assert back.velocity_mps.z == math.pi
    assert back.sequence == 2**32 - 1


def test_arc_array_roundtrip():
    m = guidance_status()
    back = deserialize_message(serialize_message(m), GuidanceStatus)
    assert [a.kind for a in back.arcs] == [0, 1, 0]
    assert [a.start_s for a in back.arcs] == [0.0, 812.5, 1015.625]
    assert back.arcs[2].duration_s == 1e-9


def test_constants():
    assert (PlannedArc.KIND_COAST, PlannedArc.KIND_BURN) == (0, 1)
    phases = {
        "PHASE_IDLE": 0, "PHASE_MANUAL_COAST": 1, "PHASE_COAST": 2, "PHASE_BURN": 3,
        "PHASE_FINAL_COAST": 4, "PHASE_DONE": 5, "PHASE_FAULT": 6,
    }
    for name, value in phases.items():
        assert getattr(GuidanceStatus, name) == value, name


def test_field_types():
    assert VehicleState.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "position_m": "geometry_msgs/Vector3",
        "velocity_mps": "geometry_msgs/Vector3", "mass_kg": "double", "engine_on": "boolean",
        "thrust_n": "double", "sequence": "uint32"}
    t = ThrustCommand.get_fields_and_field_types()
    assert t["state_stamp"] == "builtin_interfaces/Time" and t["valid"] == "boolean"
    assert t["switch_after_s"] == "double" and t["plan_id"] == "uint32"
    g = GuidanceStatus.get_fields_and_field_types()
    assert g["arcs"] == "sequence<deorbit_msgs/PlannedArc>" and g["phase"] == "uint8"
    assert g["reason"] == "string" and g["state_stamp"] == "builtin_interfaces/Time"
    for f in ("ei_time_s", "ei_altitude_m", "ei_speed_mps", "ei_fpa_deg", "ei_range_angle_rad",
              "ei_crossrange_km", "propellant_to_go_kg", "burn_time_to_go_s"):
        assert g[f] == "double", f
    e = EntryInterfaceReport.get_fields_and_field_types()
    assert e["case_name"] == "string" and e["command_timeouts"] == "uint32"
    assert e["position_m"] == "geometry_msgs/Vector3" and e["reached"] == "boolean"


def _lookup(type_name):
    """'deorbit_msgs/msg/VehicleState' -> class; rosidl_runtime_py's get_message when present."""
    try:
        from rosidl_runtime_py.utilities import get_message
    except ImportError:  # not published as a PyPI wheel for Jazzy: same lookup by hand
        pkg, kind, name = type_name.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    return get_message(type_name)


@pytest.mark.parametrize("name", MSG_NAMES)
def test_lookup_by_type_name(name):
    cls = _lookup(f"deorbit_msgs/msg/{name}")
    assert cls is SAMPLES[name]().__class__


def install_prefix(package: str) -> Path:
    """The install prefix of an imported interface package (<prefix>/lib/pythonX.Y/site-packages/pkg)."""
    return Path(importlib.import_module(package).__file__).resolve().parents[4]


def test_installed_in_a_ros_prefix():
    """deorbit_msgs is installed where ROS looks: in the venv (scripts/build_msgs.sh) or in a
    sourced colcon workspace (a prefix on AMENT_PREFIX_PATH), with its ament index entry and
    .msg sources (for MCAP schemas) beside the imported module."""
    prefix = install_prefix("deorbit_msgs")
    ament = [Path(p).resolve() for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    assert prefix == Path(sys.prefix).resolve() or prefix in ament, (prefix, sys.prefix, ament)
    share = prefix / "share"
    index = share / "ament_index" / "resource_index" / "rosidl_interfaces" / "deorbit_msgs"
    assert index.is_file()
    listed = index.read_text().split()
    for name in MSG_NAMES:
        assert f"msg/{name}.msg" in listed
        assert (share / "deorbit_msgs" / "msg" / f"{name}.msg").is_file()
