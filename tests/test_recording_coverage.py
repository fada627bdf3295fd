"""recording.coverage: which of a run's states its bags hold (issue 28: no silent gaps), and the
verdict that names a gap."""
import math
import shutil
from pathlib import Path

from deorbit_guidance.closed_loop import verdict
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.recording.coverage import coverage, format_ranges, ranges, state_steps
from deorbit_guidance.recording.loading import load_recording

BAG = Path(__file__).resolve().parents[1] / "bags" / "circular-15-cbc"
STATE = "/deorbit/vehicle_state"


def test_ranges_and_their_text():
    assert ranges([7, 1, 2, 3, 3]) == [[1, 3], [7, 7]]
    assert ranges([]) == []
    assert format_ranges([[2063.0, 3793.0], [3900.0, 3900.0]]) == "t = 2063-3793, 3900 s"


def test_a_golden_bag_holds_every_state_to_its_ei():
    t_ei = float(load_recording(BAG).ei.time_s)
    cov = coverage([BAG], STATE, t_ei)
    assert cov["states_expected"] == math.ceil(t_ei) and cov["states_missing"] == 0, cov
    assert cov["missing_s"] == [] and cov["reason"].startswith("every state recorded")


def test_a_gap_is_named_and_fails_the_verdict(tmp_path):
    t_ei = float(load_recording(BAG).ei.time_s)
    n = math.ceil(t_ei)
    cov = coverage([BAG, tmp_path / "no-such-bag"], STATE, t_ei + 3.0)    # 3 states past the bag's end
    assert cov["states_missing"] == 3 and cov["missing_s"] == [[float(n), float(n + 2)]], cov
    assert list(cov["per_bag"].values()) == [n, 0]
    rep = {"reached": True, "fpa_deg": -1.0, "speed_mps": 7800.0, "range_angle_rad": math.nan,
           "crossrange_km": 10.0, "recording": cov}
    v = verdict(rep, GuidanceConfig())
    assert not v["ok"] and f"recording gap: 3 of {n + 3} states in no bag (t = {n}-{n + 2} s)" in v["reasons"]


def test_an_unfinished_bag_is_read_to_its_last_complete_record(tmp_path):
    """A killed recorder's bag (cut mid-file) is read as repair would, without changing it."""
    cut = tmp_path / "cut"
    shutil.copytree(BAG, cut)
    mcap = next(cut.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    ks = state_steps(cut, STATE)
    assert ks == set(range(len(ks))) and 0 < len(ks) < len(state_steps(BAG, STATE))
    assert mcap.stat().st_size == len(data) // 2
