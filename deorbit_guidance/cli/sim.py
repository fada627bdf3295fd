"""`deorbit sim`: fly a case in closed loop - over ROS 2 (separate processes) or in-process.

Over DDS (default) it starts, as separate processes of this Python:
    python -m sim_node.node                              (plant, /clock, lockstep)
    python -m deorbit_guidance.nodes.guidance_node       (guidance)
    python -m deorbit_guidance.recording.recorder_node --bag DIR   (with --bag, if present)
with their parameters written as rclpy parameter files into the run directory, in a domain
of their own (ROS_DOMAIN_ID from the pid or --domain-id, discovery on localhost, ROS logs in
the run directory). The launcher subscribes to the (transient-local) EntryInterfaceReport,
shows progress from GuidanceStatus on stderr, prints the report and shuts the children down
(SIGINT, then SIGTERM / kill after a grace period). The report ends with a verdict
(closed_loop.verdict): ok when EI is within 0.02 deg / 2 m/s of the targets and the crossrange
limit, no command timed out during a burn and the guidance answered to the end. Exit 0 =
verdict ok, 1 = not ok or run failed (timeout, child crash, EI not reached, or at once with one
stderr line: a first plan no retry can make, guidance.propellant_shortfall / GuidanceOutput.infeasible),
2 = bad input.

`--in-process` runs deorbit_guidance.closed_loop.fly (same Plant, Guidance, step order) with
no ROS at all; both give the same EI report. This module is the option handling (a Setup from
the options) and the in-process run; the processes and the ROS side are in `launch`.
"""
from __future__ import annotations

import argparse
import math
import re
import sys
from dataclasses import dataclass

from deorbit_guidance.cases import MAX_START_S, get_case, later_start
from deorbit_guidance.closed_loop import DEFAULT_MAX_TIME_S, fly
from deorbit_guidance.config import ConfigError, GuidanceConfig
from deorbit_guidance.errors import PlanError, UsageError
from deorbit_guidance.guidance import propellant_shortfall
from deorbit_guidance.interfaces import FRAME_ID, Phase, check_state
from deorbit_guidance.planning.outer_loop import reachable_site
from sim_node.gravity import GRAVITY_MODELS

from .guidance_options import add_guidance_options, site_of
from .launch import PACINGS, Progress, print_report, run_dds
from .options import parse_floats


def register(subparsers):
    p = subparsers.add_parser(
        "sim", help="fly a case in closed loop (sim + guidance nodes over ROS 2, or in-process)",
        description=__doc__.split("\n\n")[0])
    p.add_argument("--case", default="circular-15", help="case name (default circular-15)")
    p.add_argument("--start-s", type=float, default=0.0, metavar="S",
                   help="start S s into the case: its state coasted S s (two-body, the profile's "
                   "mu; Kepler plant only) and the Earth turned by omega*S "
                   "(profile.earth_angle_deg), on a clock that starts at 0 (golden bags: skip "
                   "the long manual coast)")
    p.add_argument("--state", metavar="x,y,z,vx,vy,vz",
                   help="initial ECI state instead of a case (m, m/s)")
    p.add_argument("--mass", type=float, metavar="KG", help="initial mass (default: vehicle's)")
    add_guidance_options(p)            # the ones `deorbit solve` takes
    p.add_argument("--plant-gravity", default="kepler", choices=GRAVITY_MODELS)
    p.add_argument("--bag", metavar="DIR", help="record the run (recorder node) into DIR")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--in-process", action="store_true",
                   help="no ROS: run the same loop in this process")
    p.add_argument("--timeout-s", type=float, default=900.0,
                   help="wall-clock limit of the run (default 900)")
    p.add_argument("--max-sim-time-s", type=float, default=DEFAULT_MAX_TIME_S,
                   help="stop if EI is not reached within this simulated time")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: from the pid, 1..100)")
    p.add_argument("--namespace", metavar="NS", default="/",
                   help="ROS namespace of this vehicle's nodes (e.g. /v1: topics /v1/deorbit/..., "
                        "clock /v1/clock), so several vehicles share one domain")
    p.add_argument("--pacing", default="lockstep", choices=PACINGS)
    p.add_argument("--speed-factor", type=float, default=1.0,
                   help="realtime pacing: simulated seconds per wall second")
    p.add_argument("--command-timeout-s", type=float, default=30.0,
                   help="lockstep: wall seconds the plant waits for each command")
    p.add_argument("--run-dir", metavar="DIR",
                   help="where parameter files and node logs go (default: a temp dir)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--respawn", action="store_true",
                   help="restart the guidance node when it exits before EI (as ROS 2 launch's respawn=True)")
    p.add_argument("--max-respawns", type=int, default=3, help="with --respawn: at most this many restarts")
    # fault injection for the fault table (validation/faults.py): kill@SIM_S, stop@SIM_S:WALL_S
    # (the guidance node), killrec@SIM_S, stoprec@SIM_S:WALL_S (the recorder); --state-fault: the states reach the
    # guidance through sim_node.fault_relay, e.g. drop=0.1,seed=15 / delay=0.2 / dup,reorder
    p.add_argument("--fault", action="append", default=[], help=argparse.SUPPRESS)
    p.add_argument("--state-fault", default="", help=argparse.SUPPRESS)
    # test hook: a replacement guidance node command line (e.g. a scripted fake)
    p.add_argument("--guidance-node-cmd", help=argparse.SUPPRESS)
    p.set_defaults(func=run)


