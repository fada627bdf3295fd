"""`deorbit compare`: the optimal guidance, the Shuttle-style mode and the impulsive estimate
side by side on catalogue cases, against the same EI condition (the Shuttle target line
v_r = c1 + c2·v_h at the EI radius), as Markdown and JSON.

  deorbit compare [--cases circular-1..28,elliptic-1..30|all] [--profile standard]
                  [--sequence CBC|auto] [--jobs N] [--json] [--out-md docs/compare.md]
                  [--out-json docs/compare.json] [--resume] [--case-timeout-s S]

Per case, all from the catalogue state at t = 0 (open loop, the `deorbit solve` path):

* impulsive: the least single Keplerian impulse onto the target line (Stern / Green & Stern
  optimal burn point with the EI speed and flight-path angle tied by the line, through
  baselines.impulsive.EIRelation); propellant by the rocket equation with the model's own
  exhaust speed T/ṁ (the one the finite burns deplete mass with);
* shuttle: ShuttleGuidance's first targeting (Tempelman 1973 Sections 1 and 2), i.e.
  `deorbit solve --mode shuttle`: its own opportunity, chosen with Tempelman's crossrange
  (site at the landing time vs the orbit plane, |d_CR| <= limits.crossrange_tol_m);
* optimal: plan_deorbit (or plan_auto) with target set `line` and the requested sequence,
  i.e. `deorbit solve --targets line`: its own target point and window, chosen with the
  crossrange at EI (site at the EI time vs the orbit plane, <= 1000 km);
* same opportunity: the optimal guidance solved from the Shuttle plan's opportunity:
  CBC from the state `SAME_OPP_MARGIN_S` before the Shuttle ignition (the leading coast
  optimised locally, Solver.solve: the same burn-start neighbourhood), BC from the state at
  the Shuttle ignition itself (same ignition time and state, optimal steering and burn
  length), and CBC from half an orbit before the Shuttle ignition (same revolution: the
  leading coast may reach the cheapest burn point of that revolution; the crossrange then
  differs from the Shuttle plan's and is reported, not enforced).

Runs one worker process per case (--jobs at a time, `fanout`), each killed after
--case-timeout-s (what it had finished is kept), writes one JSON line per case to
<out-json>.partial.jsonl as soon as it is done (--resume reuses the finished rows made with the
same settings), and renders the Markdown and JSON from those rows. The case itself is in
`compare_case`, the page in `compare_md`.
"""
from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from deorbit_guidance.cases import UnknownCaseError, parse_case_list
from deorbit_guidance.config import SEQUENCE_CHOICES
from deorbit_guidance.constants import PROFILES
from deorbit_guidance.errors import UsageError

from .compare_case import ROW_VERSION, clean, derive, make_row, run_case
from .compare_md import fmt, render_json, render_md
from .fanout import Job, fan_out

DEFAULT_SEQUENCE = "CBC"                 # --sequence when not given (left out of the command line)

DEFAULT_CASES = "circular-1..28,elliptic-1..30"
DEFAULT_TIMEOUT_S = 900.0


# --- case lists -----------------------------------------------------------------------------
def parse_cases(text):
    """Case names from a --cases list (cases.parse_case_list); bad input -> UsageError."""
    try:
        return parse_case_list(text)
    except UnknownCaseError as exc:
        raise UsageError(f"case {exc.name!r} out of range: circular-1..28, elliptic-1..30") from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None


# --- worker pool with per-case timeouts -----------------------------------------------------
def _case(send, name, profile, sequence):
    """In the worker: one case; each part goes to the parent as soon as it is done."""
    np.seterr(all="ignore")
    run_case(name, profile, sequence, send=lambda part, data: send(part, clean(data)))


def run_pool(names, settings, jobs, timeout_s, on_row, progress=None):
    """Run the cases, at most `jobs` worker processes at a time; on_row(row) for each."""
    total = len(names)
    count = {"k": 0}
    notes = {"error": None, "died": "worker exited (code {})",
             "timeout": f"case timeout after {timeout_s:g} s"}

    def on_message(job, msg):
        part, data = msg
        job.state.setdefault("parts", {})[part] = data

    def on_done(job, outcome, value):
        if outcome == "result":
            status, note = "done", ""
        elif outcome == "error":
            status, note = "error", value
        elif outcome == "died":
            status, note = "error", notes["died"].format(value)
        else:
            status, note = "timeout", notes["timeout"]
        row = make_row(job.key, settings, job.state.get("parts", {}), status, note, job.wall_s)
        count["k"] += 1
        on_row(row)
        if progress:
            progress(count["k"], total, row)

    fan_out([Job(n, (n, settings["profile"], settings["sequence"]), name=f"compare-{n}")
             for n in names], _case, jobs, timeout_s=timeout_s, on_done=on_done,
            on_message=on_message, poll_s=0.05)


# --- JSONL partial results ------------------------------------------------------------------
def partial_path(out_json) -> Path:
    return Path(str(out_json) + ".partial.jsonl")


def load_partial(path: Path, settings) -> dict:
    """Rows of earlier runs with the same settings (last one per case wins)."""
    rows = {}
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue                    # a line cut by an interrupted write
        if row.get("version") == ROW_VERSION and row.get("settings") == settings and "case" in row:
            rows[row["case"]] = derive(row)
    return rows


