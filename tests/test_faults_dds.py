"""Faults over DDS (issue 15): `deorbit sim` with the guidance node stopped, killed or killed and
respawned, states dropped, duplicated and reordered by the fault relay, the recorder killed and
restarted; the guidance node's answer to SIGINT / SIGTERM. Campaign-scale (each run is a full
DDS flight, ~30-60 s; the dropped states ~3 min): `scripts/dev.sh test-campaign`."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from domains import domain_id

ROOT = Path(__file__).resolve().parents[1]
BURN_MID_S = 2080          # circular-15 to 28.615 N 120 W burns from 2024 s to 2168 s


CASE = ["--case", "circular-15", "--site", "28.615,-120"]
BCB = ["--case", "circular-22", "--sequence", "BCB", "--site", "28.615,23", "--profile", "thesis"]


def _sim(tmp_path, domain, *extra, case=CASE, wait_s="2"):
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "ros"))
    p = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "sim", *case,
                        "--domain-id", str(domain_id(domain)), "--json", "--quiet",
                        "--command-timeout-s", wait_s, "--max-sim-time-s", "8000", "--run-dir", str(tmp_path),
                        "--timeout-s", "600", *extra], capture_output=True, text=True, timeout=900, cwd=ROOT, env=env)
    return p, (json.loads(p.stdout) if p.stdout.strip().startswith("{") else None)


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.ros
def test_guidance_stopped_5_s_mid_burn_cuts_the_engine_and_fails_the_verdict(tmp_path):
    p, rep = _sim(tmp_path, 48, "--fault", f"stop@{BURN_MID_S}:5")
    assert p.returncode == 1 and rep is not None and rep["reached"]
    assert rep["timeouts_burning"] >= 1 and not rep["ok"]
    assert any("during a burn" in r for r in rep["verdict"]["reasons"])


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.ros
def test_guidance_killed_mid_burn_ends_the_run_naming_it(tmp_path):
    p, rep = _sim(tmp_path, 49, "--fault", f"kill@{BURN_MID_S}")
    assert p.returncode == 1 and rep is None
    assert "guidance_node exited" in p.stderr


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.ros
def test_guidance_killed_mid_burn_and_respawned_resumes_its_plan_to_ei(tmp_path):
    p, rep = _sim(tmp_path, 47, "--fault", f"kill@{BURN_MID_S}", "--respawn", wait_s="30")
    assert p.returncode == 0 and rep["ok"], rep and rep["verdict"]
    assert rep["timeouts_burning"] == 0 and len(rep["respawns"]) == 1
    assert abs(rep["verdict"]["fpa_err_deg"]) < 0.02 and abs(rep["verdict"]["speed_err_mps"]) < 2.0
    assert "resuming plan" in (tmp_path / "guidance_node.1.log").read_text()


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.ros
def test_guidance_killed_between_two_burns_and_respawned_reaches_ei(tmp_path):
    p, rep = _sim(tmp_path, 46, "--fault", "kill@1400", "--respawn", case=BCB, wait_s="30")
    assert p.returncode == 0 and rep["ok"], rep and rep["verdict"]
    assert len(rep["respawns"]) == 1 and rep["timeouts_burning"] == 0


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.ros
def test_duplicated_and_out_of_order_states_end_ok(tmp_path):
    p, rep = _sim(tmp_path, 45, "--state-fault", "dup,reorder")
    assert p.returncode == 0 and rep["ok"], rep and rep["verdict"]


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.ros
def test_dropped_states_end_at_ei_or_fail_naming_the_timeouts(tmp_path):
    p, rep = _sim(tmp_path, 43, "--state-fault", "drop=0.1,seed=15", wait_s="0.3")
    assert rep is not None and rep["reached"]
    assert rep["timeouts_coasting"] + rep["timeouts_burning"] > 100        # ~10 % of ~4,000 states
    if p.returncode:
        assert p.returncode == 1 and any("during a burn" in r for r in rep["verdict"]["reasons"])
    else:
        assert rep["ok"]


@pytest.mark.slow
@pytest.mark.ros
def test_recorder_killed_and_restarted_keeps_the_first_bag_readable(tmp_path):
    """The recorder SIGKILLed mid-burn with --respawn: the first bag stays readable (repaired),
    the second holds the EI report, the plant held until the new recorder recorded (no restart
    gap: before, 1,732 of 3,964 states were in neither bag), and no gap is silent: the states
    that neither bag holds (read back here from both bags: what the dead recorder had not yet
    written) are exactly the report's `recording.missing_s`, and the verdict is not ok naming
    them (ok only when the bags hold every state). Cheap: the flight starts 1,800 s into
    circular-15 (`--start-s`), 224 s before ignition."""
    import math

    from deorbit_guidance.recording.info import bag_info
    from deorbit_guidance.recording.reader import read_bag
    from deorbit_guidance.recording.repair import repair, scan_counts
    start_s, kill_s = 1800, BURN_MID_S - 1800 + 16          # mid-burn: the burn is 224-368 s
    state = "/deorbit/vehicle_state"
    bag = tmp_path / "bag"
    p, rep = _sim(tmp_path, 42, "--fault", f"killrec@{kill_s}", "--respawn", "--bag", str(bag),
                  "--start-s", str(start_s))
    assert rep is not None and rep["reached"], p.stderr[-3000:]
    assert rep["bags"] == [str(bag), f"{bag}.1"] and len(rep["respawns"]) == 1
    assert abs(rep["verdict"]["fpa_err_deg"]) < 0.02 and abs(rep["verdict"]["speed_err_mps"]) < 2.0
    assert rep["timeouts_burning"] == 0
    recorded = scan_counts(bag)[state]
    assert 100 < recorded <= kill_s + 1                     # the states up to the kill
    repair(bag)
    assert bag_info(bag)["topics"][state]["count"] == recorded
    assert bag_info(f"{bag}.1")["topics"]["/deorbit/entry_interface_report"]["count"] == 1
    # the states at t = 0, 1, ... before EI that neither bag holds, read back from the bags
    held = {m.message.header.stamp.sec for b in (bag, f"{bag}.1") for m in read_bag(b, [state])}
    expected = set(range(math.ceil(rep["sim_time_s"])))
    missing = sorted(expected - held)
    runs = []
    for k in missing:
        if runs and k == runs[-1][1] + 1:
            runs[-1][1] = k
        else:
            runs.append([k, k])
    cov = rep["recording"]
    assert cov["states_expected"] == len(expected) and cov["states_missing"] == len(missing), cov
    assert cov["missing_s"] == [[float(a), float(b)] for a, b in runs], (cov, runs)
    print(f"recorder killed at t = {kill_s} s: {len(missing)} of {len(expected)} states in no bag "
          f"{runs}; bags {cov['per_bag']}")
    # the plant held for the new recorder: what is missing is the dead recorder's unwritten
    # tail (the states after its last complete chunk) up to the kill, not the restart
    assert [h["released"] for h in cov["plant_holds"]] == [True], cov
    assert all(recorded <= k <= kill_s + 5 for k in missing), runs
    if missing:
        assert p.returncode == 1 and not rep["ok"]
        gap = next(r for r in rep["verdict"]["reasons"] if r.startswith("recording gap"))
        assert f"{len(missing)} of {len(expected)} states" in gap
        assert all((f"{a:g}-{b:g}" if a != b else f"{a:g}") in gap for a, b in runs), gap
    else:
        assert p.returncode == 0 and rep["ok"], rep["verdict"]


@pytest.mark.slow
@pytest.mark.campaign
@pytest.mark.ros
def test_guidance_node_answers_signals_within_1_s(tmp_path):
    from validation.faults import SIGNAL_LIMIT_S, signal_latency
    rows = signal_latency(domain_id=domain_id(44), trials=1, log_dir=tmp_path)
    assert len(rows) == 6
    for r in rows:
        assert max(r["exit_s"]) < SIGNAL_LIMIT_S and r["codes"] == [0] and not r["notes"], r
