"""Replayed regression tests of EI conditions: every golden bag in bags/ (recorded from
`deorbit sim` over DDS) is replayed without DDS against the current guidance code.

- each bag: open-loop commands (recorded states -> fresh Guidance) and closed-loop EI
  (re-flown in-process from the first recorded state) within the default tolerances. With both
  asked for, the open loop is evaluated in the closed-loop pass when the re-flown states equal
  the recorded ones bit for bit (see replay.py); one bag is also replayed with --separate, a
  true independent open-loop pass.
- a patched configuration (--set) must fail with a diff that names the quantities;
- missing, truncated, garbage, wrong-type and config-less bags exit 2.

When the guidance is changed on purpose, re-record with `deorbit bags regenerate` (bags/README.md).
"""
import json
import shutil
from pathlib import Path

import pytest

from deorbit_guidance.cli import main
from deorbit_guidance.recording.bagdir import MCAP_MAGIC
from deorbit_guidance.recording.errors import ReplayError
from deorbit_guidance.recording.golden import GOLDEN_RUNS
from deorbit_guidance.recording.runconfig import run_config
from deorbit_guidance.recording.tolerances import DEFAULT_TOLERANCES, load_tolerances
from deorbit_guidance.recording.writer import BagWriter
from golden_bags import bag_params

# the bag reader deserializes with rclpy
pytestmark = pytest.mark.ros

BAGS = Path(__file__).resolve().parents[1] / "bags"
GOLDEN = sorted(p for p in BAGS.iterdir() if (p / "metadata.yaml").is_file()) \
    if BAGS.is_dir() else []
REF = BAGS / "circular-15-cbc"


def _run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_golden_bags_present_and_listed():
    names = {p.name for p in GOLDEN}
    assert {r.name for r in GOLDEN_RUNS} <= names, f"missing golden bags: {names}"
    total = sum(f.stat().st_size for f in BAGS.rglob("*") if f.is_file())
    assert total < 25 * 1024 * 1024


# Two-burn re-solves cost ~20 ms per 1-s guidance cycle (the full BCB replay takes ~65 s on
# one core, the CBC ones 3-7 s): the quick subset replays the two-burn bag open loop over a
# prefix (manual coast, first burn and the start of the coast between the burns); the full
# replay, open and closed loop, is marked slow.
PREFIX_ONLY = {"circular-22-bcb": 500.0}


@pytest.mark.parametrize("bag", [b for b in GOLDEN if b.name in PREFIX_ONLY],
                         ids=[b.name for b in GOLDEN if b.name in PREFIX_ONLY])
def test_golden_bag_prefix_replays(bag, capsys):
    rc, out, err = _run(["replay", str(bag), "--json", "--mode", "open", "--until-s",
                         str(PREFIX_ONLY[bag.name])], capsys)
    res = json.loads(out)
    assert rc == 0 and res["ok"], f"{bag.name}: regression {out}\n{err}"
    count = next(c for c in res["open_loop"] if c["quantity"] == "command.count")
    assert count["compared"] == int(PREFIX_ONLY[bag.name]) + 1
    on = next(c for c in res["open_loop"] if c["quantity"] == "command.engine_on")
    assert on["mismatches"] == 0


@pytest.mark.parametrize("bag", bag_params(GOLDEN, also_slow=PREFIX_ONLY))
def test_golden_bag_replays(bag, capsys):
    rc, out, err = _run(["replay", str(bag), "--json"], capsys)
    res = json.loads(out)
    bad = [c for c in res["open_loop"] + res["closed_loop"] if not c["ok"]]
    assert rc == 0 and res["ok"], f"{bag.name}: regression {json.dumps(bad, indent=1)}\n{err}"
    names = {c["quantity"] for c in res["open_loop"] + res["closed_loop"]}
    assert {"command.engine_on", "command.direction_deg", "command.switch_after_s",
            "command.valid", "ei.time_s", "ei.altitude_m", "ei.speed_mps", "ei.fpa_deg",
            "ei.range_angle_rad", "ei.crossrange_km", "ei.burn_time_s",
            "ei.propellant_kg"} <= names
    count = next(c for c in res["open_loop"] if c["quantity"] == "command.count")
    assert count["compared"] > 1000 and count["mismatches"] == 0


def test_separate_open_loop_pass(capsys):
    rc, out, _ = _run(["replay", str(REF), "--mode", "open", "--separate"], capsys)
    assert rc == 0, out
    assert "separate pass" in out and "RESULT: ok" in out


def test_patched_gamma_offset_is_a_regression(capsys):
    rc, out, _ = _run(["replay", str(REF), "--mode", "closed",
                       "--set", "targets.gamma_offset_deg=-4.50"], capsys)
    assert rc == 1, out
    assert "RESULT: REGRESSION" in out
    line = next(l for l in out.splitlines() if l.strip().startswith("ei.fpa_deg"))
    assert "REGRESSION" in line
    assert "targets.gamma_offset_deg=-4.5" in out