@dataclass
class Setup:
    config: GuidanceConfig
    case_name: str
    r0: list
    v0: list
    mass_kg: float
    plant_gravity: str
    start_s: float = 0.0


def build_setup(args) -> Setup:
    params = {"targets.set": args.targets, "guidance.sequence": args.sequence,
              "guidance.gravity": args.guidance_gravity, "profile.name": args.profile,
              "vehicle.name": args.vehicle, "guidance.mode": args.mode,
              "guidance.method": args.method}
    if args.opportunity:
        params["guidance.opportunity"] = args.opportunity
    if args.site:
        s = site_of(args.site)
        params.update({"site.name": s.name, "site.lat_deg": s.lat_deg, "site.lon_deg": s.lon_deg})
    try:
        config = GuidanceConfig.from_params(params)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    mu = config.profile.mu_m3ps2
    start_s = float(getattr(args, "start_s", 0.0) or 0.0)
    if args.state:
        if start_s:
            raise UsageError("--start-s coasts a --case; with --state give the state itself")
        x = parse_floats(args.state, 6, "--state")
        r0, v0, case_name = x[:3], x[3:], "state"
    else:
        try:
            r, v = get_case(args.case).state(mu)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        if start_s:
            r, v, config = start_later(config, params, r, v, start_s, args.plant_gravity)
        r0, v0, case_name = [float(c) for c in r], [float(c) for c in v], args.case
    mass = config.vehicle.mass_kg if args.mass is None else args.mass
    if not (math.isfinite(mass) and config.vehicle.dry_mass_kg <= mass <= 1e7):
        raise UsageError(f"--mass must be between the dry mass {config.vehicle.dry_mass_kg:g} kg "
                         f"and 1e7 kg, got {mass:g}")
    if not (math.sqrt(sum(c * c for c in r0)) > config.profile.r_ref_m + config.targets.ei_altitude_m):
        raise UsageError("the initial state must be above the entry interface")
    # the guidance's own checks, before any process starts: a state the vehicle cannot be in,
    # a landing site the orbit never comes near
    why = check_state(FRAME_ID, r0, v0, mass, config)
    if why is not None and mass > config.vehicle.dry_mass_kg:
        raise UsageError(why)
    if config.mode == "optimal":
        try:
            reachable_site(0.0, r0, v0, config)
        except PlanError as exc:
            raise UsageError(str(exc)) from None
    for name, val, lo in (("--timeout-s", args.timeout_s, 0.0),
                          ("--max-sim-time-s", args.max_sim_time_s, 1.0),
                          ("--speed-factor", args.speed_factor, 1e-3),
                          ("--command-timeout-s", args.command_timeout_s, 1e-3)):
        if not (math.isfinite(val) and val > lo):
            raise UsageError(f"{name} must be a finite number > {lo:g}, got {val}")
    args.faults = [parse_fault(f) for f in args.fault]
    args.state_faults = parse_state_fault(args.state_fault)
    if args.max_respawns < 0:
        raise UsageError(f"--max-respawns must be >= 0, got {args.max_respawns}")
    ns = getattr(args, "namespace", "/") or "/"
    if ns.strip("/") and not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*",
                                          ns.strip("/")):
        raise UsageError(f"--namespace {ns!r}: not a ROS namespace (e.g. /v1)")
    if args.domain_id is not None and not 0 <= args.domain_id <= 101:
        raise UsageError(f"--domain-id must be in 0..101, got {args.domain_id}")
    return Setup(config, case_name, r0, v0, float(mass), args.plant_gravity, start_s)


