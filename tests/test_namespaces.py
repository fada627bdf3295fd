"""Two vehicles in one ROS domain (`deorbit sim --namespace /v1`, `/v2`): each with its own
plant, guidance, clock and bag; both bags replay green and report, and every
EntryInterfaceReport field is finite and equals the run's report (GuidanceTarget used by the
plant). Each vehicle starts a few orbits into its case (tests/helpers/flights.py: the
state coasted, the site moved with the Earth), so the runs fly their burn and final coast but
not hours of manual coast. The runs wait on matching, never on fixed sleeps.
"""
import json
import math
import os
import subprocess
import sys

import pytest
import yaml

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.recording.golden import ei_mismatch
from deorbit_guidance.recording.loading import load_recording
from deorbit_guidance.recording.replay import replay
from domains import domain_id
from flights import later_start, periods, site_arg, state_arg

pytestmark = [pytest.mark.slow, pytest.mark.ros]

# namespace: (case, site, whole orbits of manual coast skipped). Flown from t = 0, circular-15
# ignites at 1990 s (within its first orbit: nothing to skip); circular-1, 22 orbits in, flies
# its policy's pass in ~5,500 s. (From 6 orbits in, the next pass would end its burn less
# than 600 s before EI and the policy's pass was 62,365 s ahead: a 250,000-message bag.)
RUNS = {"/v1": ("circular-15", (28.615, -120.0), 0), "/v2": ("circular-1", (28.615, -120.0), 22)}


def _start(case, site, orbits):
    """(--state, --site) of `case` started `orbits` whole orbits in."""
    cfg = GuidanceConfig.from_params({"targets.set": "set3", "guidance.sequence": "CBC", "site.name": "custom",
                                      "site.lat_deg": site[0], "site.lon_deg": site[1]})
    r, v = get_case(case).state(cfg.profile.mu_m3ps2)
    cfg, r, v = later_start(cfg, r, v, periods(cfg, r, v, orbits))
    return state_arg(r, v), site_arg(cfg)


def _env(tmp_path):
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.update(ROS_DOMAIN_ID=str(domain_id(65)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(tmp_path / "ros_log"))
    return env


def test_two_namespaced_vehicles_in_one_domain(tmp_path):
    procs = {}
    states = {}
    for ns, (case, site, orbits) in RUNS.items():
        name = ns.strip("/")
        states[ns], site_lon = _start(case, site, orbits)
        cmd = [sys.executable, "-m", "deorbit_guidance.cli", "sim", "--state", states[ns],
               "--sequence", "CBC", "--targets", "set3", "--site", site_lon, "--namespace", ns,
               "--domain-id", str(domain_id(65)), "--bag", str(tmp_path / f"bag_{name}"), "--json", "--quiet",
               "--run-dir", str(tmp_path / f"run_{name}"), "--timeout-s", "1500"]
        procs[ns] = subprocess.Popen(cmd, env=_env(tmp_path), stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
    reports = {}
    for ns, p in procs.items():
        out, err = p.communicate(timeout=1800)
        assert p.returncode == 0, f"{ns}: {err[-3000:]}\n{out[-3000:]}"
        reports[ns] = json.loads(out)
    for ns, rep in reports.items():
        name = ns.strip("/")
        bag = tmp_path / f"bag_{name}"
        assert rep["reached"] and rep["command_timeouts"] == 0 and rep["case"] == "state"
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        topics = {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]}
        assert f"{ns}/deorbit/vehicle_state" in topics and f"{ns}/clock" in topics, topics
        other = "/v2" if ns == "/v1" else "/v1"
        assert not any(t.startswith(other) for t in topics), topics     # own bag only
        rec = load_recording(bag)
        first = rec.states[0]                     # this vehicle's own start (not the other's)
        assert ",".join(repr(float(c)) for c in (*first.r, *first.v)) == states[ns]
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
