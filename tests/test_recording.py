"""Recorder and bag tooling (deorbit_guidance.recording).

Live tests run the recorder node and tests/helpers/deorbit_publisher.py as separate processes
over DDS (own ROS_DOMAIN_ID, discovery on this host, ROS logs in tmp). No fixed sleeps: the
publisher waits for matching, and the test learns what the recorder has got by scanning the
bag on disk (chunks are closed every 0.5 s), then signals it.

Bags are read back with three independent readers: rosbags.highlevel.AnyReader (the directory),
mcap + mcap_ros2.decoder (the .mcap) and our reader (rclpy deserialization). Messages are
compared field by field after deserialization, never as bytes (CDR padding is not zeroed).
"""
import array
import importlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from deorbit_guidance import cli
from deorbit_guidance.recording.bagdir import is_complete
from deorbit_guidance.recording.errors import BagError
from deorbit_guidance.recording.info import bag_info
from deorbit_guidance.recording.order import check_bag
from deorbit_guidance.recording.reader import read_bag, read_metadata
from deorbit_guidance.recording.repair import repair, scan_counts
from deorbit_guidance.recording.schemas import message_definition, type_description_hash
from deorbit_guidance.recording.writer import BagWriter

HELPERS = Path(__file__).resolve().parent / "helpers"
PUBLISHER = HELPERS / "deorbit_publisher.py"
sys.path.insert(0, str(HELPERS))
import deorbit_publisher as pubhelper
from domains import domain_id

pytestmark = pytest.mark.ros

TOPIC = {k: "/" + v[0].lstrip("/") for k, v in pubhelper.TOPICS.items()}
KIND_OF = {v: k for k, v in TOPIC.items()}
TYPE = {
    "vehicle_state": "deorbit_msgs/msg/VehicleState",
    "thrust_command": "deorbit_msgs/msg/ThrustCommand",
    "guidance_status": "deorbit_msgs/msg/GuidanceStatus",
    "entry_interface_report": "deorbit_msgs/msg/EntryInterfaceReport",
    "clock": "rosgraph_msgs/msg/Clock",
}
_domain_counter = [0]


def _env(tmp_path):
    _domain_counter[0] += 1
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.update(
        ROS_DOMAIN_ID=str(domain_id(13 * _domain_counter[0])),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(tmp_path / "ros_log"),
        DEORBIT_PUB_TIMEOUT_S="20",
        PYTHONUNBUFFERED="1",
    )
    return env


