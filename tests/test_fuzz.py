"""Property-based fuzzing (validation/fuzz.py): a quick profile in the default suite, the full
run (over 10,000 generated cases) marked slow (`pytest -m slow tests/test_fuzz.py`)."""
import pytest

from validation import fuzz


def _check(res):
    assert res["failed"] == {}, res["failed"]
    assert res["crashes"] == 0 and res["violations"] == 0
    # every bounded call stopped within 50 ms (10 %) of its budget, scaled by the CPU share it
    # got on a loaded machine (fuzz.OVERRUN_S, fuzz.allowed_overrun_s); asserted per call too
    assert res["max_overrun_share"] <= 1.0, res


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