def test_patched_speed_offset_open_loop_json(capsys):
    # the recorded burn is at t = 2024..2169 s
    rc, out, _ = _run(["replay", str(REF), "--mode", "open", "--json", "--until-s", "2200",
                       "--set", "targets.speed_offset_ftps=25561"], capsys)
    assert rc == 1
    res = json.loads(out)
    assert not res["ok"]
    d = next(c for c in res["open_loop"] if c["quantity"] == "command.direction_deg")
    assert d["verdict"] == "REGRESSION" and d["error"] > DEFAULT_TOLERANCES[
        "command.direction_deg"] and d["mismatches"] > 0


def test_loose_tolerances_accept_a_small_patch(tmp_path, capsys):
    """A tiny speed-offset patch fails at the default tolerances and passes loose ones: one
    closed-loop flight, its EI speed error above the default tolerance and within the loose one
    (the verdict at the defaults is test_patched_gamma_offset_is_a_regression's)."""
    patch = ["--set", "targets.speed_offset_ftps=25551.01", "--mode", "closed"]
    tol = tmp_path / "tol.yaml"
    tol.write_text("ei.speed_mps: 1.0\nei.time_s: 10.0\nei.fpa_deg: 0.01\n"
                   "ei.range_angle_rad: 0.01\nei.crossrange_km: 10\nei.burn_time_s: 1\n"
                   "ei.propellant_kg: 20\nei.mass_kg: 20\nei.altitude_m: 1\n")
    rc, out, _ = _run(["replay", str(REF), *patch, "--tolerances", str(tol), "--json"], capsys)
    res = json.loads(out)
    assert rc == 0 and res["ok"], out
    speed = next(c for c in res["closed_loop"] if c["quantity"] == "ei.speed_mps")
    assert speed["tolerance"] == 1.0 and DEFAULT_TOLERANCES["ei.speed_mps"] < abs(speed["error"]) <= 1.0, speed


def test_tolerance_input_errors(tmp_path, capsys):
    bad = tmp_path / "tol.yaml"
    bad.write_text("ei.nonsense: 1\n")
    with pytest.raises(ReplayError, match="unknown tolerance"):
        load_tolerances(bad)
    assert load_tolerances(None, ["ei.fpa_deg=0.5"])["ei.fpa_deg"] == 0.5
    rc, _, err = _run(["replay", str(REF), "--tol", "ei.fpa_deg=-1"], capsys)
    assert rc == 2 and ">= 0" in err
    rc, _, err = _run(["replay", str(REF), "--set", "targets.nope=1"], capsys)
    assert rc == 2 and "unknown guidance parameter" in err
    rc, _, err = _run(["replay", str(REF), "--set", "targets.gamma_offset_deg=abc"], capsys)
    assert rc == 2 and "not a number" in err


# --- bad bags -------------------------------------------------------------------------------

def _copy_ref(tmp_path):
    dst = tmp_path / REF.name
    shutil.copytree(REF, dst)
    return dst


def test_missing_bag_exits_2(tmp_path, capsys):
    rc, _, err = _run(["replay", str(tmp_path / "nope")], capsys)
    assert rc == 2 and "no such bag" in err


def test_truncated_bag_exits_2_and_points_to_repair(tmp_path, capsys):
    bag = _copy_ref(tmp_path)
    f = bag / f"{REF.name}_0.mcap"
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    rc, _, err = _run(["replay", str(bag)], capsys)
    assert rc == 2, err
    assert "deorbit bag repair" in err
    # as a killed recorder leaves it: no metadata.yaml either
    (bag / "metadata.yaml").unlink()
    rc, _, err = _run(["replay", str(bag)], capsys)
    assert rc == 2 and "deorbit bag repair" in err, err


def test_garbage_bag_exits_2(tmp_path, capsys):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(b"this is not an MCAP file at all" * 10)
    rc, _, err = _run(["replay", str(bag)], capsys)
    assert rc == 2 and err.startswith("deorbit: error:")
    # MCAP magic followed by garbage
    (bag / "bag_0.mcap").write_bytes(MCAP_MAGIC + bytes(range(256)) * 8)
    rc, _, err = _run(["replay", str(bag)], capsys)
    assert rc == 2 and err.startswith("deorbit: error:")


def test_wrong_types_exit_2(tmp_path, capsys):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    bag = tmp_path / "wrong"
    w = BagWriter(bag, run_config=run_config(
        {"case": "x", "guidance_params": {}, "plant_gravity": "kepler"}))
    w.add_topic("/deorbit/vehicle_state", "std_msgs/msg/String")
    w.write("/deorbit/vehicle_state", serialize_message(String(data="hi")), 1)
    w.close()
    rc, _, err = _run(["replay", str(bag)], capsys)
    assert rc == 2 and "expected deorbit_msgs/msg/VehicleState" in err


def test_bag_without_run_config_exits_2(tmp_path, capsys):
    from deorbit_msgs.msg import VehicleState
    from rclpy.serialization import serialize_message
    bag = tmp_path / "noconf"
    w = BagWriter(bag)
    w.add_topic("/deorbit/vehicle_state", "deorbit_msgs/msg/VehicleState")
    w.write("/deorbit/vehicle_state", serialize_message(VehicleState()), 1)
    w.close()
    rc, _, err = _run(["replay", str(bag)], capsys)
    assert rc == 2 and ("deorbit_run_config" in err or "guidance_params" in err)