def _start_recorder(env, bag, *args):
    cmd = [sys.executable, "-m", "deorbit_guidance.cli.record", "--bag", str(bag)]
    return subprocess.Popen(cmd + list(args), env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _start_publisher(env, *args, stdin=None):
    return subprocess.Popen([sys.executable, str(PUBLISHER)] + list(args), env=env, stdin=stdin,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _read_line_with(proc, word, timeout=25.0):
    """Lines of proc's stdout until one contains word (the process keeps running)."""
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if word in line:
            return line, seen
    raise AssertionError(f"no line with {word!r}; got: {''.join(seen)}")


def _wait_counts(bag, want, timeout=15.0):
    """Until the complete chunks of the bag on disk hold at least `want` {topic: n}."""
    deadline = time.monotonic() + timeout
    counts = {}
    while time.monotonic() < deadline:
        counts = scan_counts(bag)
        if all(counts.get(t, 0) >= n for t, n in want.items()):
            return counts
        time.sleep(0.05)
    raise AssertionError(f"recorder did not write {want} within {timeout} s: {counts}")


def _stop(*procs):
    for p in procs:
        if p is not None and p.poll() is None:
            p.kill()
            p.wait()


def _same(expected, got, path="msg"):
    """Field-by-field equality of an rclpy message and a decoded object of any reader."""
    if hasattr(expected, "get_fields_and_field_types"):
        for name in expected.get_fields_and_field_types():
            _same(getattr(expected, name), getattr(got, name), f"{path}.{name}")
    elif isinstance(expected, (list, tuple, array.array)):     # rclpy: float64[] is an array('d')
        assert len(expected) == len(got), path
        for i, (e, g) in enumerate(zip(expected, got, strict=True)):
            _same(e, g, f"{path}[{i}]")
    else:
        assert expected == got, f"{path}: {expected!r} != {got!r}"


# ------------------------------------------------------------------------------- ROS-free

def _installed_msg(pkg, typ):
    """The .msg file installed beside the imported package (venv or a sourced colcon workspace)."""
    prefix = Path(importlib.import_module(pkg).__file__).resolve().parents[4]
    return prefix / "share" / pkg / "msg" / f"{typ}.msg"


def test_message_definition_is_rosbag2_full_text():
    enc, text = message_definition("deorbit_msgs/msg/GuidanceStatus")
    assert enc == "ros2msg"
    own = _installed_msg("deorbit_msgs", "GuidanceStatus").read_text()
    assert text.startswith(own)
    blocks = text[len(own):].split("\n" + "=" * 80 + "\n")
    assert blocks[0] == ""
    names = [b.splitlines()[0] for b in blocks[1:]]
    # each dependency once, depth first (sorted per level), as rosbag2 writes it
    assert names == ["MSG: builtin_interfaces/Time", "MSG: deorbit_msgs/PlannedArc",
                     "MSG: std_msgs/Header"]
    for b in blocks[1:]:
        name = b.splitlines()[0][5:]
        pkg, typ = name.split("/")
        assert b[len(b.splitlines()[0]) + 1:] == _installed_msg(pkg, typ).read_text()
    enc, text = message_definition("rosgraph_msgs/msg/Clock")
    assert "MSG: builtin_interfaces/Time" in text
    assert type_description_hash("deorbit_msgs/msg/VehicleState").startswith("RIHS01_")


def _synthetic_bag(path, n=95, max_chunk_messages=10):
    from rclpy.serialization import serialize_message
    w = BagWriter(path, run_config={"case": "unit"}, max_chunk_messages=max_chunk_messages)
    w.add_topic(TOPIC["vehicle_state"], TYPE["vehicle_state"])
    w.add_topic(TOPIC["guidance_status"], TYPE["guidance_status"])
    t0 = 1_700_000_000_000_000_000
    for i in range(n):
        w.write(TOPIC["vehicle_state"], serialize_message(pubhelper.sample("vehicle_state", i)),
                t0 + i * 50_000_000)
        if i % 5 == 0:
            w.write(TOPIC["guidance_status"],
                    serialize_message(pubhelper.sample("guidance_status", i // 5)),
                    t0 + i * 50_000_000 + 1)
    return w


def test_repair_recovers_every_complete_chunk_at_any_cut(tmp_path):
    w = _synthetic_bag(tmp_path / "src")
    w.flush()  # everything in complete chunks, no summary/footer (as after SIGKILL)
    data = w.path.read_bytes()
    assert not is_complete(w.path)
    # cut points: around every record boundary, and evenly spread inside records
    bounds, pos = [], 8
    while pos + 9 <= len(data):
        pos += 9 + int.from_bytes(data[pos + 1:pos + 9], "little")
        bounds.append(pos)
    cuts = {0, 5, 8, 9, 20, len(data)} | {b + d for b in bounds for d in (-1, 0, 1)}
    cuts |= set(range(0, len(data), max(1, len(data) // 40)))
    recovered = set()
    for cut in sorted(c for c in cuts if 0 <= c <= len(data)):
        d = tmp_path / f"cut{cut}"
        d.mkdir()
        (d / "cut_0.mcap").write_bytes(data[:cut])
        if cut < 8:
            with pytest.raises(BagError, match="not an MCAP file"):
                repair(d)
            continue
        res = repair(d)
        assert is_complete(d / "cut_0.mcap")
        seqs = [m.sequence for topic, _, m in read_bag(d) if topic == TOPIC["vehicle_state"]]
        assert seqs == list(range(len(seqs)))  # a prefix, nothing corrupt
        assert res.messages == bag_info(d)["message_count"]
        meta = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert meta["message_count"] == res.messages
        if res.messages:
            assert read_metadata(d)["deorbit_run_config"]["case"] == "unit"
        recovered.add(len(seqs))
        shutil.rmtree(d)
    assert max(recovered) == 95 and len(recovered) >= 10
    # a finished bag: repair only regenerates metadata.yaml
    w2 = _synthetic_bag(tmp_path / "done")
    w2.close()
    (tmp_path / "done" / "metadata.yaml").unlink()
    res = repair(tmp_path / "done")
    assert res.was_complete and res.messages == 95 + 19
    assert (tmp_path / "done" / "metadata.yaml").is_file()


def test_bad_bag_dirs_give_clear_errors(tmp_path, capsys):
    missing = tmp_path / "missing"
    assert cli.main(["bag", "info", str(missing)]) == 2
    assert "does not exist" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main(["bag", "repair", str(empty)]) == 2
    assert "no .mcap file" in capsys.readouterr().err
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk_0.mcap").write_bytes(b"not an mcap file at all")
    assert cli.main(["bag", "repair", str(junk)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert cli.main(["bag", "info", str(junk)]) == 2
    capsys.readouterr()
    (junk / "metadata.yaml").write_text("- just a list\n")
    assert cli.main(["bag", "info", str(junk)]) == 2
    assert "not a rosbag2 metadata file" in capsys.readouterr().err
    # recording into a non-empty directory is refused before any ROS starts
    assert cli.main(["record", "--bag", str(junk)]) == 2
    assert "not empty" in capsys.readouterr().err
    from deorbit_guidance.cli import record
    assert record.main(["--bag", str(junk)]) == 2
    assert cli.main(["record", "--bag", str(tmp_path / "new"), "--metadata-json", "{bad"]) == 2
    assert "invalid JSON" in capsys.readouterr().err
    # an unfinished bag: info and reader say to repair it
    w = _synthetic_bag(tmp_path / "open")
    w.flush()
    assert cli.main(["bag", "info", str(tmp_path / "open")]) == 2
    assert "deorbit bag repair" in capsys.readouterr().err
    with pytest.raises(BagError, match="unfinished"):
        list(read_bag(tmp_path / "open"))
    assert cli.main(["bag", "repair", str(tmp_path / "open")]) == 0
    assert "recovered 114 messages" in capsys.readouterr().out
    assert cli.main(["bag", "info", str(tmp_path / "open")]) == 0
    out = capsys.readouterr().out
    assert "messages:  114" in out and "case: unit" in out


# ----------------------------------------------------------------------------------- live

def _check_bag(bag, counts, config=None):
    """Opens the bag with rosbags, mcap + mcap_ros2 and read_bag; checks every message."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    mcap_path = bag / f"{bag.name}_0.mcap"
    assert is_complete(mcap_path)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] >= 5 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == [mcap_path.name]
    assert meta["files"][0]["path"] == mcap_path.name
    yaml_counts = {t["topic_metadata"]["name"]: t["message_count"]
                   for t in meta["topics_with_message_count"]}
    assert yaml_counts == {TOPIC[k]: n for k, n in counts.items()}
    assert meta["message_count"] == sum(counts.values())

    # mcap + mcap_ros2: summary statistics, schema/channel conventions, decoding
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == meta["message_count"]
        assert summary.statistics.message_start_time == \
            meta["starting_time"]["nanoseconds_since_epoch"]
        assert (summary.statistics.message_end_time - summary.statistics.message_start_time
                == meta["duration"]["nanoseconds"])
        assert summary.chunk_indexes and all(c.compression == "zstd"
                                             for c in summary.chunk_indexes)
        for cid, ch in summary.channels.items():
            kind = KIND_OF[ch.topic]
            assert summary.statistics.channel_message_counts.get(cid, 0) == counts[kind]
            assert ch.message_encoding == "cdr"
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == "reliable"
            want_dur = "transient_local" if kind == "entry_interface_report" else "volatile"
            assert qos[0]["durability"] == want_dur
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
            schema = summary.schemas[ch.schema_id]
            assert schema.name == TYPE[kind] and schema.encoding == "ros2msg"
            assert "MSG: builtin_interfaces/Time" in schema.data.decode()
        seen = {k: 0 for k in counts}
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            kind = KIND_OF[channel.topic]
            index = decoded.sequence if kind == "vehicle_state" else seen[kind]
            _same(pubhelper.sample(kind, index), decoded)
            seen[kind] += 1
        assert seen == counts
        md = {m.name: m.metadata for m in reader.iter_metadata()}
    assert "rosbag2" in md and "serialized_metadata" in md["rosbag2"]
    run_cfg = md["deorbit_run_config"]
    assert run_cfg["package_version"] and run_cfg["git_revision"]
    for k, v in (config or {}).items():
        assert run_cfg[k] == (v if isinstance(v, str) else json.dumps(v, sort_keys=True))

    # rosbags on the directory (metadata.yaml + embedded definitions)
    with AnyReader([bag]) as r:
        assert r.message_count == meta["message_count"]
        seen = {k: 0 for k in counts}
        for conn, _ts, raw in r.messages():
            kind = KIND_OF[conn.topic]
            decoded = r.deserialize(raw, conn.msgtype)
            index = decoded.sequence if kind == "vehicle_state" else seen[kind]
            _same(pubhelper.sample(kind, index), decoded)
            seen[kind] += 1
        assert seen == counts
        assert {c.topic: c.msgcount for c in r.connections} == yaml_counts

    # the file itself in log-time order across topics, chunks apart, Statistics right
    for rep in check_bag(bag):
        assert rep.ok, rep.summary()

    # our reader: rclpy messages, log-time order
    got = list(read_bag(bag))
    assert [t for _, t, _ in got] == sorted(t for _, t, _ in got)
    seen = {k: 0 for k in counts}
    for topic, _t, msg in got:
        kind = KIND_OF[topic]
        index = msg.sequence if kind == "vehicle_state" else seen[kind]
        assert msg == pubhelper.sample(kind, index)
        seen[kind] += 1
    assert seen == counts


@pytest.mark.slow                  # recorder and publishers over DDS
def test_live_recording_all_types_closed_by_sigint(tmp_path):
    env = _env(tmp_path)
    bag = tmp_path / "run1"
    config = {"case": "circular-15", "parameters": {"targets": "set3", "hold_s": 1.0}}
    rec = _start_recorder(env, bag, "--clock", "--metadata-json", json.dumps(config))
    pub = None
    try:
        pub = _start_publisher(env, "all", "--count", "5", "--clock")
        _read_line_with(pub, "done 20")
        kinds = ["vehicle_state", "thrust_command", "guidance_status", "clock"]
        _wait_counts(bag, {TOPIC[k]: 5 for k in kinds})
        rec.send_signal(signal.SIGINT)
        out, _ = rec.communicate(timeout=15)
        assert rec.returncode == 0, out
        assert "stopped (SIGINT)" in out and "20 messages" in out, out
        assert pub.wait(timeout=15) == 0
    finally:
        _stop(rec, pub)
    _check_bag(bag, {k: 5 for k in kinds}, config)


@pytest.mark.slow                  # recorder and publishers over DDS
def test_live_sigterm_closes_bag(tmp_path):
    env = _env(tmp_path)
    bag = tmp_path / "run2"
    cfg_file = tmp_path / "cfg.json"
    cfg_file.write_text(json.dumps({"case": "elliptic-1", "seed": 3}))
    rec = _start_recorder(env, bag, "--metadata-json", str(cfg_file))
    pub = None
    try:
        pub = _start_publisher(env, "all", "--count", "3")
        _read_line_with(pub, "done 9")
        kinds = ["vehicle_state", "thrust_command", "guidance_status"]
        _wait_counts(bag, {TOPIC[k]: 3 for k in kinds})
        rec.send_signal(signal.SIGTERM)
        out, _ = rec.communicate(timeout=15)
        assert rec.returncode == 0, out
        assert "stopped (SIGTERM)" in out, out
    finally:
        _stop(rec, pub)
    _check_bag(bag, {k: 3 for k in kinds}, {"case": "elliptic-1", "seed": 3})


@pytest.mark.slow                  # recorder and publishers over DDS
def test_live_stop_on_entry_interface_report(tmp_path):
    env = _env(tmp_path)
    bag = tmp_path / "run3"
    rec = _start_recorder(env, bag, "--stop-on-ei")
    pub = None
    try:
        pub = _start_publisher(env, "all", "--count", "2", "--ei", stdin=subprocess.PIPE)
        _read_line_with(pub, "done 6")
        kinds = ["vehicle_state", "thrust_command", "guidance_status"]
        _wait_counts(bag, {TOPIC[k]: 2 for k in kinds})
        assert rec.poll() is None  # still recording
        pub.stdin.write("ei\n")
        pub.stdin.flush()
        out, _ = rec.communicate(timeout=15)  # exits by itself
        assert rec.returncode == 0, out
        assert "stopped (entry interface report)" in out, out
    finally:
        _stop(rec, pub)
    counts = {k: 2 for k in kinds}
    counts["entry_interface_report"] = 1
    _check_bag(bag, counts)


@pytest.mark.slow                  # recorder and publishers over DDS
def test_live_sigkill_then_repair_loses_at_most_last_second(tmp_path):
    env = _env(tmp_path)
    bag = tmp_path / "run4"
    hz, seconds = 20.0, 3.0
    rec = _start_recorder(env, bag, "--metadata-json", '{"case": "kill-test"}')
    pub = None
    try:
        pub = _start_publisher(env, "rate", "--hz", str(hz), "--seconds", str(seconds))
        line, _ = _read_line_with(pub, "published")
        rec.kill()  # SIGKILL right after the last message was published
        t_kill = time.time()
        rec.wait(timeout=10)
        assert pub.wait(timeout=10) == 0
    finally:
        _stop(rec, pub)
    n = int(line.split()[1])
    t_last_pub = float(line.split()[2])
    assert n == int(hz * seconds)
    mcap_path = bag / f"{bag.name}_0.mcap"
    assert not is_complete(mcap_path) and not (bag / "metadata.yaml").exists()
    res = repair(bag)
    seqs = [m.sequence for _, _, m in read_bag(bag)]
    assert seqs == list(range(len(seqs)))  # nothing corrupt, nothing out of order
    lost = n - len(seqs)
    lost_s = lost / hz
    print(f"\nSIGKILL: {n} published at {hz:.0f} Hz, {len(seqs)} recovered, {lost} lost "
          f"({lost_s:.2f} s of data; kill {1e3 * (t_kill - t_last_pub):.0f} ms after the last "
          f"publish); {res.summary()}")
    assert lost_s <= 1.0, (n, len(seqs))
    info = bag_info(bag)
    assert info["message_count"] == len(seqs)
    assert info["metadata"]["deorbit_run_config"]["case"] == "kill-test"
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == len(seqs)
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as r:
        assert r.message_count == len(seqs)


@pytest.mark.slow                  # recorder and publishers over DDS
def test_cli_record_duration_without_publishers(tmp_path):
    env = _env(tmp_path)
    bag = tmp_path / "idle"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "record", "--bag",
                           str(bag), "--duration-s", "0.5", "--clock"], env=env,
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "stopped (duration)" in proc.stdout
    assert time.monotonic() - t0 < 15
    info = bag_info(bag)
    assert info["message_count"] == 0 and info["topics"] == {}
    assert "package_version" in info["metadata"]["deorbit_run_config"]
    proc = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "bag", "info", str(bag)],
                          env=env, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0 and "messages:  0" in proc.stdout
