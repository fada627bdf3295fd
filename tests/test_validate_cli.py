"""`deorbit validate`: case lists, bad input, row numbers, a real two-job sweep and --resume."""
import json
import subprocess
import sys

import pytest

from deorbit_guidance.cli import main
from deorbit_guidance.cli import validate as vc
from deorbit_guidance.cli import validate_job as vj
from deorbit_guidance.cli import validate_md as vm
from deorbit_guidance.errors import UsageError
from deorbit_guidance.targets import TargetSpec

SETTINGS = {"targets": "set3", "sequence": "auto", "plant_gravity": "j2j3j4", "profile": "standard",
            "vehicle": "shuttle-oms", "site": "ksc", "max_sim_time_s": 86400.0}


# --- case lists -----------------------------------------------------------------------
def test_case_lists():
    assert vc.parse_cases("circular-3") == ["circular-3"]
    assert vc.parse_cases("circular-1..3, elliptic-30") == ["circular-1", "circular-2", "circular-3",
                                                            "elliptic-30"]
    assert vc.parse_cases("elliptic-2..elliptic-4") == ["elliptic-2", "elliptic-3", "elliptic-4"]
    assert vc.parse_cases("circular-2,circular-1..3") == ["circular-2", "circular-1", "circular-3"]
    full = vc.parse_cases(vc.DEFAULT_CASES)
    assert len(full) == 58 and full == vc.parse_cases("all")
    assert full[0] == "circular-1" and full[27] == "circular-28" and full[-1] == "elliptic-30"
    assert vc.parse_cases("elliptic") == [f"elliptic-{k}" for k in range(1, 31)]


@pytest.mark.parametrize("text", ["", "circular-0", "circular-29", "elliptic-1..31", "circular-5..2",
                                  "circular-1..elliptic-3", "polar-1", "circular-1,,circular-2",
                                  "circular-1..", "circular"[:4]])
def test_bad_case_lists(text):
    with pytest.raises(UsageError):
        vc.parse_cases(text)


def test_gravity_lists():
    assert vc.parse_gravities("kepler,j2") == ["kepler", "j2"]
    assert vc.parse_gravities("j2") == ["j2"]
    assert vc.parse_gravities("both") == ["kepler", "j2"]
    with pytest.raises(UsageError):
        vc.parse_gravities("kepler,j4")


@pytest.mark.parametrize("argv", [
    ["--cases", "circular-99"],
    ["--cases", "circular-3..1"],
    ["--guidance-gravity", "j3"],
    ["--plant-gravity", "j5"],
    ["--jobs", "0"],
    ["--case-timeout-s", "-1"],
    ["--max-sim-time-s", "nan"],
    ["--site", "100,0"],
    ["--targets", "set2"],            # no targeting functions to compare against
    ["--retry-failed"],               # needs --resume
    ["--bogus"],
])
def test_bad_input_exits_2_with_one_line(argv, tmp_path, capsys):
    out = ["--out-md", str(tmp_path / "v.md"), "--out-json", str(tmp_path / "v.json")]
    try:
        rc = main(["validate", *argv, *out])
    except SystemExit as exc:           # argparse errors
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("deorbit: error:")
    assert not (tmp_path / "v.md").exists() and not (tmp_path / "v.json.partial.jsonl").exists()


def test_bad_input_subprocess():
    proc = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "validate", "--cases",
                           "elliptic-31"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("deorbit: error: --cases: unknown case 'elliptic-31'; known: "
                                   "circular-1..28, elliptic-1..30")


# --- rows from numbers --------------------------------------------------------------------
def _row(fpa_err, speed_err, cr_km, theta=1.45, reached=True, candidates=(), chosen=None, usable=True):
    spec = TargetSpec("set3")
    g, v = spec.ideal(theta)
    row = vj.blank_row("circular-1", "j2", SETTINGS, "reached" if reached else "not reached")
    row.update(reached=reached, ei_range_angle_rad=theta, ei_fpa_deg=g + fpa_err,
               ei_speed_mps=v + speed_err, ei_crossrange_km=cr_km, crossrange_tol_km=1000.0,
               candidates=list(candidates), usable=usable,
               usable_reasons=[] if usable else ["the last burn ends at EI: engine off less than 600 s before EI"])
    vj.fill_errors(row, spec)
    row["auto_least_ok"], row["auto_excess_pct"] = vj.auto_check(row["candidates"], chosen)
    return row


