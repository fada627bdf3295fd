"""A Monte Carlo campaign: N runs of one case on dask.distributed, resumable, every run a row.

Layout of the output directory:
    campaign.json          settings, campaign seed, run count, the dispersion YAML text and digest
    rows.partial.jsonl     one JSON row per finished run, appended and fsynced as it finishes
    runs.parquet           all rows, by run id (written when the campaign ends)
    summary.md, *.png      results (montecarlo.results)

Run i flies with seed `run_seed(S, i)` (sim_node.dispersions), so the rows do not depend on the
number of workers or the finishing order. `resume=True` re-reads rows.partial.jsonl and flies
only the run ids not in it (the settings, seed and dispersions must be the campaign's; the run
count may grow). A killed driver loses at most the runs that were in flight.

Only the driver writes rows, one per finished task, so no run is recorded twice. A run whose
worker process dies (SIGKILL, OOM, a crash) is re-run by dask on another worker (the scheduler's
`distributed.scheduler.allowed-failures`, 3 by default), to the same row. A run that still has no
result (its task lost for good: KilledWorker, a lost scheduler) is not a row - `fly_run` turns
every failure of the run itself into a row, so what is left is the machinery's - : the campaign
writes the rows it has and raises `CampaignIncomplete` naming those runs, and `--resume` flies them.
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from sim_node.dispersions import DispersionSpec, run_seed

from .distributed import open_client, run_tasks
from .run import SETTING_KEYS, fly_run, settings_of

META = "campaign.json"
PARTIAL = "rows.partial.jsonl"
PARQUET = "runs.parquet"


class CampaignError(ValueError):
    """A campaign that cannot start (the CLI makes it one line, exit 2)."""


class CampaignIncomplete(RuntimeError):
    """Runs that got no row because their task was lost (not the run's own failure: the
    worker died for good, the scheduler went away); `--resume` flies them (CLI: exit 1)."""

    def __init__(self, lost: dict):
        self.lost = dict(sorted(lost.items()))
        ids = ", ".join(str(i) for i in self.lost)
        first = next(iter(self.lost.values()), "")
        super().__init__(f"{len(self.lost)} run(s) got no row, their task was lost ({first}): "
                         f"run ids {ids}; --resume flies them")


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def append_row(path: Path, row: dict):
    with path.open("a") as fh:
        fh.write(json.dumps({k: _clean(v) for k, v in row.items()}, allow_nan=False) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def read_rows(path: Path, log=None) -> dict:
    """run_id -> row of the rows recorded in a partial file (later lines win)."""
    rows: dict = {}
    if not path.exists():
        return rows
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            if log:
                log(f"{path}:{i}: unreadable line skipped (interrupted write?)")
            continue
        rows[int(row["run_id"])] = row
    return rows


def meta_of(settings: dict, spec: DispersionSpec, seed: int, runs: int) -> dict:
    return {"settings": {k: settings[k] for k in SETTING_KEYS}, "seed": int(seed),
            "runs": int(runs), "dispersions_digest": spec.digest, "dispersions_yaml": spec.text}


def _same_campaign(old: dict, new: dict) -> str | None:
    old = {**old, "settings": settings_of(old.get("settings", {}))}
    for k in ("settings", "seed", "dispersions_digest"):
        if old.get(k) != new.get(k):
            return k
    return None


def prepare(out_dir, settings, spec, seed, runs, resume: bool, log=None):
    """Check / write campaign.json; returns (meta, recorded rows by run id)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise CampaignError(f"--out {out} is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    meta = meta_of(settings, spec, seed, runs)
    meta_path = out / META
    done = {}
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise CampaignError(f"{meta_path} is unreadable: {exc}") from None
        if not resume:
            raise CampaignError(f"{out} already holds a campaign: use --resume, or another --out")
        diff = _same_campaign(old, meta)
        if diff:
            raise CampaignError(f"--resume: the {diff} differ from the campaign in {out}")
        done = {i: r for i, r in read_rows(out / PARTIAL, log).items() if i < runs}
        meta["runs"] = max(runs, int(old.get("runs", runs)))
    elif resume and (out / PARTIAL).exists():
        raise CampaignError(f"--resume: {out} has rows but no {META}")
    tmp = meta_path.with_name(META + ".tmp")
    tmp.write_text(json.dumps(meta, indent=1) + "\n")
    os.replace(tmp, meta_path)
    return meta, done


def run_campaign(out_dir, settings: dict, spec: DispersionSpec, seed: int, runs: int, *,
                 workers=None, scheduler=None, resume=False, log=None, client=None) -> dict:
    """Fly the missing runs of the campaign; returns all rows by run id (see the module doc)."""
    log = log or (lambda msg: None)
    out = Path(out_dir)
    _, done = prepare(out, settings, spec, seed, runs, resume, log)
    todo = [i for i in range(runs) if i not in done]
    partial = out / PARTIAL
    where = f"scheduler {scheduler}" if scheduler else f"{workers or os.cpu_count()} local worker(s)"
    log(f"deorbit montecarlo: {settings['case']}, {runs} run(s): {len(done)} recorded, "
        f"{len(todo)} to fly on {where}; rows in {partial}")
    if not todo:
        return done
    t0 = time.monotonic()
    tasks = [(i, (settings, spec.text, i, run_seed(seed, i))) for i in todo]
    ctx = open_client(workers, scheduler) if client is None else _given(client)
    finished = 0
    lost: dict = {}
    with ctx as cl:
        for key, outcome, value in run_tasks(cl, tasks, fly_run, tag="mc-run"):
            if outcome != "result":
                # fly_run returns a row for every failure of the run itself: this is the
                # machinery's (the task's worker died past dask's retries, the scheduler is gone)
                lost[key] = str(value)
                log(f"run {key}: no row, its task was lost ({value}); --resume flies it")
                continue
            row = value
            append_row(partial, row)
            done[key] = row
            finished += 1
            el = time.monotonic() - t0
            rate = finished / el * 3600.0 if el > 0 else 0.0
            eta = (len(todo) - finished) / (finished / el) if finished and el > 0 else float("nan")
            log(f"[{len(done)}/{runs}] run {key}: {row['status']}"
                + (f", fpa err {row['fpa_err_deg']:+.4f} deg, speed err {row['speed_err_mps']:+.2f} m/s, "
                   f"{row['propellant_kg']:.0f} kg, {'in' if row['success'] else 'OUT of'} corridor"
                   if row.get("fpa_err_deg") is not None else f" ({row['reason']})")
                + f"; {rate:.0f} runs/h, ETA {eta / 60:.0f} min")
    if lost:
        raise CampaignIncomplete(lost)
    return done


class _given:
    """A caller's client as a context (not closed here)."""

    def __init__(self, client):
        self.client = client

    def __enter__(self):
        return self.client

    def __exit__(self, *exc):
        return False
