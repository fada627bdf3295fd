"""Monte Carlo: dispersion spec and seeds, navigation error model, dispersed engine, results, CLI
bad input (quick); and small real campaigns (slow): 1 and 2 workers give identical rows, a killed
driver loses nothing with --resume, a rerun reproduces its row, an external dask scheduler with
two `dask worker` processes."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from deorbit_guidance.cases import get_case
from deorbit_guidance.cli.main import main
from deorbit_guidance.montecarlo.campaign import PARTIAL, read_rows, run_campaign
from deorbit_guidance.montecarlo.results import clopper_pearson, failure_category, render_summary
from deorbit_guidance.montecarlo.run import DEFAULT_SETTINGS, VOLATILE, corridor_check
from sim_node.dispersions import (
    QUANTITIES,
    DispersionError,
    default_spec_path,
    draw,
    load_spec,
    parse_spec,
    run_seed,
)
from sim_node.engine_errors import DispersedPlant, EngineErrors
from sim_node.navigation import Navigation, rtn_basis
from sim_node.plant import Plant

ROOT = Path(__file__).resolve().parents[1]
SPEC_TEXT = default_spec_path().read_text()
SMALL = dict(DEFAULT_SETTINGS, plant_gravity="kepler", guidance_gravity="kepler",
             max_sim_time_s=120.0, timeout_s=600.0)


# --- spec, seeds, draws -------------------------------------------------------------------
def test_default_spec_has_every_quantity_with_a_source():
    spec = load_spec(default_spec_path())
    assert set(spec.quantities) == set(QUANTITIES)
    assert all(q.source.strip() for q in spec.quantities.values())
    assert spec.nav_process.source and spec.corridor_source


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace("engine.thrust_scale:", "engine.thrust_scal:"), "missing quantity"),
    (lambda t: t.replace("dist: uniform", "dist: gamma"), "dist must be one of"),
    (lambda t: t.replace("model: gauss_markov", "model: kalman"), "navigation_process.model"),
    (lambda t: t.replace("fpa_err_deg: [-0.1, 0.1]", "fpa_err_deg: [0.1, -0.1]"), "low must be <= high"),
    (lambda t: t.replace("sigma: 0.01, low: 0.95", "sigma: -0.01, low: 0.95"), "sigma must be >= 0"),
    (lambda t: "[1, 2", "not valid YAML"),
])
def test_bad_specs_say_why(edit, words):
    with pytest.raises(DispersionError, match=words):
        parse_spec(edit(SPEC_TEXT))


def test_run_seed_is_the_spawned_child_and_independent_of_the_count():
    kids = np.random.SeedSequence(7).spawn(5)
    for i, k in enumerate(kids):
        assert run_seed(7, i) == int(k.generate_state(1, np.uint64)[0])
    assert len({run_seed(7, i) for i in range(1000)}) == 1000


def test_draws_are_per_quantity_streams():
    spec = parse_spec(SPEC_TEXT)
    a = draw(spec, 123)
    assert a == draw(spec, 123) and a != draw(spec, 124)
    # another distribution for one quantity leaves the draws of the others as they were
    other = parse_spec(SPEC_TEXT.replace("dist: uniform, low: 0.0, high: 0.4", "dist: uniform, low: 1.0, high: 2.0"))
    b = draw(other, 123)
    assert 1.0 <= b["engine.ignition_delay_s"] <= 2.0
    assert {k: v for k, v in a.items() if k != "engine.ignition_delay_s"} == \
           {k: v for k, v in b.items() if k != "engine.ignition_delay_s"}
    many = [draw(spec, run_seed(3, i)) for i in range(400)]
    ts = np.array([d["engine.thrust_scale"] for d in many])
    assert abs(ts.mean() - 1.0) < 0.003 and 0.008 < ts.std() < 0.012 and ts.min() >= 0.95


# --- navigation -----------------------------------------------------------------------------
def _state():
    return get_case("circular-15").state()


def test_initial_error_is_in_the_orbit_frame():
    r, v = _state()
    proc = parse_spec(SPEC_TEXT.replace("model: gauss_markov", "model: none")).nav_process
    nav = Navigation(proc, [10.0, -20.0, 30.0, 0.1, -0.2, 0.3], seed=1, mass_bias_kg=50.0)
    rn, vn, mn = nav.measure(0.0, r, v, 90000.0)
    b = rtn_basis(r, v)
    np.testing.assert_allclose(b @ (rn - r), [10.0, -20.0, 30.0], atol=1e-6)
    np.testing.assert_allclose(b @ (vn - v), [0.1, -0.2, 0.3], atol=1e-9)
    assert mn == 90000.0 - 50.0
    assert nav.measure(0.0, r, v, 90000.0) is nav.measure(0.0, r, v, 90000.0)  # same t: same answer
    with pytest.raises(ValueError, match="time order"):
        nav.measure(-1.0, r, v, 90000.0)


def test_gauss_markov_statistics():
    r, v = _state()
    proc = parse_spec(SPEC_TEXT).nav_process          # gauss_markov, tau 600 s
    errs = []
    for seed in range(40):
        nav = Navigation(proc, np.zeros(6), seed=seed)
        e = []
        for k in range(3000):
            rn, _, _ = nav.measure(float(k), r, v, 1.0)
            e.append(rtn_basis(r, v) @ (rn - r))
        errs.append(np.array(e))
    errs = np.array(errs)                                # (seed, time, axis)
    late = errs[:, 2000:, :]
    sig = np.array(proc.position_sigma_m)
    np.testing.assert_allclose(late.std(axis=(0, 1)), sig, rtol=0.25)
    # correlation over tau ~ exp(-1)
    x = errs[:, 2000, 1]
    y = errs[:, 2600, 1]
    rho = np.corrcoef(np.r_[x, errs[:, 1000, 1]], np.r_[y, errs[:, 1600, 1]])[0, 1]
    assert 0.1 < rho < 0.7


def test_bias_noise_is_bias_plus_white_noise():
    r, v = _state()
    proc = parse_spec(SPEC_TEXT.replace("model: gauss_markov", "model: bias_noise")).nav_process
    nav = Navigation(proc, [100.0, 0, 0, 0, 0, 0], seed=5)
    e = np.array([rtn_basis(r, v) @ (nav.measure(float(k), r, v, 1.0)[0] - r) for k in range(4000)])
    assert abs(e[:, 0].mean() - 100.0) < 1.0
    assert abs(e[:, 0].std() - proc.position_sigma_m[0]) < 0.6
    assert abs(np.corrcoef(e[:-1, 1], e[1:, 1])[0, 1]) < 0.06


# --- dispersed engine -------------------------------------------------------------------------
def _burn_plants(errors, steps):
    r, v = _state()
    d = tuple(-v / np.linalg.norm(v))
    pl = DispersedPlant(r, v, errors=errors)
    for on, sw in steps:
        pl.advance(1.0, on, d, sw)
    return pl, d


def test_no_errors_is_the_plant_to_the_bit():
    r, v = _state()
    d = tuple(-v / np.linalg.norm(v))
    a, b = Plant(r, v), DispersedPlant(r, v, errors=EngineErrors())
    for on, sw in [(False, 0.3), (True, -1.0), (True, 0.6), (False, -1.0)]:
        a.advance(1.0, on, d, sw)
        b.advance(1.0, on, d, sw)
    assert a.r_m.tolist() == b.r_m.tolist() and a.v_mps.tolist() == b.v_mps.tolist()
    assert a.mass_kg == b.mass_kg and a.total_burn_time_s == b.total_burn_time_s


def test_ignition_delay_thrust_and_mass_flow():
    pl, _ = _burn_plants(EngineErrors(ignition_delay_s=1.3, thrust_scale=1.02, mass_flow_scale=0.99),
                         [(False, 0.5), (True, -1.0), (True, -1.0), (True, 0.25)])
    # commanded on at 0.5 s, lit at 1.8 s, cut at 3.25 s
    assert pl.total_burn_time_s == pytest.approx(1.45, abs=1e-12)
    assert pl.propellant_used_kg == pytest.approx(1.45 * 17.02 * 0.99, rel=1e-12)
    # a cutoff before the engine lights cancels the ignition
    pl2, _ = _burn_plants(EngineErrors(ignition_delay_s=0.8), [(True, 0.5), (False, -1.0)])
    assert pl2.total_burn_time_s == 0.0 and pl2.propellant_used_kg == 0.0


def test_tailoff_impulse_and_pointing():
    r, v = _state()
    nominal, d = _burn_plants(EngineErrors(), [(True, 0.5)])
    tail, _ = _burn_plants(EngineErrors(tailoff_impulse_ns=5000.0), [(True, 0.5)])
    dv = tail.v_mps - nominal.v_mps
    assert np.linalg.norm(dv) == pytest.approx(5000.0 / tail.mass_kg, rel=1e-3)
    assert float(dv @ np.array(d)) / np.linalg.norm(dv) > 0.999999
    assert tail.propellant_used_kg - nominal.propellant_used_kg == pytest.approx(5000.0 * 17.02 / 53378.6)
    pointed = DispersedPlant(r, v, errors=EngineErrors(pointing_pitch_deg=0.3, pointing_yaw_deg=-0.4))
    da = np.array(pointed.actual_direction(d))
    assert math.degrees(math.acos(float(da @ np.array(d)))) == pytest.approx(
        math.degrees(math.atan(math.hypot(math.tan(math.radians(0.3)), math.tan(math.radians(0.4))))), rel=1e-9)


# --- results -----------------------------------------------------------------------------------
def test_clopper_pearson():
    lo, hi, lo1 = clopper_pearson(1000, 1000)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 1000)) and lo1 == pytest.approx(0.05 ** (1 / 1000))
    lo, hi, lo1 = clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10))
    lo, hi, _ = clopper_pearson(50, 100)
    assert lo == pytest.approx(0.3983, abs=1e-4) and hi == pytest.approx(0.6017, abs=1e-4)


def test_corridor_and_categories():
    spec = parse_spec(SPEC_TEXT)
    row = {"fpa_err_deg": 0.05, "speed_err_mps": -12.0, "ei_range_angle_rad": 1.2, "ei_crossrange_km": 10.0}
    assert corridor_check(row, spec.corridor) == ["speed_err_mps"]
    assert corridor_check({}, spec.corridor) == ["fpa_err_deg", "speed_err_mps", "range_angle_rad", "crossrange_km"]
    assert failure_category({"success": True}) is None
    assert failure_category({"status": "timeout"}) == "timeout"
    assert failure_category({"status": "reached", "corridor_violations": "fpa_err_deg"}) == \
        "outside corridor: fpa_err_deg"
    meta = {"runs": 5, "seed": 1, "settings": DEFAULT_SETTINGS, "dispersions_digest": spec.digest}
    text = render_summary(meta, spec, [{"run_id": 0, "success": True, "reached": True, "status": "reached"}])
    assert "PARTIAL CAMPAIGN: 1 of 5 runs" in text and "Where it comes from" in text


# --- CLI bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, words", [
    (["--out", "{d}"], "--runs N is required"),
    (["--runs", "0", "--out", "{d}"], "--runs must be in"),
    (["--runs", "2", "--workers", "0", "--out", "{d}"], "--workers must be >= 1"),
    (["--runs", "2", "--case", "circular-99", "--out", "{d}"], "circular-99"),
    (["--runs", "2", "--dispersions", "{d}/none.yaml", "--out", "{d}"], "cannot read dispersions file"),
    (["--runs", "2", "--workers", "2", "--scheduler", "tcp://x:1", "--out", "{d}"], "drop it with --scheduler"),
    (["--rerun", "0", "--out", "{d}"], "holds no readable campaign"),
    (["--bag", "{d}/b", "--runs", "2", "--out", "{d}"], "--bag needs --rerun"),
    (["--render", "--out", "{d}"], "holds no readable campaign"),
])
def test_bad_input_exits_2_with_one_line(argv, words, tmp_path, capsys):
    assert main(["montecarlo"] + [a.format(d=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err


def test_bad_dispersions_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "d.yaml"
    bad.write_text(SPEC_TEXT.replace("source: \"reasoned choice: 0.1 deg thrust", "sauce: \"x"))
    assert main(["montecarlo", "--runs", "1", "--dispersions", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "engine.pointing_pitch_deg" in err[0]


# --- real campaigns (slow) -------------------------------------------------------------------------
def _strip(rows):
    return {i: {k: v for k, v in r.items() if k not in VOLATILE} for i, r in rows.items()}


@pytest.fixture(scope="module")
def two_worker_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc2")
    spec = parse_spec(SPEC_TEXT)
    run_campaign(out, SMALL, spec, 11, 3, workers=2)
    return out, read_rows(out / PARTIAL)


@pytest.mark.slow
@pytest.mark.campaign
def test_one_and_two_workers_give_identical_rows(two_worker_campaign, tmp_path):
    _, rows2 = two_worker_campaign
    run_campaign(tmp_path, SMALL, parse_spec(SPEC_TEXT), 11, 3, workers=1)
    rows1 = read_rows(tmp_path / PARTIAL)
    assert sorted(rows1) == [0, 1, 2]
    assert _strip(rows1) == _strip(rows2)
    assert len({r["d_engine_thrust_scale"] for r in rows1.values()}) == 3
    assert all(r["solves"] >= 1 for r in rows1.values())


@pytest.mark.slow
@pytest.mark.campaign
def test_rerun_reproduces_its_row(two_worker_campaign, capsys):
    out, rows = two_worker_campaign
    assert main(["montecarlo", "--rerun", "2", "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert {k: v for k, v in printed.items() if k not in VOLATILE} == _strip(rows)[2]


def _cli(*args):
    return [sys.executable, "-m", "deorbit_guidance.cli", "montecarlo", *args,
            "--plant-gravity", "kepler", "--guidance-gravity", "kepler", "--max-sim-time-s", "120"]


@pytest.mark.slow
@pytest.mark.campaign
def test_killed_driver_then_resume_loses_nothing(tmp_path, two_worker_campaign):
    out = tmp_path / "c"
    proc = subprocess.Popen(_cli("--runs", "3", "--seed", "11", "--workers", "1", "--out", str(out)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 600
        while not read_rows(out / PARTIAL) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.5)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)       # the driver and its cluster, mid-campaign
        proc.wait()
    before = read_rows(out / PARTIAL)
    assert 1 <= len(before) < 3
    res = subprocess.run(_cli("--runs", "3", "--seed", "11", "--workers", "1", "--resume", "--out", str(out)),
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr
    assert f"{len(before)} recorded, {3 - len(before)} to fly" in res.stderr
    after = read_rows(out / PARTIAL)
    assert sorted(after) == [0, 1, 2]
    assert all(after[i] == before[i] for i in before)           # nothing finished is lost or re-flown
    assert _strip(after) == _strip(two_worker_campaign[1])      # and the rows are the campaign's
    lines = (out / PARTIAL).read_text().splitlines()
    assert len(lines) == 3
    assert (out / "runs.parquet").exists() and (out / "summary.md").exists()


@pytest.mark.slow
@pytest.mark.campaign
def test_external_scheduler_and_two_workers(tmp_path, two_worker_campaign):
    dask = str(Path(sys.executable).with_name("dask"))
    port = 20000 + os.getpid() % 20000
    addr = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)]
    try:
        time.sleep(3)
        for _ in range(2):
            procs.append(subprocess.Popen([dask, "worker", addr, "--nthreads", "1", "--no-dashboard"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                          cwd=ROOT, start_new_session=True))
        from distributed import Client
        with Client(addr, timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)
        out = tmp_path / "s"
        res = subprocess.run(_cli("--runs", "3", "--seed", "11", "--scheduler", addr, "--out", str(out)),
                             capture_output=True, text=True, timeout=900)
        assert res.returncode == 0, res.stderr
        assert f"scheduler {addr}" in res.stderr
        assert _strip(read_rows(out / PARTIAL)) == _strip(two_worker_campaign[1])
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_parquet_keeps_64_bit_seeds_and_mixed_columns(tmp_path):
    from deorbit_guidance.montecarlo.results import read_parquet, write_parquet
    rows = [{"run_id": 0, "seed": run_seed(1, 0), "propellant_kg": 0, "reason": "", "ok": True},
            {"run_id": 1, "seed": 2**64 - 1, "propellant_kg": 2461.5, "reason": None, "ok": False}]
    write_parquet(tmp_path / "r.parquet", rows)
    back = read_parquet(tmp_path / "r.parquet")
    assert [r["seed"] for r in back] == [run_seed(1, 0), 2**64 - 1]
    assert [r["propellant_kg"] for r in back] == [0.0, 2461.5] and back[1]["ok"] is False