def test_pass_flags_from_numbers():
    r = _row(0.0199, -1.99, 999.0)
    assert r["fpa_err_deg"] == pytest.approx(0.0199, abs=1e-12)
    assert r["speed_err_mps"] == pytest.approx(-1.99, abs=1e-9)
    assert r["fpa_ok"] and r["speed_ok"] and r["crossrange_ok"] and r["passed"]
    assert not _row(-0.0201, 0.0, 10.0)["passed"]
    assert not _row(0.0, 2.01, 10.0)["speed_ok"]
    r = _row(0.0, 0.0, 1001.0)
    assert not r["crossrange_ok"] and not r["passed"] and vm._pass(r) == "**FAIL** CR"
    assert not _row(0.0, 0.0, 10.0, reached=False)["passed"]
    # an EI that breaks an operational constraint (ei_constraints) fails whatever its misses
    r = _row(0.0, 0.0, 10.0, usable=False)
    assert not r["passed"] and vm._pass(r) == "**FAIL** unusable" and vm._usable(r).startswith("**no**")


def test_auto_check():
    c = [{"sequence": "CBC", "converged": True, "propellant_kg": 1000.0},
         {"sequence": "BC", "converged": True, "propellant_kg": 1000.5},
         {"sequence": "BCB", "converged": False, "propellant_kg": 10.0},   # invalid: ignored
         {"sequence": "BCBC", "converged": True, "propellant_kg": 1200.0}]
    assert vj.auto_check(c, 1000.0) == (True, 0.0)
    ok, ex = vj.auto_check(c, 1000.5)
    assert ok and ex == pytest.approx(0.05)
    ok, ex = vj.auto_check(c, 1200.0)
    assert not ok and ex == pytest.approx(20.0)
    assert vj.auto_check([], 1000.0) == (None, None)
    r = _row(0, 0, 1, candidates=c, chosen=1000.0)
    assert vm._cands(r) == "CBC 1000.0 / BC 1000.5 / BCB ✗ / BCBC 1200.0" and vm._auto(r) == "yes"


def test_resume_key_is_the_requested_sequence(tmp_path):
    """With --sequence auto the chosen sequence (row["sequence"]) differs from the requested one."""
    part = tmp_path / "p.jsonl"
    r = _row(0.0, 0.0, 10.0, candidates=[{"sequence": "BC", "converged": True, "propellant_kg": 1.0}],
             chosen=1.0)
    r["sequence"] = "BC"
    vj.append_partial(part, r)
    other = dict(r, case="circular-2", settings=dict(r["settings"], plant_gravity="kepler"))
    vj.append_partial(part, other)
    got = vj.read_partial(part, SETTINGS)
    assert list(got) == ["circular-1|j2"] and got["circular-1|j2"]["sequence"] == "BC"
    assert vj.read_partial(part, dict(SETTINGS, sequence="BC")) == {}
    # a row of the first version (flat settings keys, sequence = the chosen one) still matches
    legacy = {k: v for k, v in r.items() if k != "settings"}
    legacy.update({k: SETTINGS[k] for k in vj.SETTING_KEYS if k in SETTINGS and k != "sequence"})   # predates opportunity
    part.write_text(json.dumps(legacy) + "\n")
    assert list(vj.read_partial(part, SETTINGS)) == ["circular-1|j2"]


