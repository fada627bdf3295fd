"""Cross-process DDS smoke test: a VehicleState goes from one process to another.

Isolated per run: ROS_DOMAIN_ID derived from the pid (1..100), discovery kept on this host,
ROS logs in a temp dir. The publisher waits for the subscription to match (no fixed sleeps).
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from domains import domain_id

# the one cheap DDS run kept in the quick subset (~1 s): a broken ROS install shows there
pytestmark = pytest.mark.ros

HELPER = Path(__file__).resolve().parent / "helpers" / "dds_pubsub.py"


def _env(tmp_path):
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; conflicts with the discovery range
    env.update(
        ROS_DOMAIN_ID=str(domain_id()),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(tmp_path / "ros_log"),
        DDS_SMOKE_TIMEOUT_S="20",
        PYTHONUNBUFFERED="1",
    )
    return env


def test_vehicle_state_crosses_processes(tmp_path):
    env = _env(tmp_path)
    cmd = [sys.executable, str(HELPER)]
    sub = subprocess.Popen(cmd + ["sub"], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    pub = subprocess.Popen(cmd + ["pub"], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    try:
        sub_out, _ = sub.communicate(timeout=40)
        pub_out, _ = pub.communicate(timeout=30)
    finally:
        for p in (sub, pub):
            if p.poll() is None:
                p.kill()
                p.wait()
    info = f"domain {env['ROS_DOMAIN_ID']}\n--- sub ---\n{sub_out}\n--- pub ---\n{pub_out}"
    assert sub.returncode == 0, info
    assert "received VehicleState" in sub_out, info
    assert pub.returncode == 0, info
    assert "matched after" in pub_out, info
