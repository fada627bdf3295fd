"""Property-based fuzzing (validation/fuzz.py): a quick profile in the default suite, the full
run (over 10,000 generated cases) marked slow (`pytest -m slow tests/test_fuzz.py`)."""
import pytest

from validation import fuzz


def _check(res):
    assert res["failed"] == {}, res["failed"]
    assert res["crashes"] == 0 and res["violations"] == 0
    assert res["max_solve_s"] <= fuzz.WALL_S + fuzz.SLACK_S


def test_fuzz_quick_profile():
    res = fuzz.run(scale=0.03, seed=1)
    _check(res)
    assert res["total"] >= 300


@pytest.mark.slow
@pytest.mark.campaign
def test_fuzz_full_run_over_ten_thousand_cases():
    res = fuzz.run(scale=1.0, seed=0)
    _check(res)
    assert res["total"] >= 10_000
