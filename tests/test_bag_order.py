"""Bags in time order (issue 28): the writer's reorder buffer, the order checker
(deorbit_guidance.recording.order, what `mcap doctor --strict-message-order` asks) on every
golden bag, and the golden bags' own limits (size, clean revision). Freshly recorded bags are
checked where they are recorded (tests/test_recording.py, tests/test_closed_loop_dds.py)."""
from pathlib import Path

import pytest
import yaml
from mcap.writer import CompressionType, Writer

from deorbit_guidance.recording.golden import MAX_BAG_BYTES
from deorbit_guidance.recording.order import check_bag, check_file
from deorbit_guidance.recording.writer import BagWriter

BAGS = sorted(p for p in (Path(__file__).resolve().parents[1] / "bags").iterdir() if p.is_dir())
MAX_GOLDEN_BYTES = MAX_BAG_BYTES
TOPICS = ("/a", "/b", "/c")


def _raw_mcap(path, times, chunk_messages=4):
    """An MCAP file with the messages in the given (topic index, log_time) order, unsorted."""
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE, chunk_size=10**9)
        w.start(profile="ros2")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        cids = [w.register_channel(t, "cdr", sid) for t in TOPICS]
        for i, (k, t) in enumerate(times):
            w.add_message(cids[k], t, b"\0\1\0\0", t)
            if (i + 1) % chunk_messages == 0:
                w.flush()
        w.finish()


def test_checker_finds_disorder_and_overlapping_chunks(tmp_path):
    # two channels interleaved with a 3 ns skew, as wall-clock receive times are
    times = [(0, 10), (1, 7), (0, 20), (1, 17), (0, 30), (1, 27), (0, 40), (1, 37), (2, 35)]
    _raw_mcap(tmp_path / "x.mcap", times)
    rep = check_file(tmp_path / "x.mcap")
    assert not rep.ok
    assert rep.messages == 9 and rep.chunks == 3
    assert rep.out_of_order == 5 and rep.max_step_back_ns == 5
    assert rep.overlapping_chunks == 1          # chunk 3 (35) starts before chunk 2 (27..40) ends
    assert any("earlier than one already written" in p for p in rep.problems)
    sorted_times = sorted(times, key=lambda kt: kt[1])
    _raw_mcap(tmp_path / "y.mcap", sorted_times)
    assert check_file(tmp_path / "y.mcap").ok, check_file(tmp_path / "y.mcap").summary()


def test_writer_merges_channels_into_log_time_order(tmp_path):
    w = BagWriter(tmp_path / "bag", run_config={"case": "unit"}, max_chunk_messages=7,
                  reorder_window_ns=50)
    for t in TOPICS:
        w.add_topic(t, "std_msgs/msg/String")
    data = b"\0\1\0\0\1\0\0\0\0\0\0\0"
    for step in range(40):                     # each step's topics arrive skewed and swapped
        base = 100 * step
        w.write("/b", data, base + 30)
        w.write("/a", data, base + 5)
        w.write("/c", data, base + 60, publish_time_ns=base)
        assert w.pending <= 4                  # bounded: one window of messages
    w.write("/a", data, 3900)                  # before one already written: at its time
    info = w.close()
    rep = check_bag(tmp_path / "bag")[0]
    assert rep.ok, rep.summary()
    assert rep.messages == info["message_count"] == 121 and rep.chunks >= 17
    assert w.late_messages == 1
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    info_yaml = meta["rosbag2_bagfile_information"]
    assert info_yaml["starting_time"]["nanoseconds_since_epoch"] == 5
    assert info_yaml["duration"]["nanoseconds"] == 3960 - 5


@pytest.mark.parametrize("bag", BAGS, ids=[b.name for b in BAGS])
def test_golden_bag_in_order_small_and_clean(bag):
    """Every golden bag: log times in order across channels, chunks apart in time, Statistics
    matching a full read; at most 2 MB; recorded at a clean (not -dirty) revision."""
    for rep in check_bag(bag):
        assert rep.ok, rep.summary()
    size = sum(p.stat().st_size for p in bag.iterdir())
    assert size <= MAX_GOLDEN_BYTES, f"{bag.name} is {size} bytes (limit {MAX_GOLDEN_BYTES})"
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    rev = meta["custom_data"]["git_revision"]
    assert rev and not rev.endswith("-dirty"), f"{bag.name} was recorded at {rev}"


def test_start_s_is_the_case_later_on_its_own_trajectory():
    """--start-s (the long golden runs): the case's state coasted two-body and the Earth
    turned by omega*S, so the site is where it would be S s into the case."""
    import numpy as np

    from deorbit_guidance.cli.main import build_parser
    from deorbit_guidance.cli.sim import build_setup
    from deorbit_guidance.errors import UsageError
    from deorbit_guidance.kepler import coast_si
    from deorbit_guidance.site import site_unit_vector

    def setup(*extra):
        return build_setup(build_parser().parse_args(
            ["sim", "--case", "elliptic-1", "--site", "28.615,23", *extra]))

    s0, s1 = setup(), setup("--start-s", "57300")
    r, v = coast_si(s0.r0, s0.v0, 57300.0, s0.config.profile.mu_m3ps2)
    assert np.allclose(s1.r0, r, rtol=0, atol=1e-6) and np.allclose(s1.v0, v, rtol=0, atol=1e-9)
    assert s1.start_s == 57300.0 and s1.case_name == "elliptic-1"
    a = site_unit_vector(s0.config.site, s0.config.profile, 57300.0)
    b = site_unit_vector(s1.config.site, s1.config.profile, 0.0)
    assert float(np.linalg.norm(np.cross(a, b))) < 1e-9 and float(np.dot(a, b)) > 0
    with pytest.raises(UsageError, match="kepler"):
        setup("--start-s", "100", "--plant-gravity", "j2")


def test_bag_check_command(tmp_path, capsys):
    from deorbit_guidance.cli import main
    assert main(["bag", "check", str(BAGS[0])]) == 0
    assert "in order" in capsys.readouterr().out
    (tmp_path / "x").mkdir()
    _raw_mcap(tmp_path / "x" / "x_0.mcap", [(0, 10), (1, 7)])
    assert main(["bag", "check", str(tmp_path / "x")]) == 1
    assert "1 messages have a log_time earlier" in capsys.readouterr().out
    assert main(["bag", "check", str(tmp_path / "none")]) == 2