def start_later(config: GuidanceConfig, params: dict, r, v, start_s: float, plant_gravity: str):
    """(r, v, config) of a run that starts start_s into the case (cases.later_start): the state
    coasted two-body (what the Kepler plant flies), the Earth's angle at the new t = 0 advanced
    by omega*start_s, so site, passes and EI geometry are the case's own, only the clock starts later."""
    if not (math.isfinite(start_s) and 0.0 <= start_s <= MAX_START_S):
        raise UsageError(f"--start-s must be in 0..{MAX_START_S:.0f} s, got {start_s}")
    if plant_gravity != "kepler":
        raise UsageError("--start-s coasts two-body: it needs --plant-gravity kepler")
    rr, vv, angle = later_start(r, v, start_s, config.profile)
    try:
        config = GuidanceConfig.from_params(dict(params, **{"profile.earth_angle_deg": angle}))
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    return [float(c) for c in rr], [float(c) for c in vv], config


FAULT_HELP = "use kill@SIM_S, stop@SIM_S:WALL_S, killrec@SIM_S or stoprec@SIM_S:WALL_S"


def parse_fault(text: str):
    """'kill@25560', 'stop@25560:5' (guidance node), 'killrec@2082', 'stoprec@2082:3' (recorder)
    -> (action, sim time s, wall seconds)."""
    action, _, rest = str(text).partition("@")
    at, _, dur = rest.partition(":")
    try:
        at_s, dur_s = float(at), float(dur or 0.0)
    except ValueError:
        raise UsageError(f"--fault {text!r}: {FAULT_HELP}") from None
    if action not in ("kill", "stop", "killrec", "stoprec") or not (math.isfinite(at_s) and at_s >= 0 and math.isfinite(dur_s)
                                              and dur_s >= 0):
        raise UsageError(f"--fault {text!r}: {FAULT_HELP}")
    return action, at_s, dur_s


STATE_FAULT_HELP = "use drop=P,delay=S,dup,reorder,seed=N (any of them)"


def parse_state_fault(text: str) -> list:
    """'drop=0.1,seed=15' / 'delay=0.2' / 'dup,reorder' -> the fault relay's arguments."""
    out: list = []
    for item in filter(None, (x.strip() for x in str(text or "").split(","))):
        key, eq, val = item.partition("=")
        try:
            if key in ("dup", "reorder") and not eq:
                out.append("--duplicate" if key == "dup" else "--reorder")
            elif key == "drop" and 0.0 <= float(val) < 1.0:
                out += ["--drop", repr(float(val))]
            elif key == "delay" and 0.0 <= float(val) <= 10.0:
                out += ["--delay-s", repr(float(val))]
            elif key == "seed" and eq:
                out += ["--seed", str(int(val))]
            else:
                raise ValueError(item)
        except ValueError:
            raise UsageError(f"--state-fault {text!r}: {STATE_FAULT_HELP}") from None
    return out


def run(args):
    setup = build_setup(args)
    # a flight no retry of the first plan can save ends before any process starts (both runs);
    # the in-process loop also ends at once on the guidance's own `infeasible` answer
    short = propellant_shortfall(setup.r0, setup.v0, setup.mass_kg, setup.config)
    if short:
        print(f"deorbit: error: no first plan: {short}", file=sys.stderr)
        return 1
    if args.in_process:
        return run_in_process(setup, args)
    return run_dds(setup, args)


def run_in_process(setup: Setup, args):
    if args.bag:
        raise UsageError("--bag needs the ROS run (drop --in-process)")
    prog = Progress(not args.quiet)
    rep = fly(setup.config, setup.r0, setup.v0, setup.mass_kg, setup.plant_gravity,
              max_time_s=args.max_sim_time_s, case_name=setup.case_name,
              progress=lambda t, out: prog(t, int(Phase.FAULT) if out is None else int(out.phase)))
    rep["bag"] = None
    print_report(rep, args.json)
    if rep.get("infeasible"):          # ended at once: a first plan no retry can make
        print(f"deorbit: error: {rep['infeasible']}", file=sys.stderr)
        return 1
    return 0 if rep["ok"] else 1
