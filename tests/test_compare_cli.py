"""`deorbit compare`: case lists, bad input, the line as impulsive EI relation, a real two-case
run (md + json consistent with the propellant columns), --resume and the per-case timeout."""
import json
import math

import pytest

from deorbit_guidance.cases import get_case
from deorbit_guidance.cli import compare as cc
from deorbit_guidance.cli import compare_case as ccase
from deorbit_guidance.cli import main
from deorbit_guidance.errors import UsageError


# --- case lists -----------------------------------------------------------------------
def test_case_lists():
    assert cc.parse_cases("circular-3") == ["circular-3"]
    assert cc.parse_cases("circular-1..3, elliptic-30") == ["circular-1", "circular-2", "circular-3", "elliptic-30"]
    assert cc.parse_cases("elliptic-2..elliptic-4") == ["elliptic-2", "elliptic-3", "elliptic-4"]
    assert cc.parse_cases("circular-2,circular-1..3") == ["circular-2", "circular-1", "circular-3"]
    full = cc.parse_cases(cc.DEFAULT_CASES)
    assert len(full) == 58 and full == cc.parse_cases("all")
    assert full[0] == "circular-1" and full[27] == "circular-28" and full[-1] == "elliptic-30"
    assert cc.parse_cases("elliptic") == [f"elliptic-{k}" for k in range(1, 31)]


@pytest.mark.parametrize("text", ["", " ", "circular-0", "circular-29", "elliptic-1..31", "circular-5..2",
                                  "circular-1..elliptic-3", "polar-1", "circular-1,,circular-2", "circular-1..",
                                  "circ", "circular-x"])
def test_bad_case_lists(text):
    with pytest.raises(UsageError):
        cc.parse_cases(text)


@pytest.mark.parametrize("argv, words", [
    (["--cases", "circular-29"], "out of range"),
    (["--cases", "polar-1"], "bad case"),
    (["--jobs", "0"], "--jobs"),
    (["--sequence", "XYZ"], "sequence"),
    (["--profile", "nope"], "profile"),
    (["--case-timeout-s", "-1"], "--case-timeout-s"),
    (["--case-timeout-s", "nan"], "--case-timeout-s"),
    (["--jobs", "two"], "invalid int"),
])
def test_bad_input_exits_2(argv, words, tmp_path, capsys):
    with pytest.raises(SystemExit) if argv[0] == "--jobs" and argv[1] == "two" else _nullcontext():
        rc = main(["compare", "--out-md", str(tmp_path / "c.md"), "--out-json", str(tmp_path / "c.json")] + argv)
        assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("deorbit: error:") and words in err[0]
    assert not (tmp_path / "c.md").exists()


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_out_path_is_a_directory(tmp_path, capsys):
    assert main(["compare", "--cases", "circular-1", "--out-md", str(tmp_path)]) == 2
    assert "--out-md" in capsys.readouterr().err


# --- impulsive estimate on the target line ------------------------------------------------
def test_impulsive_on_the_line():
    cfg = ccase.case_config("standard", "CBC")
    for name in ("circular-15", "elliptic-3"):
        imp = ccase.impulsive_on_line(get_case(name), cfg)
        assert imp["valid"], imp
        # the EI point is on the line: γ = γ_line(V)
        assert abs(imp["ei_fpa_deg"] - cfg.targets.line_fpa_deg(imp["ei_speed_mps"])) < 1e-9
        veh = cfg.vehicle
        vex = veh.thrust_n / veh.mass_flow_kgps
        assert math.isclose(imp["propellant_kg"], veh.mass_kg * (1 - math.exp(-imp["delta_v_mps"] / vex)))
    # elliptic: the best point is at the apoapsis (ν = 180°) for this line
    assert abs(ccase.impulsive_on_line(get_case("elliptic-3"), cfg)["burn_nu_deg"] - 180.0) < 1.0


