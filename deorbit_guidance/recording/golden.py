"""Golden bags: named `deorbit sim` runs over DDS, recorded into bags/ for replay tests.

    deorbit bags list                          the named runs and their exact commands
    deorbit bags regenerate [--only NAME ...]  re-record them (real DDS runs), check each EI
                                               report, replay each new bag, then replace
                                               bags/NAME

What a golden bag records (each at most MAX_BAG_BYTES, 2 MB; tests/test_bag_order.py): the
whole run from its first state to EI, every phase (manual coast, coast, burn(s), final coast).
A case whose manual coast is long (hours at 1 Hz on four topics: 11 MB for elliptic-1) starts
later on its own trajectory instead (`deorbit sim --start-s S`: the case's state coasted S s
two-body, the Earth turned by omega*S, a clock from 0), a few hundred seconds before the
ignition; nothing is thinned, so replay needs no rule to understand.

Each run is `deorbit sim <args> --bag DIR --json --quiet` in a domain of its own (ROS_DOMAIN_ID
from --domain-id, discovery on localhost, ROS logs in a temporary run directory). A new bag
replaces the old one only if the run reached EI with no command timeouts, the EI report is
sensible (`check_report`), the bag is at most MAX_BAG_BYTES and in log-time order
(`order.check_bag`) and `deorbit replay` of the new bag passes; otherwise the old bag
stays and the command exits 1.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

from deorbit_guidance.share import share_path, source_checkout

from .errors import BagError, ReplayError
from .formatting import format_table
from .loading import load_recording
from .order import check_bag
from .replay import replay

SHORT_COAST_SITE = "28.615,-120"
MAX_BAG_BYTES = 2 * 1000 * 1000


@dataclass(frozen=True)
class GoldenRun:
    name: str
    args: tuple
    description: str

    def command(self, bag="bags/" + "{name}") -> List[str]:
        return ["deorbit", "sim", *self.args, "--bag", bag.format(name=self.name)]


GOLDEN_RUNS = (
    GoldenRun("circular-1-cbc",
              ("--case", "circular-1", "--sequence", "CBC", "--targets", "set3",
               "--site", SHORT_COAST_SITE, "--start-s", "4800"),
              "low circular orbit (200 km), coast-burn-coast, shuttle targeting functions; "
              "starts 4,800 s into the case, in the manual coast ~860 s before ignition"),
    GoldenRun("circular-15-cbc",
              ("--case", "circular-15", "--sequence", "CBC", "--targets", "set3",
               "--site", SHORT_COAST_SITE),
              "the 340 km circular case, coast-burn-coast"),
    GoldenRun("circular-22-bcb",
              ("--case", "circular-22", "--sequence", "BCB", "--targets", "set3",
               "--site", "28.615,23", "--profile", "thesis"),
              "high circular orbit (410 km), two burns (burn-coast-burn); thesis profile, since the "
              "standard profile's 600 s final coast rules out a last burn that ends at EI"),
    GoldenRun("elliptic-1-cbc",
              ("--case", "elliptic-1", "--sequence", "CBC", "--targets", "set3",
               "--site", "28.615,23", "--start-s", "57300", "--opportunity", "earliest"),
              "elliptic orbit (200 km perigee, e = 0.02), coast-burn-coast; starts 57,300 s "
              "into the case, ~800 s before ignition, on the pass the case flies from t = 0 "
              "(the earliest from there; EI and burn as the full run's to 1e-8)"),
    GoldenRun("circular-15-cbc-j2",
              ("--case", "circular-15", "--sequence", "CBC", "--targets", "set3",
               "--site", SHORT_COAST_SITE, "--plant-gravity", "j2", "--guidance-gravity", "j2"),
              "circular-15 with a J2 plant and J2-aware guidance (Keplerian guidance misses the targets "
              "by 0.08 deg there, which the run's verdict now fails)"),
)
ELLIPTIC_CANDIDATES = ()   # elliptic-1-cbc is a named run; no other elliptic candidate yet


def runs_by_name():
    return {r.name: r for r in GOLDEN_RUNS}


def default_bags_dir(write: bool = False) -> Path:
    """bags/ to read: the package's share files (deorbit_guidance.share: ament index, source tree,
    sys.prefix); to write (regenerate, --write): the source tree's bags/, ./bags when installed."""
    if not write:
        return share_path("bags")
    src = source_checkout()
    return src / "bags" if src is not None else Path.cwd() / "bags"


