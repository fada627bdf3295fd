"""The navigation node over DDS: `deorbit montecarlo --rerun ID --bag DIR` flies a run with the sim
node's DispersedPlant, the navigation node and the guidance node, records it, and gives the
in-process row exactly; the guidance saw the navigated states (the recorded states are the
navigation model's output, not the plant's truth); the bag replays green (open loop)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from deorbit_guidance.montecarlo.campaign import PARTIAL, append_row, prepare
from deorbit_guidance.montecarlo.run import DEFAULT_SETTINGS, VOLATILE, fly_run, initial_conditions
from domains import domain_id
from sim_node.dispersions import default_spec_path, draw, parse_spec, run_seed
from sim_node.navigation import Navigation

pytestmark = [pytest.mark.slow, pytest.mark.ros, pytest.mark.campaign]
DOMAIN_ID = domain_id(71)
SETTINGS = dict(DEFAULT_SETTINGS, plant_gravity="kepler", guidance_gravity="kepler",
                max_sim_time_s=60.0)


def test_rerun_over_dds_with_the_navigation_node(tmp_path):
    pytest.importorskip("rclpy")
    pytest.importorskip("deorbit_msgs")
    spec = parse_spec(default_spec_path().read_text())
    out = tmp_path / "c"
    prepare(out, SETTINGS, spec, 5, 2, resume=False)
    seed = run_seed(5, 1)
    row = fly_run(SETTINGS, spec.text, 1, seed)
    append_row(out / PARTIAL, row)
    bag = tmp_path / "bag"
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "ros_log"))
    res = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "montecarlo", "--rerun", "1",
                          "--out", str(out), "--bag", str(bag), "--domain-id", str(DOMAIN_ID)],
                         capture_output=True, text=True, timeout=900, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "reproduces its recorded row exactly" in res.stderr
    dds_row = json.loads(res.stdout)
    assert {k: v for k, v in dds_row.items() if k not in VOLATILE} == \
           {k: v for k, v in json.loads(json.dumps(row)).items() if k not in VOLATILE}

    from deorbit_guidance.recording.loading import load_recording
    rec = load_recording(bag)
    draws = draw(spec, seed)
    _, r0, v0, m0 = initial_conditions(SETTINGS, draws)
    nav = Navigation.from_draws(spec.nav_process, draws, seed)
    rn, vn, mn = nav.measure(0.0, r0, v0, m0)
    first = rec.states[0]
    assert first.t_s == 0.0
    assert list(first.r) == rn.tolist() and list(first.v) == vn.tolist() and first.mass_kg == mn
    assert np.linalg.norm(np.array(first.r) - r0) > 1.0          # not the truth
    assert rec.run_config["dispersions"]["seed"] == str(seed)

    rep = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "replay", str(bag),
                          "--mode", "open", "--json"], capture_output=True, text=True, timeout=900)
    assert rep.returncode == 0, rep.stdout[-3000:] + rep.stderr[-2000:]
    assert json.loads(rep.stdout)["ok"]
