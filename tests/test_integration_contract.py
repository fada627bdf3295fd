"""The integration traps of issue 16 closed in the ROS-free layers (quick tests).

* explicit parameters beat presets (config.merge_params; profile.name thesis + earth angle 0);
* site names: a known name alone is looked up, an unknown one is refused, lat/lon make 'custom';
* integer values accepted for float parameters, text and bools refused;
* limits.burn_time_min_s refuses a first plan with a shorter burn;
* bag metadata: rosbag2's infinite duration, the embedded copy equal to metadata.yaml;
* bags/README.md generated from the bags.
"""
import math

import pytest
import yaml

from deorbit_guidance.config import ConfigError, GuidanceConfig, merge_params
from deorbit_guidance.constants import SITES
from deorbit_guidance.guidance import short_burn
from deorbit_guidance.recording.qos import INFINITE_TIME, qos_profile
from deorbit_guidance.solution import Arc


def test_explicit_default_value_beats_the_preset():
    cfg = GuidanceConfig.from_params({"profile.name": "thesis", "profile.earth_angle_deg": 0.0})
    assert cfg.profile.earth_angle_deg == 0.0
    assert cfg.profile.mu_m3ps2 == pytest.approx(3.986012e14)     # the rest of the preset
    assert GuidanceConfig.from_params({"profile.name": "thesis"}).profile.earth_angle_deg == 351.06


def test_full_parameter_set_reproduces_the_config():
    cfg = GuidanceConfig.from_params({"profile.name": "thesis", "profile.earth_angle_deg": 0.0,
                                      "site.lat_deg": 30, "site.lon_deg": -100.0})
    assert GuidanceConfig.from_params(cfg.to_params()) == cfg


def test_merge_params_reselects_a_preset():
    base = GuidanceConfig().to_params()                     # all explicit (as in a bag)
    merged = merge_params(base, {"profile.name": "thesis"})
    assert GuidanceConfig.from_params(merged).profile.earth_angle_deg == 351.06
    merged = merge_params(base, {"profile.name": "thesis", "profile.earth_angle_deg": 0.0})
    assert GuidanceConfig.from_params(merged).profile.earth_angle_deg == 0.0
    # a change outside the preset groups keeps everything else
    merged = merge_params(base, {"targets.set": "set1"})
    assert merged["profile.earth_angle_deg"] == base["profile.earth_angle_deg"]


def test_site_lookup_and_refusal():
    assert GuidanceConfig.from_params({"site.name": "ksc"}).site == SITES["ksc"]
    with pytest.raises(ConfigError, match="unknown site 'edwards'"):
        GuidanceConfig.from_params({"site.name": "edwards"})
    s = GuidanceConfig.from_params({"site.name": "edwards", "site.lat_deg": 34.9,
                                    "site.lon_deg": -117.9}).site
    assert (s.name, s.lat_deg, s.lon_deg) == ("edwards", 34.9, -117.9)
    s = GuidanceConfig.from_params({"site.lat_deg": 35, "site.lon_deg": -117}).site
    assert (s.name, s.lat_deg, s.lon_deg) == ("custom", 35.0, -117.0)
    assert isinstance(s.lat_deg, float)
    with pytest.raises(ConfigError, match="both"):
        GuidanceConfig.from_params({"site.lat_deg": 35.0})


@pytest.mark.parametrize("bad", ["35", True, None])
def test_site_coordinates_must_be_numbers(bad):
    with pytest.raises(ConfigError, match="must be a number"):
        GuidanceConfig.from_params({"site.lat_deg": bad, "site.lon_deg": -117.0})


def test_short_burn_refused():
    class P:
        arcs = [Arc("coast", 0.0, 100.0), Arc("burn", 100.0, 0.5), Arc("coast", 100.5, 900.0)]
    assert "shorter than limits.burn_time_min_s" in short_burn(P(), 1.0)
    assert short_burn(P(), 0.25) is None


def test_infinite_qos_duration_as_rosbag2_writes_it():
    assert INFINITE_TIME == {"sec": 9223372036, "nsec": 854775807}
    assert INFINITE_TIME["sec"] * 10**9 + INFINITE_TIME["nsec"] == 2**63 - 1
    q = qos_profile()
    for k in ("deadline", "lifespan", "liveliness_lease_duration"):
        assert q[k] == INFINITE_TIME


def test_embedded_metadata_equals_metadata_yaml(tmp_path):
    from deorbit_msgs.msg import VehicleState
    from mcap.reader import make_reader
    from rclpy.serialization import serialize_message

    from deorbit_guidance.recording.writer import BagWriter

    bag = tmp_path / "b"
    w = BagWriter(str(bag), run_config={"case": "x", "guidance_params": {"a": 1}})
    m = VehicleState()
    m.header.frame_id = "eci"
    w.add_topic("/deorbit/vehicle_state", "deorbit_msgs/msg/VehicleState", [qos_profile()])
    w.write("/deorbit/vehicle_state", serialize_message(m), 10)
    w.close()
    on_disk = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    with open(bag / "b_0.mcap", "rb") as f:
        recs = {r.name: r.metadata for r in make_reader(f).iter_metadata()}
    embedded = yaml.safe_load(recs["rosbag2"]["serialized_metadata"])
    assert embedded == on_disk
    assert embedded["custom_data"]["case"] == "x"
    assert math.isfinite(float(on_disk["message_count"]))
