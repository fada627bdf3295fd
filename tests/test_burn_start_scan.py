"""validation.burn_start_scan: the catalogue table (issue 14) and its bad input."""
import json

import pytest

from validation import burn_start_scan


@pytest.mark.slow                  # ~5 s
def test_catalogue_table_has_a_row_per_case_and_resumes(tmp_path):
    md, js = tmp_path / "scan.md", tmp_path / "scan.json"
    argv = ["--cases", "circular-5", "--profile", "thesis", "--step-s", "600",
            "--out-md", str(md), "--out-json", str(js)]
    assert burn_start_scan.main(argv) == 0
    rows = json.loads(js.read_text())["rows"]
    assert [r["case"] for r in rows] == ["circular-5"]
    r = rows[0]
    assert r["ok"] and r["planner_burn_s"] > 0 and r["points"] >= 9
    assert "| circular-5 |" in md.read_text() and "1 of 1 cases" in md.read_text()
    # --resume runs nothing already recorded (the partial file holds the row)
    partial = tmp_path / "scan.json.partial.jsonl"
    assert len(partial.read_text().splitlines()) == 1
    assert burn_start_scan.main(argv + ["--resume"]) == 0
    assert len(partial.read_text().splitlines()) == 1


@pytest.mark.parametrize("argv", [["--cases", "circular-99"], ["--case", "circular-5", "--step-s", "0"],
                                  ["--cases", "circular-5", "--targets", "set9"]])
def test_bad_input_is_one_line_and_exit_2(argv, capsys):
    assert burn_start_scan.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("burn_start_scan:") and "\n" not in err
