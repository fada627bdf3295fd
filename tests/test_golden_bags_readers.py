"""The golden bags (recorded from `deorbit sim` over DDS) open with standard readers:
rosbags' AnyReader on the directory and mcap + mcap_ros2, each decoding every message type,
and metadata.yaml's message counts match the MCAP statistics."""
from pathlib import Path

import pytest
import yaml

from golden_bags import bag_params

BAGS = sorted(p for p in (Path(__file__).resolve().parents[1] / "bags").iterdir() if p.is_dir())
TYPES = {"deorbit_msgs/msg/VehicleState", "deorbit_msgs/msg/ThrustCommand", "deorbit_msgs/msg/GuidanceStatus",
         "deorbit_msgs/msg/EntryInterfaceReport"}


@pytest.mark.parametrize("bag", bag_params(BAGS))
def test_golden_bag_opens_with_rosbags_and_mcap(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as r:
        seen = {}
        for conn, _, raw in r.messages():
            r.deserialize(raw, conn.msgtype)
            seen[conn.msgtype] = seen.get(conn.msgtype, 0) + 1
    assert TYPES <= set(seen)
    mcap_file = next(bag.glob("*.mcap"))
    counts = {}
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert decoded is not None
        stats = reader.get_summary().statistics
    assert sum(counts.values()) == stats.message_count == sum(seen.values())
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == stats.message_count
    by_topic = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert by_topic == counts
