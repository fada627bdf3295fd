"""Golden-bag fidelity (issue 16): what rosbag2 / ROS tools expect and the EI report exact.

For a bag: every EntryInterfaceReport field finite and equal to `deorbit report`'s summary;
rosbags and mcap-ros2 decode it; metadata.yaml equals the MCAP-embedded copy (custom_data
too); infinite QoS durations as rosbag2 writes them; no command header stamp earlier than the
state it answers; VehicleState.engine_on true while firing (as many firing states as burn
seconds). Checked on the bags of bags/ (a bag recorded before the guidance published its
target is an expected failure until re-recorded) and, slow, on a freshly regenerated bag in a
temporary directory (`deorbit bags regenerate --dir`), with bags/README.md generated from it.
"""
import math
from pathlib import Path

import pytest
import yaml

from deorbit_guidance.recording.golden import EI_FIELDS
from deorbit_guidance.recording.loading import load_recording
from domains import domain_id
from golden_bags import bag_params

REPO = Path(__file__).resolve().parents[1]
BAGS = sorted(p for p in (REPO / "bags").iterdir() if (p / "metadata.yaml").is_file())
INFINITE = {"sec": 9223372036, "nsec": 854775807}


def check_bag(bag: Path, tmp_path: Path, readers: bool = True):
    """The checks of the module doc on one bag. readers=False leaves out decoding every message
    with rosbags and mcap-ros2 (for the bags of bags/ test_golden_bags_readers does that, and
    compares the counts with the metadata as well)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    from deorbit_guidance.recording import report

    rec = load_recording(bag)
    m = rec.ei
    for f in EI_FIELDS:
        assert math.isfinite(float(getattr(m, f))), f"{bag.name}: EI {f} = {getattr(m, f)}"
    with pytest.MonkeyPatch.context() as mp:      # the report reads the recording just read (once)
        mp.setattr(report, "load_recording", lambda bag_dir, need_ei=True: rec)
        summary = report.make_report(bag, tmp_path / f"report_{bag.name}")["summary.md"].read_text()
    assert f"| range angle | {m.range_angle_rad:.6f} | rad |" in summary
    assert f"| crossrange | {m.crossrange_km:.3f} | km |" in summary
    # readers
    with next(bag.glob("*.mcap")).open("rb") as fh:
        recs = {x.name: x.metadata for x in make_reader(fh).iter_metadata()}
    if readers:
        with AnyReader([bag]) as r:
            n_rosbags = sum(1 for conn, _, raw in r.messages() if r.deserialize(raw, conn.msgtype))
        with next(bag.glob("*.mcap")).open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            n_mcap = sum(1 for *_, d in reader.iter_decoded_messages() if d is not None)
        assert n_rosbags == n_mcap > 0
    on_disk = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert yaml.safe_load(recs["rosbag2"]["serialized_metadata"]) == on_disk
    assert on_disk["custom_data"] and "guidance_params" in on_disk["custom_data"]
    for t in on_disk["topics_with_message_count"]:
        for q in t["topic_metadata"]["offered_qos_profiles"]:
            for k in ("deadline", "lifespan", "liveliness_lease_duration"):
                d = q[k]
                assert d == INFINITE or d["sec"] < INFINITE["sec"], (t["topic_metadata"]["name"], d)
    # stamps and engine state
    early = sum(1 for key, cmds in rec.commands.items() for c in cmds
                if (c.header.stamp.sec, c.header.stamp.nanosec) < key)
    assert early == 0, f"{early} command header stamps earlier than their state"
    firing = sum(1 for s in rec.states if s.engine_on)
    assert abs(firing - m.burn_time_s) <= 1.0 + 2 * m.burn_time_s / 1000.0, (firing, m.burn_time_s)


@pytest.mark.parametrize("bag", bag_params(BAGS))
def test_golden_bag_fidelity(bag, tmp_path):
    check_bag(bag, tmp_path, readers=False)


@pytest.mark.slow
@pytest.mark.ros
def test_regenerated_golden_bag_passes(tmp_path, monkeypatch):
    from deorbit_guidance.recording import golden
    from deorbit_guidance.recording.bags_readme import readme_markdown

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    # each attempt in a domain of this xdist worker's block (tests/helpers/domains.py)
    monkeypatch.setattr(golden, "_domain", lambda base, k: domain_id(base + k))
    out = tmp_path / "bags"
    failed = golden.regenerate(out, only=["circular-15-cbc"], domain_base=66, timeout_s=1500.0,
                               retries=2)
    assert failed == 0
    bag = out / "circular-15-cbc"
    check_bag(bag, tmp_path)
    text = readme_markdown(out)
    rec = load_recording(bag)
    assert f"{rec.ei.time_s:.3f} s" in text and f"{rec.ei.crossrange_km:.3f} km" in text
    assert "`circular-15-cbc`" in text and "NaN" not in text
