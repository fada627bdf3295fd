"""validation.held_coast_reach: a row that reaches the minimum, and bad input."""
import pytest

from validation import held_coast_reach


@pytest.mark.slow                  # ~10 s (the BCBC search)
def test_circular_22_holds_its_final_coast_to_the_minimum():
    line = held_coast_reach.reach("circular-22", "set3", 300.0)
    assert "search plan BCB" in line and "held to 601 s" in line and line.endswith("c 601 s]"), line


@pytest.mark.parametrize("argv", [["--rows", "nope:set3"], ["--rows", "circular-5"],
                                  ["--rows", "circular-5:set9"], ["--rows", "circular-5:set3", "--step-s", "0"]])
def test_bad_input_exits_2_with_one_line(argv, capsys):
    assert held_coast_reach.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("held_coast_reach: ") and err.count("\n") == 1