# --- topics matched by relative name ---------------------------------------------------------

def _reencoder():
    """(schema, data) -> the message's bytes under the installed definition (a golden bag may be
    older than a message's newest fields: its bytes are re-serialized when copied)."""
    from rclpy.serialization import serialize_message

    from deorbit_guidance.recording.reader import _decoder, message_class
    decoders = {}

    def reencode(schema, data):
        if schema.name not in decoders:
            decoders[schema.name] = _decoder(schema, message_class(schema.name))
        return serialize_message(decoders[schema.name](data))
    return reencode


def _renamespaced(src, dst, namespaces):
    """A copy of bag `src` with every contract topic recorded once per namespace in `namespaces`
    ('/' = as recorded; 'sat1' -> /sat1/deorbit/...)."""
    from mcap.reader import make_reader

    from deorbit_guidance.recording.bagdir import RUN_CONFIG_RECORD
    from deorbit_guidance.recording.qos import parse_qos
    from deorbit_guidance.recording.reader import read_metadata
    w = BagWriter(dst, run_config=read_metadata(src)[RUN_CONFIG_RECORD])
    reencode = _reencoder()
    with open(src / f"{src.name}_0.mcap", "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages(log_time_order=True):
            data = reencode(schema, msg.data)
            for ns in namespaces:
                name = channel.topic if ns == "/" or channel.topic == "/clock" \
                    else f"/{ns}{channel.topic}"
                if name not in w.topics:
                    w.add_topic(name, schema.name,
                                parse_qos(channel.metadata.get("offered_qos_profiles", "")),
                                channel.metadata.get("topic_type_hash", ""))
                w.write(name, data, msg.log_time, msg.publish_time, msg.sequence)
    w.close()
    return dst


def test_namespaced_bag_replays_like_the_original(tmp_path, capsys):
    bag = _renamespaced(REF, tmp_path / "ns", ["sat1"])
    argv = ["--mode", "open", "--until-s", "60", "--json"]
    rc, out, err = _run(["replay", str(bag), *argv], capsys)
    assert rc == 0, err
    got = json.loads(out)
    rc, out, _ = _run(["replay", str(REF), *argv], capsys)
    want = json.loads(out)
    assert got["open_loop"] == want["open_loop"] and got["states"] == want["states"] == 61


def test_topic_in_two_namespaces_exits_2(tmp_path, capsys):
    bag = _renamespaced(REF, tmp_path / "two", ["/", "sat1"])
    rc, _, err = _run(["replay", str(bag), "--mode", "open", "--until-s", "5"], capsys)
    assert rc == 2 and "several namespaces" in err


# --- the recorded target is read, and recomputed only to check it ----------------------------

def _with_target_changed(src, dst, change):
    """A copy of bag `src` whose GuidanceTarget messages went through change(msg)."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message, serialize_message

    from deorbit_guidance.recording.bagdir import RUN_CONFIG_RECORD
    from deorbit_guidance.recording.qos import parse_qos
    from deorbit_guidance.recording.reader import message_class, read_metadata
    w = BagWriter(dst, run_config=read_metadata(src)[RUN_CONFIG_RECORD])
    reencode = _reencoder()
    with open(src / f"{src.name}_0.mcap", "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages(log_time_order=True):
            if channel.topic not in w.topics:
                w.add_topic(channel.topic, schema.name,
                            parse_qos(channel.metadata.get("offered_qos_profiles", "")),
                            channel.metadata.get("topic_type_hash", ""))
            data = reencode(schema, msg.data)
            if schema.name == "deorbit_msgs/msg/GuidanceTarget":
                m = deserialize_message(data, message_class(schema.name))
                change(m)
                data = serialize_message(m)
            w.write(channel.topic, data, msg.log_time, msg.publish_time, msg.sequence)
    w.close()
    return dst


def test_recorded_target_matches_the_replayed_guidance(capsys):
    rc, out, err = _run(["replay", str(REF), "--mode", "open", "--until-s", "5", "--json"], capsys)
    assert rc == 0, err
    rows = {c["quantity"]: c for c in json.loads(out)["target"]}
    assert rows["target.config"]["ok"] and rows["target.first_rad"]["error"] == 0.0


def test_a_different_recorded_target_is_a_finding(tmp_path, capsys):
    def change(m):
        m.target_unit_eci.z += 1e-6            # ~6 m on the ground: more than 1e-9 rad
        m.site_lon_deg += 0.5
    bag = _with_target_changed(REF, tmp_path / "moved", change)
    rc, out, _ = _run(["replay", str(bag), "--mode", "open", "--until-s", "5", "--json"], capsys)
    got = json.loads(out)
    assert rc == 1 and set(got["failed"]) == {"target.config", "target.first_rad"}, got["failed"]
    cfg = next(c for c in got["target"] if c["quantity"] == "target.config")
    assert "site.lon_deg" in cfg["note"] and cfg["error"] == 1
