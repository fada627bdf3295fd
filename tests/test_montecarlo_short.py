"""Short Monte Carlo campaigns that fly to EI, in CI (issue 29, items 1 and 5).

Every run of these campaigns starts 25,440 s into circular-15 (`start_s`, `deorbit montecarlo
--start-s`: the case's state coasted two-body, the Earth turned by omega*S), ~65 s before the
ignition of the earliest pass, and flies the burn and the final coast to EI (~2,000 s of
simulated time, a few seconds each) with the default dispersions, a Kepler plant and Keplerian
guidance. Slow (CI), not campaign:

- 1 and 2 workers give identical rows, every run reaching EI in the corridor;
- a dask worker process SIGKILLed mid-campaign loses no run and records none twice: the campaign
  finishes to the same rows (dask re-runs the killed worker's run on another worker);
- `--rerun` of one run over DDS records a bag that gives the same row and replays green.

The quick test here checks what a run whose task is lost for good (past dask's retries) leaves:
no row, exit 1 naming it, and `--resume` flies it. The campaign-length versions (the full
circular-15 day, J2-J4) stay in tests/test_montecarlo.py and tests/test_montecarlo_dds.py.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from deorbit_guidance.cli.main import main
from deorbit_guidance.montecarlo import campaign as campaign_mod
from deorbit_guidance.montecarlo import results as results_mod
from deorbit_guidance.montecarlo.campaign import (
    PARTIAL,
    CampaignIncomplete,
    read_rows,
    run_campaign,
)
from deorbit_guidance.montecarlo.distributed import open_client
from deorbit_guidance.montecarlo.run import DEFAULT_SETTINGS, VOLATILE, blank_row
from domains import domain_id
from sim_node.dispersions import default_spec_path, parse_spec, run_seed

ROOT = Path(__file__).resolve().parents[1]
SPEC = parse_spec(default_spec_path().read_text())
START_S = 25440.0             # circular-15 (ksc): the earliest pass lights at ~25,505 s
SHORT = dict(DEFAULT_SETTINGS, plant_gravity="kepler", guidance_gravity="kepler", start_s=START_S,
             opportunity="earliest", max_sim_time_s=4000.0, timeout_s=600.0)
SEED, RUNS = 11, 4
KILL_RUNS = 2                 # one worker is killed 1 s into its run: the run is flown again
CLI_SHORT = ["--plant-gravity", "kepler", "--guidance-gravity", "kepler", "--start-s", f"{START_S:g}",
             "--opportunity", "earliest", "--max-sim-time-s", "4000"]


def _strip(rows):
    return {i: {k: v for k, v in r.items() if k not in VOLATILE} for i, r in rows.items()}


def _lines(out: Path) -> list:
    return [json.loads(x)["run_id"] for x in (out / PARTIAL).read_text().splitlines() if x.strip()]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The short campaign on one worker: its directory and rows. Flown once per test session
    even when pytest-xdist spreads these tests over its workers: the first to get here flies it,
    under a lock in the session's temp root (shared by the workers of one session), the others
    read it."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    out = root / "mc_short_reference"
    with open(root / "mc_short_reference.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / "done").exists():
            shutil.rmtree(out, ignore_errors=True)
            run_campaign(out, SHORT, SPEC, SEED, RUNS, workers=1)
            (out / "done").write_text("")
    return out, read_rows(out / PARTIAL)


def _assert_reached_in_corridor(rows):
    assert sorted(rows) == list(range(RUNS))
    for i, r in rows.items():
        assert r["status"] == "reached" and r["success"], (i, r["status"], r["reason"], r["corridor_violations"])
        assert r["burn_time_s"] > 100.0 and r["propellant_kg"] > 1000.0       # the burn was flown
        assert abs(r["fpa_err_deg"]) < 0.02 and abs(r["speed_err_mps"]) < 2.0
        assert r["opportunity"] == 0 and r["retargets"] == 0
        assert r["sim_time_s"] < 2500.0                                       # the short start
    assert len({r["d_engine_thrust_scale"] for r in rows.values()}) == RUNS   # dispersed


@pytest.fixture(scope="module")
def two_workers():
    """A LocalCluster of two single-threaded worker processes (the engine's own), shared by the
    two-worker tests of this module."""
    with open_client(workers=2) as client:
        client.wait_for_workers(2, timeout=120)
        yield client


@pytest.mark.slow
def test_short_campaign_reaches_ei_with_identical_rows_on_one_and_two_workers(reference, two_workers, tmp_path):
    out1, rows1 = reference
    _assert_reached_in_corridor(rows1)
    two_workers.wait_for_workers(2, timeout=120)
    run_campaign(tmp_path, SHORT, SPEC, SEED, RUNS, client=two_workers)
    rows2 = read_rows(tmp_path / PARTIAL)
    assert _strip(rows2) == _strip(rows1)
    assert sorted(_lines(tmp_path)) == list(range(RUNS))


@pytest.mark.slow
def test_worker_killed_mid_campaign_loses_no_run_and_records_none_twice(reference, two_workers, tmp_path):
    """SIGKILL of one dask worker process (not the driver) while it flies a run: the nanny
    starts a new worker, the scheduler gives the run to a worker again, the campaign ends with
    every run's row once, equal to the one-worker campaign's."""
    client = two_workers
    client.wait_for_workers(2, timeout=120)
    pids = client.run(os.getpid)
    killed: dict = {}

    def killer():
        # as soon as both workers fly a run, and 1 s into it: kill one of them
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            busy = {a: ks for a, ks in client.processing().items() if ks}
            if len(busy) == len(pids):
                time.sleep(1.0)
                busy = {a: ks for a, ks in client.processing().items() if ks}
                if busy:
                    addr = max(busy, key=lambda a: len(busy[a]))
                    killed.update(addr=addr, pid=pids[addr], keys=list(busy[addr]))
                    os.kill(pids[addr], signal.SIGKILL)
                return
            time.sleep(0.1)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    run_campaign(tmp_path, SHORT, SPEC, SEED, KILL_RUNS, client=client)
    thread.join(timeout=5)
    after = client.run(os.getpid)
    assert killed and killed["keys"], "no worker was flying a run"
    assert killed["pid"] not in after.values()                # that process is gone, a new one took over
    rows = read_rows(tmp_path / PARTIAL)
    assert sorted(_lines(tmp_path)) == list(range(KILL_RUNS))  # every run once: none lost, none twice
    ref = _strip(reference[1])
    assert _strip(rows) == {i: ref[i] for i in range(KILL_RUNS)}   # and each is the run's own row


def test_a_run_whose_task_is_lost_for_good_is_no_row_and_resume_flies_it(tmp_path, monkeypatch, capsys):
    """A task that dask gives up on (KilledWorker: its workers kept dying) is the machinery's
    failure, not the run's: no row, exit 1 with one line naming it, and --resume flies it (quick:
    the engine is replaced by one that flies nothing)."""
    flown: list = []

    def fake_tasks(client, tasks, fn, tag="task"):
        for key, (_settings, _text, rid, seed) in tasks:
            flown.append(rid)
            if rid == 2 and lose:
                yield key, "error", "KilledWorker: attempted to run task mc-run-2 on 4 different workers"
            else:
                yield key, "result", blank_row(rid, seed, None, "reached")

    monkeypatch.setattr(campaign_mod, "run_tasks", fake_tasks)
    monkeypatch.setattr(campaign_mod, "open_client", lambda workers, scheduler: contextlib.nullcontext())
    monkeypatch.setattr(results_mod, "write_results", lambda out, meta, spec, rows: [])   # no plots
    lose = True
    with pytest.raises(CampaignIncomplete, match="run ids 2; --resume") as exc:
        run_campaign(tmp_path / "a", SHORT, SPEC, SEED, RUNS, workers=1)
    assert list(exc.value.lost) == [2] and sorted(_lines(tmp_path / "a")) == [0, 1, 3]
    out = tmp_path / "b"
    argv = ["montecarlo", "--runs", str(RUNS), "--seed", str(SEED), "--workers", "1", "--out", str(out),
            "--quiet", *CLI_SHORT]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run ids 2" in err[0] and "KilledWorker" in err[0], err
    assert sorted(read_rows(out / PARTIAL)) == [0, 1, 3]
    lose, flown[:] = False, []
    assert main(argv + ["--resume"]) == 0
    assert flown == [2]                                        # only the run that had no row
    assert sorted(_lines(out)) == [0, 1, 2, 3]
    assert read_rows(out / PARTIAL)[2]["seed"] == run_seed(SEED, 2)


@pytest.mark.slow
@pytest.mark.ros
def test_short_campaign_rerun_over_dds_gives_its_row_and_a_bag_that_replays_green(reference, tmp_path):
    pytest.importorskip("rclpy")
    pytest.importorskip("deorbit_msgs")
    out, rows = reference
    bag = tmp_path / "bag"
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "ros_log"))
    res = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "montecarlo", "--rerun", "1",
                          "--out", str(out), "--bag", str(bag), "--domain-id", str(domain_id(72))],
                         capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "reproduces its recorded row exactly" in res.stderr
    row = json.loads(res.stdout)
    assert {k: v for k, v in row.items() if k not in VOLATILE} == _strip(rows)[1]
    assert row["status"] == "reached" and row["success"]
    rep = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "replay", str(bag), "--json"],
                         capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)
    assert rep.returncode == 0, rep.stdout[-3000:] + rep.stderr[-2000:]
    assert json.loads(rep.stdout)["ok"]


def test_start_s_bad_input_exits_2_with_one_line(tmp_path, capsys):
    for extra, words in ((["--start-s", "-5"], "--start-s must be in 0..604800"),
                         (["--start-s", "nan"], "--start-s must be in"),
                         (["--start-s", "100", "--plant-gravity", "j2"], "needs --plant-gravity kepler")):
        assert main(["montecarlo", "--runs", "2", "--out", str(tmp_path / "o"), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err


def test_start_s_is_the_case_later_on_its_own_trajectory_and_a_setting_of_the_campaign():
    """A run's start_s: the case's state coasted two-body and the Earth turned by omega*S (the
    site where it is S s into the case), as `deorbit sim --start-s`; campaigns recorded before
    the setting flew from t = 0."""
    import numpy as np

    from deorbit_guidance.cases import get_case
    from deorbit_guidance.kepler import coast_si
    from deorbit_guidance.montecarlo.run import config_of, initial_conditions, settings_of
    from deorbit_guidance.site import site_unit_vector
    from sim_node.dispersions import draw
    draws = draw(SPEC, run_seed(SEED, 0))
    cfg0, r0, v0, m0 = initial_conditions(dict(SHORT, start_s=0.0), draws)
    cfg1, r1, v1, m1 = initial_conditions(SHORT, draws)
    r, v = coast_si(*get_case("circular-15").state(cfg0.profile.mu_m3ps2), START_S, cfg0.profile.mu_m3ps2)
    assert np.allclose(r1, r, rtol=0, atol=1e-6) and np.allclose(v1, v, rtol=0, atol=1e-9) and m1 == m0
    assert np.allclose(r0, get_case("circular-15").state(cfg0.profile.mu_m3ps2)[0], rtol=0, atol=0)
    a = site_unit_vector(cfg0.site, cfg0.profile, START_S)
    b = site_unit_vector(cfg1.site, cfg1.profile, 0.0)
    assert float(np.linalg.norm(np.cross(a, b))) < 1e-9 and float(np.dot(a, b)) > 0
    assert config_of(SHORT) == cfg1
    legacy = {k: v for k, v in SHORT.items() if k != "start_s"}
    assert settings_of(legacy)["start_s"] == 0.0
