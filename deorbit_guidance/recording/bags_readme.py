"""bags/README.md generated from the bags themselves (`deorbit bags list --markdown`).

Every figure of the table is read from the bag: the EntryInterfaceReport the plant published
(time, speed, flight-path angle, range angle, crossrange, burn time, propellant), the run
configuration record (case, plant gravity, git revision, recording time) and the topics of
metadata.yaml. Nothing is typed by hand, so the page cannot go stale: regenerate it after
`deorbit bags regenerate` (which does so itself).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import List, Optional

from .bagdir import METADATA_FILE
from .errors import BagError, ReplayError
from .golden import GOLDEN_RUNS, GoldenRun
from .loading import load_recording

HEADER = """# Golden bags

Recorded `deorbit sim` runs over DDS (sim node, guidance node and recorder as separate
processes, lockstep pacing), replayed by `tests/test_replay.py` without DDS
(`deorbit replay BAG`). Each bag is a rosbag2-compatible MCAP bag directory
(`NAME/NAME_0.mcap` + `metadata.yaml`) with the run configuration in the MCAP metadata record
`deorbit_run_config` (also `custom_data` of metadata.yaml).

What a golden bag records: the whole run, first state to EI, at 1 Hz on every topic (manual
coast, coast, burn(s), final coast: every phase), at most 2 MB. A case whose manual coast is
hours long starts later on its own trajectory (`--start-s S`: the case's state coasted S s
two-body and the Earth turned by ω·S, on a clock from 0), a few hundred seconds before
ignition; nothing is thinned. Log times are sim time (the recorder's clock is /clock, as
`ros2 bag record --use-sim-time`), in order across topics, chunks apart in time
(`tests/test_bag_order.py` checks every bag, as `mcap doctor --strict-message-order` would);
`ros2 bag play --clock` replays a bag in sim time (docs/interfaces.md).

This page is generated from the bags (`deorbit bags list --markdown > bags/README.md`); every
figure below is the bag's own EntryInterfaceReport.
"""

FOOTER = """
## Regenerating

    deorbit bags list                                # the named runs and their commands
    deorbit bags regenerate                          # all of them (then rewrites this page)
    deorbit bags regenerate --only circular-15-cbc   # one (or several names)

The named runs are `GOLDEN_RUNS` in `deorbit_guidance/recording/golden.py`. A new bag replaces
the old one only if the run reached EI with no command timeouts, every EI report field is
finite, the report is sensible, the bag is at most 2 MB and in log-time order and `deorbit
replay` of the new bag passes. Record all of them at one clean revision (commit first; the
revision column says `-dirty` otherwise, and `tests/test_bag_order.py` fails on it) on an
otherwise idle machine.
"""


def _f(x, fmt: str) -> str:
    return format(x, fmt) if isinstance(x, float) and math.isfinite(x) else "NaN"


def bag_row(bag: Path, run: Optional[GoldenRun]) -> List[str]:
    """One table row of a bag (ReplayError/BagError when it cannot be read)."""
    rec = load_recording(bag, need_ei=True)
    m = rec.ei
    cfg = rec.run_config
    rev = str(cfg.get("git_revision", "unknown"))
    what = run.description if run else f"case {cfg.get('case', '?')}"
    command = f"`{' '.join(run.command())}`" if run else "(not a named run)"
    ei = (f"{_f(m.time_s, '.3f')} s, {_f(m.speed_mps, '.4f')} m/s, {_f(m.fpa_deg, '.5f')}°, "
          f"{_f(m.range_angle_rad, '.5f')} rad, {_f(m.crossrange_km, '.3f')} km")
    burn = f"{_f(m.burn_time_s, '.3f')} s, {_f(m.propellant_used_kg, '.3f')} kg"
    size = sum(f.stat().st_size for f in bag.iterdir() if f.is_file())
    extra = f"plant {rec.plant_gravity}, {m.command_timeouts} timeouts, {size / 1e6:.2f} MB"
    return [f"`{bag.name}`", what, command, ei, burn, extra, f"`{rev[:12]}{'-dirty' if rev.endswith('-dirty') else ''}`"]  # noqa: E501


def bag_dirs(bags_dir: Path) -> List[Path]:
    """Bag directories under bags_dir (those with metadata.yaml), named runs first."""
    names = [r.name for r in GOLDEN_RUNS]
    found = sorted(p for p in Path(bags_dir).iterdir() if (p / METADATA_FILE).is_file())
    return sorted(found, key=lambda p: (names.index(p.name) if p.name in names else len(names),
                                        p.name))


def readme_markdown(bags_dir) -> str:
    """The README text for bags_dir (a bag that cannot be read gets a row that says so)."""
    runs = {r.name: r for r in GOLDEN_RUNS}
    lines = [HEADER, "| bag | what | command (from the repository root) | EI (t, V, γ, Θ, CR) | "
             "burn, propellant | plant, timeouts | revision |", "|---|---|---|---|---|---|---|"]
    missing = [r.name for r in GOLDEN_RUNS if not (Path(bags_dir) / r.name).is_dir()]
    for bag in bag_dirs(Path(bags_dir)):
        try:
            row = bag_row(bag, runs.get(bag.name))
        except (ReplayError, BagError) as exc:
            row = [f"`{bag.name}`", f"unreadable: {exc}", "", "", "", "", ""]
        lines.append("| " + " | ".join(row) + " |")
    if missing:
        lines.append("")
        lines.append("Named runs with no bag yet: " + ", ".join(f"`{n}`" for n in missing) + ".")
    return "\n".join(lines) + "\n" + FOOTER
