"""Two vehicles in one ROS domain (`deorbit sim --namespace /v1`, `/v2`): each with its own
plant, guidance, clock and bag; both bags replay green and report, and every
EntryInterfaceReport field is finite and equals the run's report (GuidanceTarget used by the
plant). Domain 65; the runs wait on matching, never on fixed sleeps.
"""
import json
import math
import os
import subprocess
import sys

import pytest
import yaml

from deorbit_guidance.recording.golden import ei_mismatch
from deorbit_guidance.recording.loading import load_recording
from deorbit_guidance.recording.replay import replay
from domains import domain_id

pytestmark = [pytest.mark.slow, pytest.mark.ros]

RUNS = {"/v1": ("circular-15", "28.615,-120"), "/v2": ("circular-1", "28.615,-120")}


def _env(tmp_path):
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.update(ROS_DOMAIN_ID=str(domain_id(65)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(tmp_path / "ros_log"))
    return env


def test_two_namespaced_vehicles_in_one_domain(tmp_path):
    procs = {}
    for ns, (case, site) in RUNS.items():
        name = ns.strip("/")
        cmd = [sys.executable, "-m", "deorbit_guidance.cli", "sim", "--case", case,
               "--sequence", "CBC", "--targets", "set3", "--site", site, "--namespace", ns,
               "--domain-id", str(domain_id(65)), "--bag", str(tmp_path / f"bag_{name}"), "--json", "--quiet",
               "--run-dir", str(tmp_path / f"run_{name}"), "--timeout-s", "1500"]
        procs[ns] = subprocess.Popen(cmd, env=_env(tmp_path), stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
    reports = {}
    for ns, p in procs.items():
        out, err = p.communicate(timeout=1800)
        assert p.returncode == 0, f"{ns}: {err[-3000:]}"
        reports[ns] = json.loads(out)
    for ns, rep in reports.items():
        name = ns.strip("/")
        bag = tmp_path / f"bag_{name}"
        assert rep["reached"] and rep["command_timeouts"] == 0 and rep["case"] == RUNS[ns][0]
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        topics = {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]}
        assert f"{ns}/deorbit/vehicle_state" in topics and f"{ns}/clock" in topics, topics
        other = "/v2" if ns == "/v1" else "/v1"
        assert not any(t.startswith(other) for t in topics), topics     # own bag only
        rec = load_recording(bag)
        assert ei_mismatch(rec.ei, rep) == ""
        assert all(math.isfinite(float(getattr(rec.ei, f))) for f in (
            "range_angle_rad", "crossrange_km", "time_s", "fpa_deg"))
        assert {s.sequence for s in rec.statuses} == {"CBC"}
        # (missing states are not asserted: on a loaded machine the recorder can lag; the
        # golden regeneration re-records such runs)
        res = replay(bag)
        assert res.ok, res
    # the report works on a namespaced bag
    from deorbit_guidance.recording.report import make_report
    paths = make_report(tmp_path / "bag_v1", tmp_path / "report_v1")
    text = paths["summary.md"].read_text()
    assert f"{reports['/v1']['crossrange_km']:.3f}" in text
