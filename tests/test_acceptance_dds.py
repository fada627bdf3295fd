"""Fault and convex acceptance over DDS in CI (issue 29, item 1): short flights, each a burn to EI.

`deorbit sim` as separate processes (sim node, guidance node, recorder) in a domain of this
xdist worker (tests/helpers/domains.py), started shortly before ignition with `--start-s` (the
case's state coasted two-body, the Earth turned by omega*S) instead of hours of manual coast:

- elliptic-1 to 28.615 N 23 E from 57,800 s (the golden bag elliptic-1-cbc's pass, `--opportunity
  earliest`): burn ~105-408 s, EI at ~1,163 s. The guidance SIGSTOPped mid-burn for 5 s (the
  plant waits 2 s for each command): the engine is off within 3 s of sim time (read from the bag),
  `deorbit sim` exits 1 naming the burn timeouts, and no process of the run is left. SIGKILLed
  mid-burn with `--respawn`: the restarted node resumes its plan, EI on target.
  The recorder SIGSTOPped for 3 s: the plant waits for it, the bag holds every message.
- circular-15 to 28.615 N 120 W from 1,950 s (burn ~74-218 s, EI at ~2,014 s): `--method convex`
  reaches EI within 0.02 deg / 2 m/s with no command timeout in the burn.

The full-length versions (and the other fault rows) stay campaign tests (tests/test_faults_dds.py,
tests/test_convex.py).
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from domains import domain_id

pytestmark = [pytest.mark.slow, pytest.mark.ros]
ROOT = Path(__file__).resolve().parents[1]
ELLIPTIC = ["--case", "elliptic-1", "--sequence", "CBC", "--targets", "set3", "--site", "28.615,23",
            "--start-s", "57800", "--opportunity", "earliest"]
BURN_MID_S = 250             # elliptic-1 from 57,800 s burns from ~105 s to ~408 s
CONVEX = ["--case", "circular-15", "--targets", "set3", "--site", "28.615,-120", "--start-s", "1950",
          "--opportunity", "earliest", "--method", "convex"]


def _sim(tmp_path, domain, case, *extra, wait_s="2"):
    pytest.importorskip("rclpy")
    pytest.importorskip("deorbit_msgs")
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "ros"))
    p = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "sim", *case,
                        "--domain-id", str(domain_id(domain)), "--json", "--quiet",
                        "--command-timeout-s", wait_s, "--max-sim-time-s", "4000", "--timeout-s", "600",
                        "--run-dir", str(tmp_path / "run"), *extra],
                       capture_output=True, text=True, timeout=900, cwd=ROOT, env=env)
    return p, (json.loads(p.stdout) if p.stdout.strip().startswith("{") else None)


def _left_running(tmp_path) -> list:
    """Processes whose command line names this test's directory (every node of the run gets its
    parameter file, bag or log from there)."""
    left = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if str(tmp_path) in cmd and int(pid) != os.getpid():
            left.append(f"{pid}: {cmd[:200]}")
    return left


def _assert_on_target(rep):
    assert rep["reached"] and rep["ok"], rep["verdict"]
    assert abs(rep["verdict"]["fpa_err_deg"]) < 0.02 and abs(rep["verdict"]["speed_err_mps"]) < 2.0
    assert rep["timeouts_burning"] == 0


def test_guidance_sigstopped_mid_burn_engine_off_within_3_s_exit_1_nothing_left(tmp_path):
    from deorbit_guidance.recording.loading import load_recording
    bag = tmp_path / "bag"
    p, rep = _sim(tmp_path, 61, ELLIPTIC, "--fault", f"stop@{BURN_MID_S}:5", "--bag", str(bag))
    assert p.returncode == 1, p.stderr[-2000:]
    assert rep is not None and rep["reached"] and not rep["ok"]
    assert rep["timeouts_burning"] >= 1
    assert any("during a burn" in r for r in rep["verdict"]["reasons"]), rep["verdict"]
    (fault,) = rep["faults"]
    t_stop = fault["sim_t_s"]                     # the last answer the launcher saw before SIGSTOP
    assert fault["action"] == "stop" and BURN_MID_S <= t_stop
    # the first state the stopped guidance did not answer, as the plant logs it (a first plan
    # slower than the plant's 2 s wait may have cost a coasting timeout at t = 0 already)
    log = (tmp_path / "run" / "sim_node.log").read_text()
    missed = [float(t) for t in re.findall(r"no ThrustCommand for t=([0-9.]+) s", log)]
    t_miss = min(t for t in missed if t >= t_stop)
    assert t_miss < t_stop + 30
    states = load_recording(bag).states
    burning = [s.t_s for s in states if s.engine_on]
    assert burning[0] < t_miss < burning[-1]                      # stopped mid-burn
    assert {s.t_s: s.engine_on for s in states}[t_miss]            # firing when it stopped answering
    off = min(s.t_s for s in states if s.t_s > t_miss and not s.engine_on)
    assert off - t_miss <= 3.0, f"engine still on {off - t_miss:.1f} s after the guidance stopped"
    assert _left_running(tmp_path) == []


def test_guidance_sigkilled_mid_burn_and_respawned_reaches_ei_on_target(tmp_path):
    p, rep = _sim(tmp_path, 62, ELLIPTIC, "--fault", f"kill@{BURN_MID_S}", "--respawn", wait_s="30")
    assert p.returncode == 0, p.stderr[-2000:]
    _assert_on_target(rep)
    (resp,) = rep["respawns"]
    assert resp["node"] == "guidance_node" and BURN_MID_S <= resp["sim_t_s"] < 408
    assert 250.0 < rep["burn_time_s"] < 350.0                    # one burn, flown to its end
    assert "resuming plan" in (tmp_path / "run" / "guidance_node.1.log").read_text()
    assert _left_running(tmp_path) == []


def test_convex_method_over_dds_reaches_ei_on_target(tmp_path):
    p, rep = _sim(tmp_path, 63, CONVEX, wait_s="30")
    assert p.returncode == 0, p.stderr[-2000:]
    _assert_on_target(rep)
    assert 100.0 < rep["burn_time_s"] < 200.0 and rep["sim_time_s"] < 2500.0
    assert _left_running(tmp_path) == []


def test_recorder_sigstopped_3_s_the_plant_waits_and_the_bag_holds_every_message(tmp_path):
    """The recorder is part of the step: stopped 3 s at t = 100 s, the plant does not run on
    without it, and the bag holds every state, command and status: the verdict is ok. The plant
    is held back in one of two ways: it waits for the recorder's acknowledgement once it is
    recorder_window_s ahead, or, on a loaded machine, DDS's reliable flow control already slows
    its publishing to the stopped reader so much that it never gets that far ahead (CI, twice:
    0 waits, the stopped recorder receiving ~80 steps' messages late). Either way no wait may
    time out (the plant going on without the recorder). circular-15 to 28.615 N 120 W: about
    2,500 s of flight after the stop."""
    from deorbit_guidance.recording.loading import load_recording
    bag = tmp_path / "bag"
    p, rep = _sim(tmp_path, 67, ["--case", "circular-15", "--site", "28.615,-120"], "--fault", "stoprec@100:3",
                  "--bag", str(bag), wait_s="30")
    assert p.returncode == 0, p.stderr[-2000:]
    _assert_on_target(rep)
    (fault,) = rep["faults"]
    assert fault["action"] == "stoprec" and fault["sim_t_s"] < rep["sim_time_s"] - 400, fault
    cov = rep["recording"]
    assert cov["states_missing"] == 0 and cov["states_expected"] == math.ceil(rep["sim_time_s"]), cov
    rec = load_recording(bag)
    assert len(rec.states) == len(rec.commands) == len(rec.statuses) == cov["states_expected"]
    log = (tmp_path / "run" / "sim_node.log").read_text()
    waits = re.search(r"the plant waited for it (\d+) times, ([0-9.]+) s in all \((\d+) without", log)
    assert waits and int(waits[3]) == 0, log[-2000:]
    print(f"recorder stopped 3 s: the plant waited {waits[1]} times, {waits[2]} s")
    assert _left_running(tmp_path) == []