def check_report(rep: dict) -> List[str]:
    """Reasons why an EI report is not fit to be golden (empty list: sensible)."""
    bad = []
    if not rep.get("reached"):
        bad.append("EI not reached")
    if int(rep.get("command_timeouts", 0)) != 0:
        bad.append(f"{rep.get('command_timeouts')} command timeouts")
    alt = float(rep.get("altitude_m", float("nan")))
    if not abs(alt - 120e3) < 1.0:
        bad.append(f"EI altitude {alt:.1f} m is not 120 km")
    fpa = float(rep.get("fpa_deg", float("nan")))
    if not -3.0 < fpa < 0.0:
        bad.append(f"EI flight-path angle {fpa:.4f} deg outside (-3, 0)")
    spd = float(rep.get("speed_mps", float("nan")))
    if not 7000.0 < spd < 8500.0:
        bad.append(f"EI speed {spd:.2f} m/s outside (7000, 8500)")
    bt = float(rep.get("burn_time_s", 0.0))
    if not 1.0 < bt < 3000.0:
        bad.append(f"burn time {bt:.1f} s outside (1, 3000)")
    for k in ("time_s", "altitude_m", "speed_mps", "fpa_deg", "range_angle_rad", "crossrange_km",
              "burn_time_s", "propellant_kg", "mass_kg"):
        if not math.isfinite(float(rep.get(k, float("nan")))):
            bad.append(f"{k} is not finite")
    return bad


# EntryInterfaceReport field -> key of the run report (deorbit sim --json, summary.md)
EI_FIELDS = {"time_s": "time_s", "altitude_m": "altitude_m", "speed_mps": "speed_mps",
             "fpa_deg": "fpa_deg", "range_angle_rad": "range_angle_rad",
             "crossrange_km": "crossrange_km", "propellant_used_kg": "propellant_kg",
             "burn_time_s": "burn_time_s", "mass_kg": "mass_kg"}


def ei_mismatch(msg, rep: dict, rel_tol: float = 1e-12) -> str:
    """'' if every EntryInterfaceReport field is finite and equals the run report, else why."""
    bad = []
    for field_name, key in EI_FIELDS.items():
        got = float(getattr(msg, field_name))
        want = float(rep.get(key, float("nan")))
        if not math.isfinite(got):
            bad.append(f"{field_name} is not finite")
        elif not math.isclose(got, want, rel_tol=rel_tol, abs_tol=1e-12):
            bad.append(f"{field_name} {got!r} != report {want!r}")
    return "; ".join(bad)


def _domain(base: int, i: int) -> int:
    return 1 + (base + 7 * i) % 100