# --- a real sweep -----------------------------------------------------------------------------
@pytest.mark.slow                  # a closed-loop sweep, ~12 s
def test_real_sweep_and_resume(tmp_path):
    """circular-1, Keplerian and J2-aware guidance in the j2j3j4 plant, two workers."""
    md, js = tmp_path / "v.md", tmp_path / "v.json"
    argv = [sys.executable, "-m", "deorbit_guidance.cli", "validate", "--cases", "circular-1",
            "--sequence", "CBC", "--guidance-gravity", "kepler,j2", "--jobs", "2",
            "--out-md", str(md), "--out-json", str(js)]
    proc = subprocess.run(argv + ["--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode in (0, 1), proc.stderr
    res = json.loads(proc.stdout)
    assert json.loads(js.read_text())["rows"] == res["rows"]
    assert "[2/2] circular-1" in proc.stderr
    rows = {r["guidance_gravity"]: r for r in res["rows"]}
    assert set(rows) == {"kepler", "j2"} and res["complete"]
    spec = TargetSpec("set3")
    for r in rows.values():
        # a J2-aware CBC is solved as BC from ignition, its leading coast flown with J2 (outer_loop.j2_sequence)
        assert r["status"] == "reached" and r["reached"] and r["sequence"] == ("BC" if r["guidance_gravity"] == "j2"
                                                                                else "CBC")
        g, v = spec.ideal(r["ei_range_angle_rad"])
        assert r["ideal_fpa_deg"] == pytest.approx(g) and r["ideal_speed_mps"] == pytest.approx(v)
        assert r["fpa_err_deg"] == pytest.approx(r["ei_fpa_deg"] - g, abs=1e-12)
        assert r["speed_err_mps"] == pytest.approx(r["ei_speed_mps"] - v, abs=1e-9)
        assert r["fpa_ok"] == (abs(r["fpa_err_deg"]) <= 0.02)
        assert r["speed_ok"] == (abs(r["speed_err_mps"]) <= 2.0)
        assert r["crossrange_ok"] == (r["ei_crossrange_km"] <= r["crossrange_tol_km"])
        assert r["passed"] == (r["fpa_ok"] and r["speed_ok"] and r["crossrange_ok"])
        assert r["ei_altitude_m"] == pytest.approx(120e3, abs=1.0)
        assert r["propellant_kg"] == pytest.approx(r["burn_time_s"] * 17.02, rel=1e-3)
        assert r["wall_time_s"] > 0
    assert rows["j2"]["passed"]               # J2-aware guidance meets the limits here
    s = res["summary"]
    assert s["j2"]["passed"] == 1 and s["kepler"]["rows"] == 1
    assert s["kepler"]["max_abs_fpa_err_deg"] == pytest.approx(abs(rows["kepler"]["fpa_err_deg"]))
    text = md.read_text()
    for col in vm.TABLE_COLUMNS:
        assert col in text
    assert "## Summary" in text and "## Guidance gravity `j2`" in text and "Kepler vs J2" in text
    assert f"{rows['j2']['fpa_err_deg']:+.4f}" in text

    # --resume: both rows recorded, nothing runs again; a changed row in the partial file is used
    partial = tmp_path / "v.json.partial.jsonl"
    lines = partial.read_text().splitlines()
    assert len(lines) == 2
    kep = json.loads(next(l for l in lines if '"kepler"' in l))
    kep["wall_time_s"] = 12345.0
    partial.write_text("\n".join(lines) + "\n" + json.dumps(kep) + "\n{\"truncat")   # torn last line
    proc = subprocess.run(argv + ["--resume"], capture_output=True, text=True, timeout=120)
    assert proc.returncode in (0, 1), proc.stderr
    assert "2 recorded, 0 to run" in proc.stderr and "[1/2]" not in proc.stderr
    res2 = json.loads(js.read_text())
    assert {r["guidance_gravity"]: r["wall_time_s"] for r in res2["rows"]}["kepler"] == 12345.0
    assert "12345.0" in md.read_text()

    # --render: nothing runs; a case not recorded yet is reported missing, exit 1
    proc = subprocess.run(argv[:5] + ["circular-1..2"] + argv[6:] + ["--render"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert "0 to run" in proc.stderr
    res3 = json.loads(js.read_text())
    assert not res3["complete"] and res3["jobs_total"] == 4 and len(res3["rows"]) == 2
    assert "Incomplete: 2 of 4 jobs recorded" in md.read_text()
    assert "circular-2 kepler, circular-2 j2" in md.read_text()


def test_timeout_is_a_row(tmp_path):
    md, js = tmp_path / "v.md", tmp_path / "v.json"
    rc = main(["validate", "--cases", "circular-2", "--guidance-gravity", "kepler",
               "--case-timeout-s", "0.5", "--jobs", "1", "--quiet",
               "--out-md", str(md), "--out-json", str(js)])
    assert rc == 1
    (row,) = json.loads(js.read_text())["rows"]
    assert row["status"] == "timeout" and "timeout after 0.5 s" in row["reason"]
    assert not row["passed"] and row["fpa_err_deg"] is None
    assert "**timeout**" in md.read_text()
