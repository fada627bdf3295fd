"""Faults over DDS (issue 15): `deorbit sim` with the guidance node stopped or killed mid-burn.
Slow (each run is a full DDS flight of circular-15 to the golden bags' site, ~30-60 s)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BURN_MID_S = 2080          # circular-15 to 28.615 N 120 W burns from 2024 s to 2168 s


def _sim(tmp_path, domain, *extra):
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "ros"))
    p = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "sim", "--case", "circular-15",
                        "--site", "28.615,-120", "--domain-id", str(domain), "--json", "--quiet",
                        "--command-timeout-s", "2", "--max-sim-time-s", "8000", "--run-dir", str(tmp_path),
                        *extra], capture_output=True, text=True, timeout=900, cwd=ROOT, env=env)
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