def _record(run: GoldenRun, dom: int, timeout_s: float, log):
    """One DDS run into a temporary bag. Returns (bag, report, work dir, problem, retryable)."""
    work = Path(tempfile.mkdtemp(prefix=f"deorbit-golden-{run.name}-"))
    bag = work / run.name
    cmd = [sys.executable, "-m", "deorbit_guidance.cli", "sim", *run.args, "--bag", str(bag),
           "--json", "--quiet", "--domain-id", str(dom), "--run-dir", str(work / "run"),
           "--timeout-s", str(timeout_s)]
    env = dict(os.environ)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.update(ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(work / "ros_log"))
    log(f"[bags] {run.name}: {' '.join(run.command())} (domain {dom})")
    try:
        res = subprocess.run(cmd, env=env, capture_output=True, text=True,
                             timeout=timeout_s + 120)
    except subprocess.TimeoutExpired:
        return None, None, work, "deorbit sim did not finish", True
    if res.returncode != 0:
        return None, None, work, f"deorbit sim failed (rc {res.returncode}):\n" \
            f"{res.stderr[-2000:]}", True
    rep = json.loads(res.stdout)
    problems = check_report(rep)
    if problems:
        return None, rep, work, f"EI report not sensible ({'; '.join(problems)})", False
    try:
        recd = load_recording(bag)
    except ReplayError as exc:
        return None, rep, work, f"new bag unreadable ({exc})", True
    mismatch = ei_mismatch(recd.ei, rep)
    if mismatch:
        return None, rep, work, f"the bag's EI report {mismatch}", False
    gaps, unanswered = recd.missing_states(), recd.unanswered_states()
    if gaps or unanswered:
        return None, rep, work, (f"incomplete recording ({gaps} states missing, {unanswered} "
                                 f"without a command: the recorder lagged)"), True
    size = sum(f.stat().st_size for f in bag.iterdir())
    if size > MAX_BAG_BYTES:
        return None, rep, work, f"new bag is {size} bytes, over {MAX_BAG_BYTES}", False
    try:
        disorder = [r.summary() for r in check_bag(bag) if not r.ok]
    except BagError as exc:
        disorder = [str(exc)]
    if disorder:
        return None, rep, work, f"new bag out of order: {'; '.join(disorder)}", False
    try:
        rr = replay(bag)
    except ReplayError as exc:
        return None, rep, work, f"new bag does not replay ({exc})", False
    if not rr.ok:
        return None, rep, work, f"new bag does not replay cleanly:\n{format_table(rr)}", False
    return bag, rep, work, "", False


def regenerate(bags_dir: Path, only: Optional[List[str]] = None, domain_base: Optional[int] = None,
               timeout_s: float = 900.0, retries: int = 2, log=print) -> int:
    """Re-records the named runs into bags_dir; returns the number of runs that failed."""
    runs = runs_by_name()
    names = list(only) if only else list(runs)
    unknown = [n for n in names if n not in runs]
    if unknown:
        raise ReplayError(f"unknown golden run(s) {', '.join(unknown)}; known: "
                          f"{', '.join(runs)}")
    bags_dir = Path(bags_dir)
    bags_dir.mkdir(parents=True, exist_ok=True)
    base = os.getpid() if domain_base is None else domain_base
    failures = 0
    k = 0
    # record every run first, replace bags/ only after the last one: a bag moved in earlier
    # would make the source tree dirty for the next recordings (their git_revision '-dirty')
    done = []
    for name in names:
        run = runs[name]
        for _attempt in range(1 + max(0, retries)):
            bag, rep, work, problem, retryable = _record(run, _domain(base, k), timeout_s, log)
            k += 1
            if bag is not None or not retryable:
                break
            log(f"[bags] {name}: {problem}; retrying")
            shutil.rmtree(work, ignore_errors=True)
        if bag is None:
            failures += 1
            log(f"[bags] {name}: {problem}; kept the old bag")
            shutil.rmtree(work, ignore_errors=True)
            continue
        done.append((name, bag, rep, work))
    for name, bag, rep, work in done:
        dest = bags_dir / name
        if dest.exists():
            shutil.rmtree(dest)
        # rosbag2 names the file after the directory: the same name, so a plain move works
        shutil.move(str(bag), str(dest))
        size = sum(p.stat().st_size for p in dest.iterdir())
        log(f"[bags] {name}: EI t={rep['time_s']:.3f} s h={rep['altitude_m']:.3f} m "
            f"V={rep['speed_mps']:.4f} m/s fpa={rep['fpa_deg']:.5f} deg "
            f"range={rep['range_angle_rad']:.5f} rad CR={rep['crossrange_km']:.3f} km "
            f"burn={rep['burn_time_s']:.3f} s prop={rep['propellant_kg']:.3f} kg; "
            f"wall {rep['wall_time_s']:.1f} s; bag {size} bytes -> {dest}")
        shutil.rmtree(work, ignore_errors=True)
    return failures