# --- CLI ---------------------------------------------------------------------------------------
def register(sub):
    p = sub.add_parser("compare", help="optimal vs Shuttle-style vs impulsive, side by side (Markdown + JSON)")
    p.add_argument("--cases", default=DEFAULT_CASES, help=f"case list (default {DEFAULT_CASES}; or all)")
    p.add_argument("--profile", default="standard", help="conventions: " + ", ".join(PROFILES))
    p.add_argument("--sequence", default=DEFAULT_SEQUENCE, help="optimal burn sequence: " + ", ".join(SEQUENCE_CHOICES))
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--json", action="store_true", help="print the JSON document on stdout")
    p.add_argument("--out-md", default="docs/compare.md", help="Markdown output (default docs/compare.md)")
    p.add_argument("--out-json", default="docs/compare.json", help="JSON output (default docs/compare.json)")
    p.add_argument("--resume", action="store_true",
                   help="reuse finished rows of <out-json>.partial.jsonl made with the same settings")
    p.add_argument("--case-timeout-s", type=float, default=DEFAULT_TIMEOUT_S,
                   help=f"wall-time limit per case (default {DEFAULT_TIMEOUT_S:g} s)")
    p.add_argument("--notes", help="a text file of Markdown lines for the Findings section of --out-md")
    p.set_defaults(func=run)


def _command_line(args, names):
    parts = ["deorbit compare"]
    if args.cases != DEFAULT_CASES:
        parts.append(f"--cases {args.cases}")
    if args.profile != "standard":
        parts.append(f"--profile {args.profile}")
    if args.sequence != DEFAULT_SEQUENCE:
        parts.append(f"--sequence {args.sequence}")
    if args.out_md != "docs/compare.md":
        parts.append(f"--out-md {args.out_md}")
    if args.out_json != "docs/compare.json":
        parts.append(f"--out-json {args.out_json}")
    return " ".join(parts)


def run(args):
    names = parse_cases(args.cases)
    if args.profile not in PROFILES:
        raise UsageError(f"unknown profile {args.profile!r}; known: {', '.join(PROFILES)}")
    if args.sequence not in SEQUENCE_CHOICES:
        raise UsageError(f"unknown sequence {args.sequence!r}; use one of {', '.join(SEQUENCE_CHOICES)}")
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {jobs}")
    if not (math.isfinite(args.case_timeout_s) and args.case_timeout_s > 0):
        raise UsageError(f"--case-timeout-s must be a positive number, got {args.case_timeout_s}")
    for opt, path in (("--out-md", args.out_md), ("--out-json", args.out_json)):
        if not path or Path(path).is_dir():
            raise UsageError(f"{opt} must be a file path, got {path!r}")
    notes = []
    if args.notes:
        try:
            notes = Path(args.notes).read_text().strip().splitlines()
        except OSError as exc:
            raise UsageError(f"cannot read --notes file: {exc}") from None
    settings = {"profile": args.profile, "sequence": args.sequence}
    out_md, out_json = Path(args.out_md), Path(args.out_json)
    part = partial_path(out_json)
    try:
        out_json.parent.mkdir(parents=True, exist_ok=True)
        out_md.parent.mkdir(parents=True, exist_ok=True)
        rows = load_partial(part, settings) if args.resume else {}
        if not args.resume and part.exists():
            part.unlink()
    except OSError as exc:
        raise UsageError(f"cannot write the outputs: {exc}") from None
    rows = {n: r for n, r in rows.items() if r.get("status") == "done"}
    todo = [n for n in names if n not in rows]
    if args.resume:
        print(f"compare: {len(names) - len(todo)} case(s) reused from {part}, {len(todo)} to run",
              file=sys.stderr)
    # the solvers are imported (compare_case) before the workers fork: every case uses the same code
    t0 = time.perf_counter()

    def on_row(row):
        rows[row["case"]] = row
        with part.open("a") as fh:
            fh.write(json.dumps(clean(row)) + "\n")
            fh.flush()

    def progress(k, total, row):
        sh, op = row["shuttle"], row["optimal"]
        print(f"[{k}/{total}] {row['case']}: {row['status']}"
              f", shuttle {fmt(sh.get('propellant_kg')) if sh.get('valid') else 'invalid'}"
              f", optimal {fmt(op.get('propellant_kg')) if op.get('valid') else 'invalid'}"
              f", saving {fmt(row['saving_pct'], '+.4f')} %  ({row['wall_s']:.1f} s)", file=sys.stderr, flush=True)

    def _term(*_):
        raise KeyboardInterrupt
    old_term = signal.signal(signal.SIGTERM, _term)
    interrupted = False
    try:
        run_pool(todo, settings, jobs, args.case_timeout_s, on_row, progress)
    except KeyboardInterrupt:
        interrupted = True
        print(f"compare: interrupted; finished rows are in {part} (rerun with --resume)", file=sys.stderr)
    finally:
        signal.signal(signal.SIGTERM, old_term)
    meta = {"command": _command_line(args, names), "json_name": out_json.name, "wall_s": time.perf_counter() - t0,
            "jobs": jobs, "timeout_s": args.case_timeout_s, "notes": notes}
    doc = render_json(rows, names, settings, meta)
    out_md.write_text(render_md(rows, names, settings, meta))
    out_json.write_text(json.dumps(doc, indent=1) + "\n")
    s = doc["summary"]
    print(f"compare: {s['finished']}/{s['cases']} finished; valid shuttle {s['valid']['shuttle']}, optimal "
          f"{s['valid']['optimal']}, both {s['valid']['both']}; saving {fmt(s['saving_pct_min'], '.4f')} … "
          f"{fmt(s['saving_pct_max'], '.4f')} %; optimal never more: {s['optimal_never_more']}"
          f"{'' if not s['violations'] else ' (violations: ' + ', '.join(s['violations']) + ')'}; "
          f"wrote {out_md} and {out_json}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc))
    return 130 if interrupted else 0