# --- a real run ----------------------------------------------------------------------------
def _check_doc(doc, names):
    assert [r["case"] for r in doc["rows"]] == names
    for r in doc["rows"]:
        assert r["status"] == "done", r
        sh, op, im = r["shuttle"], r["optimal"], r["impulsive"]
        assert sh["valid"] and op["valid"] and im["valid"]
        assert r["saving_pct"] == pytest.approx(100 * (sh["propellant_kg"] - op["propellant_kg"]) / sh["propellant_kg"],
                                                rel=1e-12, abs=1e-12)
        assert op["propellant_kg"] <= sh["propellant_kg"] + ccase.TIE_TOL_KG and not r["violation"]
        assert op["propellant_kg"] == pytest.approx(op["burn_time_s"] * 17.02)
        # impulsive is the lower bound of the finite burns (no gravity loss)
        assert im["propellant_kg"] <= op["propellant_kg"]
        # both on the target line at EI
        assert abs(sh["line_error_deg"]) < 1e-6 and abs(op["line_error_deg"]) < 1e-6
        so = r["same_opportunity"]
        for k in ("cbc", "bc", "rev"):
            assert so[k]["valid"], so[k]
            assert so[k]["propellant_kg"] <= sh["propellant_kg"] + ccase.TIE_TOL_KG
        assert so["bc"]["ignition_s"] == pytest.approx(sh["t_ig_s"])
        assert sh["crossrange_landing_km"] is not None and abs(sh["crossrange_landing_km"]) <= 1000.0
        assert op["crossrange_ei_km"] <= 1000.0 + 1e-6
    s = doc["summary"]
    assert s["valid"]["both"] == len(names) and s["optimal_never_more"] and s["violations"] == []
    assert s["saving_pct_max"] == max(r["saving_pct"] for r in doc["rows"])


def test_real_run_md_json_resume(tmp_path, capsys):
    md, js = tmp_path / "docs" / "compare.md", tmp_path / "docs" / "compare.json"
    names = ["circular-1", "circular-20"]
    argv = ["compare", "--cases", ",".join(names), "--jobs", "2", "--out-md", str(md), "--out-json", str(js)]
    assert main(argv + ["--json"]) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert json.loads(js.read_text()) == doc
    _check_doc(doc, names)
    assert "[2/2]" in err
    text = md.read_text()
    assert "Optimal never uses more propellant than the Shuttle-style mode where both are valid: yes" in text
    for r in doc["rows"]:
        line = next(ln for ln in text.splitlines() if ln.startswith(f"| {r['case']} |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[5] == f"{r['shuttle']['propellant_kg']:.1f}" and cells[14] == f"{r['optimal']['propellant_kg']:.1f}"
        assert cells[18] == f"{r['saving_pct']:+.4f}"
    # the partial results are kept; --resume reuses them and runs nothing
    part = cc.partial_path(js)
    assert len(part.read_text().splitlines()) == 2
    assert main(argv + ["--resume"]) == 0
    assert "2 case(s) reused" in capsys.readouterr().err
    assert len(part.read_text().splitlines()) == 2
    doc2 = json.loads(js.read_text())
    assert [r["saving_pct"] for r in doc2["rows"]] == [r["saving_pct"] for r in doc["rows"]]


def test_timeout_row_is_marked_and_rerun_on_resume(tmp_path, capsys):
    md, js = tmp_path / "c.md", tmp_path / "c.json"
    argv = ["compare", "--cases", "circular-3", "--jobs", "1", "--out-md", str(md), "--out-json", str(js)]
    assert main(argv + ["--case-timeout-s", "0.05"]) == 0
    doc = json.loads(js.read_text())
    row = doc["rows"][0]
    assert row["status"] == "timeout" and "timeout" in row["note"]
    assert doc["summary"]["incomplete"] == ["circular-3"] and doc["summary"]["finished"] == 0
    assert "**timeout**" in md.read_text() and "--resume" in md.read_text()
    capsys.readouterr()
    assert main(argv + ["--resume"]) == 0
    assert "0 case(s) reused" in capsys.readouterr().err
    assert json.loads(js.read_text())["rows"][0]["status"] == "done"
