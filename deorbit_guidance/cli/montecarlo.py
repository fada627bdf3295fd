"""`deorbit montecarlo`: a dispersion campaign of one case on dask.distributed.

    deorbit montecarlo --case C --runs N [--seed S] [--dispersions FILE] [--workers N]
                       [--scheduler ADDRESS] [--start-s S] [--resume] --out DIR
    deorbit montecarlo --render --out DIR            (results from the recorded rows only)
    deorbit montecarlo --rerun RUN_ID --out DIR [--bag BAGDIR]

Runs fly in-process (closed_loop.fly with the navigation and engine errors of their draws) on a
LocalCluster of this machine's cores, or on the workers of an existing scheduler. Rows go to
DIR/rows.partial.jsonl as they finish (so --resume flies only the missing runs); at the end
DIR/runs.parquet, DIR/summary.md and the plots are written. `--rerun` re-flies one run with its
draws: in-process it prints its row and whether it equals the recorded one; with --bag it flies
over ROS 2 (sim node, navigation node, guidance node, recorder) and records the bag, which
`deorbit replay` replays. Exit 0: done (a rerun: its row matches); 1: a rerun that differs or
failed, or runs whose task was lost for good (a worker that kept dying; they have no row, the
error line names them: rerun with --resume); 2: bad input; 130: interrupted (rerun with --resume).
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from deorbit_guidance.cases import MAX_START_S, get_case
from deorbit_guidance.config import GRAVITY_CHOICES, SEQUENCE_CHOICES, ConfigError
from deorbit_guidance.constants import PROFILES, VEHICLES
from deorbit_guidance.errors import UsageError
from deorbit_guidance.montecarlo.campaign import (
    META,
    PARTIAL,
    CampaignError,
    CampaignIncomplete,
    read_rows,
    run_campaign,
)
from deorbit_guidance.montecarlo.run import (
    DEFAULT_SETTINGS,
    VOLATILE,
    config_of,
    fly_run,
    settings_of,
)
from deorbit_guidance.targets import SET_NAMES
from sim_node.dispersions import DispersionError, default_spec_path, load_spec, parse_spec, run_seed
from sim_node.gravity import GRAVITY_MODELS


def register(subparsers):
    p = subparsers.add_parser(
        "montecarlo", help="Monte Carlo dispersion campaign on dask.distributed (rows, summary, plots)",
        description=__doc__.split("\n\n")[0])
    d = DEFAULT_SETTINGS
    p.add_argument("--case", default=d["case"], help=f"case name (default {d['case']})")
    p.add_argument("--runs", type=int, help="number of runs (run ids 0..N-1)")
    p.add_argument("--seed", type=int, default=1, help="campaign seed (default 1)")
    p.add_argument("--dispersions", metavar="FILE",
                   help="dispersion YAML (default config/dispersions.yaml)")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing dask scheduler (e.g. tcp://127.0.0.1:8786) instead of a LocalCluster")
    p.add_argument("--out", required=True, metavar="DIR", help="campaign directory")
    p.add_argument("--resume", action="store_true", help="fly only the runs not recorded in DIR")
    p.add_argument("--render", action="store_true",
                   help="fly nothing: write runs.parquet, summary.md and plots from the recorded rows")
    p.add_argument("--rerun", type=int, metavar="RUN_ID", help="re-fly one run of the campaign in DIR")
    p.add_argument("--bag", metavar="BAGDIR", help="with --rerun: fly over ROS 2 and record this bag")
    p.add_argument("--targets", default=d["targets"], choices=SET_NAMES)
    p.add_argument("--sequence", default=d["sequence"], choices=[s for s in SEQUENCE_CHOICES])
    p.add_argument("--plant-gravity", default=d["plant_gravity"], choices=GRAVITY_MODELS)
    p.add_argument("--guidance-gravity", default=d["guidance_gravity"], choices=GRAVITY_CHOICES)
    p.add_argument("--profile", default=d["profile"], choices=sorted(PROFILES))
    p.add_argument("--vehicle", default=d["vehicle"], choices=sorted(VEHICLES))
    p.add_argument("--opportunity", metavar="POLICY", default=d["opportunity"],
                   help="which pass over the site (guidance.opportunity; default: the profile's)")
    p.add_argument("--start-s", type=float, default=d["start_s"], metavar="S",
                   help="every run starts S s into the case (as `deorbit sim --start-s`: the state "
                   "coasted two-body, the Earth turned by omega*S; Kepler plant only), its "
                   "dispersions applied from there (short campaigns: skip the manual coast)")
    p.add_argument("--max-sim-time-s", type=float, default=d["max_sim_time_s"])
    p.add_argument("--run-timeout-s", type=float, default=d["timeout_s"],
                   help=f"wall-clock limit of one run (default {d['timeout_s']:g})")
    p.add_argument("--domain-id", type=int, help="--rerun --bag: ROS_DOMAIN_ID")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def _settings(args) -> dict:
    s = {"case": args.case, "targets": args.targets, "sequence": args.sequence,
         "plant_gravity": args.plant_gravity, "guidance_gravity": args.guidance_gravity,
         "profile": args.profile, "vehicle": args.vehicle,
         "max_sim_time_s": float(args.max_sim_time_s), "timeout_s": float(args.run_timeout_s),
         "opportunity": args.opportunity or "", "start_s": float(args.start_s)}
    if not (math.isfinite(s["start_s"]) and 0.0 <= s["start_s"] <= MAX_START_S):
        raise UsageError(f"--start-s must be in 0..{MAX_START_S:.0f} s, got {s['start_s']}")
    if s["start_s"] and s["plant_gravity"] != "kepler":
        raise UsageError("--start-s coasts two-body: it needs --plant-gravity kepler")
    try:
        get_case(s["case"])
        config_of(s)
    except (ValueError, ConfigError) as exc:
        raise UsageError(str(exc).splitlines()[0]) from None
    for name, val in (("--max-sim-time-s", s["max_sim_time_s"]), ("--run-timeout-s", s["timeout_s"])):
        if not (math.isfinite(val) and val > 0):
            raise UsageError(f"{name} must be a finite number > 0, got {val}")
    return s


def _spec(args):
    try:
        return load_spec(args.dispersions or default_spec_path())
    except DispersionError as exc:
        raise UsageError(str(exc)) from None


def run(args):
    log = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    if args.bag and args.rerun is None:
        raise UsageError("--bag needs --rerun RUN_ID")
    if args.rerun is not None:
        return rerun(args, log)
    if args.render:
        return render(Path(args.out), log)
    if args.runs is None:
        raise UsageError("--runs N is required (or --render / --rerun RUN_ID)")
    if not 1 <= args.runs <= 10_000_000:
        raise UsageError(f"--runs must be in 1..10000000, got {args.runs}")
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise UsageError("--workers is for the LocalCluster; drop it with --scheduler")
    settings, spec = _settings(args), _spec(args)
    try:
        run_campaign(args.out, settings, spec, args.seed, args.runs, workers=args.workers,
                     scheduler=args.scheduler, resume=args.resume, log=log)
    except CampaignError as exc:
        raise UsageError(str(exc)) from None
    except CampaignIncomplete as exc:
        render(Path(args.out), log)
        print(f"deorbit montecarlo: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        if args.scheduler:
            raise UsageError(f"cannot reach the scheduler {args.scheduler}: {exc}") from None
        raise
    except KeyboardInterrupt:
        log(f"deorbit montecarlo: interrupted; finished rows are in {Path(args.out) / PARTIAL}; "
            "rerun with --resume")
        return 130
    return render(Path(args.out), log)


def _load_campaign(out: Path):
    try:
        meta = json.loads((out / META).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise UsageError(f"{out} holds no readable campaign ({META}: {exc})") from None
    try:
        spec = parse_spec(meta["dispersions_yaml"], f"{out / META}")
    except DispersionError as exc:
        raise UsageError(str(exc)) from None
    return meta, spec


def render(out: Path, log) -> int:
    from deorbit_guidance.montecarlo.results import write_results
    meta, spec = _load_campaign(out)
    rows = read_rows(out / PARTIAL, log)
    paths = write_results(out, meta, spec, rows)
    log(f"deorbit montecarlo: {len(rows)}/{meta['runs']} run(s) recorded; wrote "
        + ", ".join(str(p) for p in paths))
    return 0


def comparable(row: dict) -> dict:
    """A row without its machine-dependent columns (wall time)."""
    return {k: v for k, v in row.items() if k not in VOLATILE}


def rerun(args, log) -> int:
    out = Path(args.out)
    meta, spec = _load_campaign(out)
    settings = settings_of(meta["settings"])
    rid = int(args.rerun)
    if not 0 <= rid < int(meta["runs"]):
        raise UsageError(f"--rerun: run ids of this campaign are 0..{int(meta['runs']) - 1}, got {rid}")
    seed = run_seed(meta["seed"], rid)
    recorded = read_rows(out / PARTIAL).get(rid)
    if args.bag:
        from .montecarlo_dds import rerun_dds
        row = rerun_dds(settings, spec, rid, seed, args, log)
    else:
        row = json.loads(json.dumps(fly_run(settings, spec.text, rid, seed), allow_nan=False,
                                    default=float))
    print(json.dumps(row, indent=1))
    if recorded is None:
        log(f"deorbit montecarlo: run {rid} has no recorded row to compare with")
        return 0 if row["status"] == "reached" else 1
    a, b = comparable(recorded), comparable(row)
    diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    if diff:
        log(f"deorbit montecarlo: run {rid} differs from its recorded row in: {', '.join(diff)}")
        return 1
    log(f"deorbit montecarlo: run {rid} reproduces its recorded row exactly")
    return 0
