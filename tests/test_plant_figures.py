"""The plant's counts and latencies reach the launcher in its EntryInterfaceReport, not in a
log line (cli.launch.plant_figures): the fields survive a serialisation round trip."""
from __future__ import annotations

import math

import pytest

pytestmark = pytest.mark.ros

msg = pytest.importorskip("deorbit_msgs.msg")
serialization = pytest.importorskip("rclpy.serialization")


def _roundtrip(m):
    return serialization.deserialize_message(serialization.serialize_message(m), type(m))


def test_the_ei_report_carries_the_timeout_split_latency_holds_and_waits():
    from deorbit_guidance.cli.launch import plant_figures
    m = msg.EntryInterfaceReport()
    m.command_timeouts, m.timeouts_burning, m.timeouts_coasting = 12, 10, 2
    m.answer_count, m.answer_latency_median_ms, m.answer_latency_p99_ms, m.answer_latency_max_ms = 5, 1.5, 3.25, 4.0
    m.hold_sim_time_s, m.hold_wall_s, m.hold_released = [2080.0, 3000.0], [1.25, 60.0], [True, False]
    m.recorder_waits, m.recorder_wait_s, m.recorder_waits_late = 3, 0.75, 1
    f = plant_figures(_roundtrip(m))
    assert (f["timeouts_burning"], f["timeouts_coasting"]) == (10, 2)
    assert f["answer_latency_ms"] == {"count": 5, "median": 1.5, "p99": 3.25, "max": 4.0}
    assert f["plant_holds"] == [{"sim_t_s": 2080.0, "wall_s": 1.25, "released": True},
                                {"sim_t_s": 3000.0, "wall_s": 60.0, "released": False}]
    assert f["plant_waits"] == {"waits": 3, "wall_s": 0.75, "timed_out": 1}


def test_no_answers_is_a_count_of_zero_not_nan_figures():
    from deorbit_guidance.cli.launch import plant_figures
    m = msg.EntryInterfaceReport()
    m.answer_latency_median_ms = m.answer_latency_p99_ms = m.answer_latency_max_ms = math.nan
    f = plant_figures(_roundtrip(m))
    assert f["answer_latency_ms"] == {"count": 0} and f["plant_holds"] == []

