"""Closed loop over DDS (`deorbit sim`: sim node + guidance node as separate processes)
against the in-process loop (`closed_loop.fly`): the EI report must agree to 1e-6 relative.

Marked slow (out of the quick subset), run by CI's full suite: circular-15 with set5. The
launcher puts the nodes in a domain of their own (--domain-id), waits for matching (the sim
node does not publish its first state before the guidance matched) and for the
transient-local EntryInterfaceReport; no fixed sleeps anywhere.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

from deorbit_guidance.cases import get_case
from deorbit_guidance.closed_loop import fly
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.ei import EI_KEYS
from fake_guidance import FakeGuidance
from ros_harness import PY, REPO, domain_id, ros_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]    # nodes as processes over DDS

COMPARE = EI_KEYS + ("burn_time_s", "propellant_kg", "sim_time_s")
FAKE = str(REPO / "tests" / "helpers" / "fake_guidance.py")


def _same(a, b, rel=1e-6):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-9)


def _launch(tmp_path, offset, extra, timeout_s):
    cmd = [PY, "-m", "deorbit_guidance.cli", "sim", "--json", "--quiet",
           "--domain-id", str(domain_id(offset)), "--run-dir", str(tmp_path / "run"),
           "--timeout-s", str(timeout_s)] + extra
    res = subprocess.run(cmd, env=ros_env(tmp_path, domain_id(offset)), cwd=REPO,
                         capture_output=True, text=True, timeout=timeout_s + 60)
    logs = "".join(f"\n--- {p.name} ---\n{p.read_text(errors='replace')[-3000:]}"
                   for p in sorted((tmp_path / "run").glob("*.log")))
    info = f"rc {res.returncode}\n--- stdout ---\n{res.stdout}\n--- stderr ---\n{res.stderr}{logs}"
    assert res.returncode == 0, info
    return json.loads(res.stdout), info


def _compare(dds, local, info):
    assert dds["reached"] and local["reached"], info
    assert dds["command_timeouts"] == 0, info
    bad = {k: (dds[k], local[k]) for k in COMPARE if not _same(dds[k], local[k])}
    assert not bad, f"DDS vs in-process differ: {bad}\n{info}"


def test_plumbing_with_scripted_guidance_matches_in_process(tmp_path):
    """Launcher + nodes with a scripted guidance (no solver): same report as fly()."""
    dds, info = _launch(tmp_path, 11, ["--case", "circular-15",
                                       "--guidance-node-cmd", f"{PY} {FAKE}"], 60)
    cfg = GuidanceConfig()
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    local = fly(cfg, r, v, guidance=FakeGuidance(cfg))
    _compare(dds, local, info)
    assert dds["burn_time_s"] > 100.0


def test_closed_loop_dds_matches_in_process(tmp_path):
    """The real guidance: circular-15, set5, CBC over DDS vs in-process, recorded into a bag
    that replays within the default tolerances.

    The site (28.615 N, 120 W) keeps the manual coast short (~1255 s; at KSC it is ~6 h),
    so the whole case is ~3200 s of simulated time.
    """
    bag = tmp_path / "bag"
    args = ["--case", "circular-15", "--targets", "set5", "--sequence", "CBC",
            "--site", "28.615,-120", "--bag", str(bag)]
    dds, info = _launch(tmp_path, 12, args, 120)
    cfg = GuidanceConfig.from_params({"targets.set": "set5", "guidance.sequence": "CBC",
                                      "site.name": "custom", "site.lat_deg": 28.615,
                                      "site.lon_deg": -120.0})
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    local = fly(cfg, r, v, cfg.vehicle.mass_kg)
    _compare(dds, local, info)
    assert abs(dds["altitude_m"] - 120e3) < 1.0, info
    # set5 targets reached in closed loop
    assert abs(dds["speed_mps"] - cfg.targets.speed_mps) < 1.0, info
    assert abs(dds["fpa_deg"] - cfg.targets.fpa_deg) < 0.01, info
    # the recorder process (`python -m deorbit_guidance.cli.record`) wrote a bag that replays
    assert dds["bag"] == str(bag), info
    _check_sim_time_order(bag)
    res = subprocess.run([PY, "-m", "deorbit_guidance.cli", "replay", str(bag), "--json"],
                         cwd=REPO, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, f"{res.stdout[-3000:]}\n{res.stderr[-2000:]}\n{info}"
    rep = json.loads(res.stdout)
    assert rep["ok"] and rep["case"] == "circular-15" and rep["states"] > 1000


def _check_sim_time_order(bag):
    """A `deorbit sim` bag: in log-time order (recording.order), log times are sim time (the
    recorder's /clock) never before the header stamp, publish_time the stamp."""
    from mcap.reader import make_reader

    from deorbit_guidance.recording.order import check_bag
    for rep in check_bag(bag):
        assert rep.ok, rep.summary()
    lag = {}
    from deorbit_guidance.interfaces import EI_TOPIC, TARGET_TOPIC
    latched = {"/" + EI_TOPIC, "/" + TARGET_TOPIC}        # interfaces.EI_QOS, TARGET_QOS: transient local
    with open(bag / f"{bag.name}_0.mcap", "rb") as f:
        for _, ch, m in make_reader(f).iter_messages():
            d = m.log_time - m.publish_time
            # sim time, not wall time (an epoch would be ~1.7e18 ns); a status answers a state some
            # sim seconds old under load; a latched message reaches the recorder when it matches
            # the publisher, which on a loaded machine can be hundreds of sim seconds later (CI once:
            # the target stamped 0 s, received at 448 s)
            limit = 86400 * 10**9 if ch.topic in latched else 60 * 10**9
            assert 0 <= d <= limit, (ch.topic, m.log_time, m.publish_time)
            lag[ch.topic] = max(lag.get(ch.topic, 0), d)
    assert lag["/clock"] == 0 and set(lag) >= {"/deorbit/vehicle_state", "/clock"}

