"""A bag recorded under an older definition of one of our messages stays readable: the golden
bags hold EntryInterfaceReport without the plant figures added later (issue 27 item 3)."""
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

BAG = Path(__file__).resolve().parents[1] / "bags" / "circular-1-cbc"
EI_TOPIC = "/deorbit/entry_interface_report"


def _schema_and_message(topic):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from deorbit_guidance.recording.bagdir import mcap_files
    with open(mcap_files(BAG)[0], "rb") as f:
        for schema, _, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=[topic]):
            return schema, msg
    raise AssertionError(f"no {topic} in {BAG}")


def test_an_older_definition_is_decoded_with_the_bags_own_schema():
    from deorbit_guidance.recording.reader import read_bag
    from deorbit_guidance.recording.schemas import message_definition
    schema, old = _schema_and_message(EI_TOPIC)
    assert schema.data.decode() != message_definition(schema.name)[1]   # recorded before the new fields
    assert not hasattr(old, "answer_count")
    (got,) = [m.message for m in read_bag(BAG, topics=[EI_TOPIC])]
    assert type(got).__name__ == "EntryInterfaceReport"
    for name in ("time_s", "altitude_m", "speed_mps", "fpa_deg", "range_angle_rad", "crossrange_km",
                 "case_name", "command_timeouts", "reached"):
        assert getattr(got, name) == getattr(old, name), name
    assert got.header.stamp.sec == old.header.stamp.sec and got.header.frame_id == old.header.frame_id
    assert (got.position_m.x, got.velocity_mps.z) == (old.position_m.x, old.velocity_mps.z)
    assert got.answer_count == 0 and list(got.hold_sim_time_s) == []       # newer than the bag: defaults


@pytest.mark.parametrize("topic", ["/deorbit/vehicle_state", "/deorbit/guidance_status"])
def test_the_copy_from_the_bags_schema_is_rclpys_message(topic):
    """The schema path gives what rclpy's deserializer gives for a message of the installed
    definition (nested messages and sequences of them included: GuidanceStatus.arcs)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message

    from deorbit_guidance.recording import reader
    from deorbit_guidance.recording.bagdir import mcap_files
    with open(mcap_files(BAG)[0], "rb") as f:
        for n, (schema, _, msg) in enumerate(make_reader(f).iter_messages(topics=[topic])):
            cls = reader.message_class(schema.name)
            decode = DecoderFactory().decoder_for("cdr", schema)
            assert reader._copy_onto(cls, decode(msg.data)) == deserialize_message(msg.data, cls)
            if n == 50:
                break
