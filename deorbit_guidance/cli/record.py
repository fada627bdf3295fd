"""`deorbit record`: record topics of a running system into an MCAP bag (the recorder node).

    deorbit record --bag DIR [--topics T ...] [--all] [--clock] [--stop-on-ei]
                   [--duration-s N] [--metadata-json JSON_OR_FILE] [--use-sim-time]
                   [--acknowledge STATE_TOPIC ACK_TOPIC]

Also the recorder's own process: `python -m deorbit_guidance.cli.record --bag DIR ...` (what
`deorbit sim --bag` starts), with the same options. Bad bag directories and arguments exit 2
with one line.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Optional

from deorbit_guidance.errors import UsageError
from deorbit_guidance.recording.errors import BagError


def add_arguments(p: argparse.ArgumentParser, bag_required=True):
    p.add_argument("--bag", required=bag_required, help="bag directory to create (must not exist "
                   "or be empty)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="topics to record (default: the deorbit topics)")
    p.add_argument("--all", action="store_true", dest="all_topics",
                   help="record every topic (except /rosout, /parameter_events)")
    p.add_argument("--clock", action="store_true", help="record /clock too")
    p.add_argument("--stop-on-ei", action="store_true",
                   help="stop after the first EntryInterfaceReport")
    p.add_argument("--duration-s", type=float, default=None, help="stop after N seconds")
    p.add_argument("--metadata-json", default=None,
                   help="run configuration: a JSON object, inline or a file")
    p.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd")
    p.add_argument("--use-sim-time", action="store_true",
                   help="log times are sim time: the recorder's clock is /clock (as ros2 bag "
                   "record --use-sim-time); messages are written in log-time order either way")
    p.add_argument("--acknowledge", nargs=2, metavar=("STATE_TOPIC", "ACK_TOPIC"), default=None,
                   help="publish on ACK_TOPIC (rosgraph_msgs/Clock) the stamp of the newest "
                   "STATE_TOPIC message written, every few: a lockstep plant waits for it "
                   "(sim_node recorder_window_s; what `deorbit sim --bag` runs)")


def load_metadata_json(value: Optional[str]) -> dict:
    """--metadata-json: an inline JSON object or the path of a file holding one."""
    if not value:
        return {}
    text = value
    if not value.lstrip().startswith("{"):
        p = Path(value)
        if not p.is_file():
            raise UsageError(f"--metadata-json: neither a JSON object nor a file: {value!r}")
        text = p.read_text(encoding="utf-8")
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise UsageError(f"--metadata-json: invalid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise UsageError("--metadata-json: must be a JSON object")
    return data


def run_from_args(args) -> int:
    """Records as the options say; UsageError for bad options or a bad bag directory."""
    from deorbit_guidance.recording.recorder_node import run  # rclpy: only when recording
    metadata = load_metadata_json(args.metadata_json)
    try:
        return run(args.bag, topics=args.topics, clock=args.clock, all_topics=args.all_topics,
                   stop_on_ei=args.stop_on_ei, duration_s=args.duration_s, metadata=metadata,
                   compression=args.compression, use_sim_time=args.use_sim_time,
                   acknowledge=tuple(args.acknowledge) if args.acknowledge else None)
    except BagError as exc:
        raise UsageError(str(exc)) from None


def _cmd_record(args):
    run_from_args(args)
    return 0


def register(subparsers):
    rec = subparsers.add_parser("record", help="record deorbit topics into an MCAP bag",
                                description="Record topics of a running system into a "
                                "rosbag2-compatible MCAP bag directory (Ctrl-C to stop).")
    add_arguments(rec)
    rec.set_defaults(func=_cmd_record)


def main(argv=None) -> int:
    """The recorder process: `python -m deorbit_guidance.cli.record --bag DIR ...`."""
    p = argparse.ArgumentParser(prog="python -m deorbit_guidance.cli.record",
                                description="Record deorbit topics into an MCAP bag")
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        run_from_args(args)
    except UsageError as exc:
        print(f"recorder: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
