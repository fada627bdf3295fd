"""Property-based fuzzing (hypothesis) of the state/command handlers and the solver entry points.

    .venv/bin/python -m validation.fuzz [--scale 1.0] [--seed 0] [--out docs/fuzz.json]

Properties, each over generated inputs (extreme, non-finite, malformed and plausible ones):

* check_state / check_command never raise; what they accept is finite, within the vehicle's
  limits, a unit direction;
* CommandHolder under any sequence of offers and steps: never raises, its segments fill the
  step, it burns only on a fresh valid command with a finite unit direction;
* Guidance.update on any state (tiny budgets): never raises, its command is either flagged
  invalid or finite with a unit direction, and it returns within its budget;
* plan_deorbit and Solver.solve with a small budget on plausible and implausible states:
  never raise (but PlanError for a refused state), return within the budget.

The quick profile runs in the default test suite (tests/test_fuzz.py); scale 1.0 generates
over 10,000 cases in total (the slow-marked test and this script).
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time
from dataclasses import dataclass, field, replace

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import seed as hyp_seed
from hypothesis import strategies as st

from deorbit_guidance.arc_kernels import compile_all
from deorbit_guidance.budget import Budget
from deorbit_guidance.cases import elements_to_state
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.constants import GuidanceLimits
from deorbit_guidance.errors import PlanError
from deorbit_guidance.guidance import Guidance
from deorbit_guidance.interfaces import (
    DIRECTION_UNIT_TOL,
    FRAME_ID,
    Command,
    check_command,
    check_state,
    command_from_output,
)
from deorbit_guidance.planning import Solver, choose_target, plan_deorbit
from sim_node.engine import CommandHolder

CFG = GuidanceConfig()
MU = CFG.profile.mu_m3ps2
R_REF = CFG.profile.r_ref_m
WALL_S = 0.3                      # the small solve budget of the fuzzed solves
# A solve stops within 50 ms (or 10 %) of its wall budget (issue 29): the watchdog is checked
# at every residual and Jacobian (budget.py), also in the solver's uncounted continuations
# (budget.WatchOnly), so the work between two checks is at most a few ms of CPU and a solve
# returns within one check of its deadline. On a machine loaded by other processes that one
# check takes longer in wall time: this process got only a share of a CPU. The bound is
# therefore the overrun past the deadline scaled by wall / CPU time of the call (1 on an idle
# machine, where it is the plain 50 ms); it fails when the code runs long between checks (an
# integration, a line search or a cold start that does not look at the clock), not when the
# machine is busy. Measured on the quick profile (tests/test_fuzz.py, 2 cores shared with
# other work): the longest call 0.313 s against the 0.3 s budget.
OVERRUN_S = max(0.05, 0.1 * WALL_S)
TINY = replace(CFG, limits=replace(GuidanceLimits(), first_plan_wall_s=WALL_S, first_plan_max_iterations=200,
                                   resolve_wall_s=WALL_S, resolve_max_iterations=50))

# --- strategies --------------------------------------------------------------------------------
EDGE = [0.0, -0.0, 1.0, -1.0, 1e-300, -1e-300, 1e300, -1e300, math.nan, math.inf, -math.inf,
        R_REF, R_REF + 120e3, 7.8e3, 5e4, 9.5e4, 1e30]
any_float = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(EDGE))
odd = st.one_of(st.none(), st.text(max_size=3), st.booleans(), st.lists(st.floats(), max_size=2))
component = st.one_of(any_float, any_float, any_float, odd)
vector = st.one_of(st.lists(any_float, min_size=3, max_size=3), st.lists(component, min_size=0, max_size=5))
frame = st.one_of(st.just(FRAME_ID), st.just(FRAME_ID), st.text(max_size=4))


@st.composite
def orbit_state(draw):
    """(r, v) of a plausible-to-wild orbit: altitude, eccentricity, angles, speed factor."""
    alt = draw(st.one_of(st.floats(-200e3, 6000e3), st.sampled_from([150e3, 400e3, 2000e3])))
    e = draw(st.one_of(st.floats(0.0, 0.3), st.just(0.0)))
    inc = draw(st.floats(0.0, 180.0))
    raan, argp, nu = (draw(st.floats(0.0, 360.0)) for _ in range(3))
    r, v = elements_to_state(R_REF + alt, e, inc, raan, argp, nu, MU)
    k = draw(st.one_of(st.just(1.0), st.floats(0.5, 1.5)))
    return np.asarray(r), np.asarray(v) * k


mass = st.one_of(st.floats(40e3, 1e5), st.sampled_from([50000.0, 50001.0, 51000.0, 95254.38, 95254.39, 1e7,
                                                        1e30, 0.0, -1.0, math.nan]))


def _counted(prop):
    """prop, with its exceptions counted (and re-raised for hypothesis to shrink)."""
    @functools.wraps(prop)
    def wrapped(*args, **kwargs):
        try:
            prop(*args, **kwargs)
        except AssertionError:
            TALLY.violations += 1
            raise
        except Exception:
            TALLY.crashes += 1
            raise
    return wrapped


def _unit_finite(d) -> bool:
    d = [float(x) for x in d]
    return all(math.isfinite(x) for x in d) and abs(math.sqrt(sum(x * x for x in d)) - 1.0) <= DIRECTION_UNIT_TOL


@dataclass
class Tally:
    """What a run saw: cases per property, failures (crash / bad command / over budget)."""
    cases: dict = field(default_factory=dict)
    crashes: int = 0                 # examples that raised (anything but a property violation)
    violations: int = 0              # examples that broke a property (bad command, over budget, ...)
    failed: dict = field(default_factory=dict)      # property -> the error hypothesis shrank to
    max_solve_s: float = 0.0
    max_overrun_s: float = -math.inf    # longest time past the budget (s; negative: none ran past it)
    max_overrun_share: float = -math.inf  # the largest overrun / allowed_overrun_s (<= 1 holds the bound)
    slowest: dict = field(default_factory=dict)     # property -> longest call (s)

    def count(self, name):
        self.cases[name] = self.cases.get(name, 0) + 1

    @property
    def total(self):
        return sum(self.cases.values())


TALLY = Tally()


# --- properties ------------------------------------------------------------------------------------
def prop_check_state(fr, r, v, m, with_config):
    TALLY.count("check_state")
    why = check_state(fr, r, v, m, CFG if with_config else None)
    assert why is None or (isinstance(why, str) and why and "\n" not in why)
    if why is None:
        vals = [float(x) for x in (*r, *v, m)]
        assert all(math.isfinite(x) for x in vals) and float(m) > 0
        if with_config:
            assert CFG.vehicle.dry_mass_kg < float(m) <= CFG.vehicle.mass_kg * (1 + 1e-12)


def prop_check_command(on, d, sw, stamp, valid, hold, fr):
    TALLY.count("check_command")
    cmd = Command(on, tuple(d) if isinstance(d, list) else d, sw, stamp, valid=valid, hold_s=hold, frame_id=fr)
    why = check_command(cmd)
    assert why is None or (isinstance(why, str) and why)
    if why is None:
        assert valid and _unit_finite(d) and 0 < float(hold) <= 60.0


command = st.builds(lambda on, d, sw, stamp, valid, hold: Command(on, tuple(d) if isinstance(d, list) else d,
                                                                 sw, stamp, valid=valid, hold_s=hold),
                    st.booleans(), st.one_of(vector, st.just([1.0, 0.0, 0.0]), st.just([0.0, 0.6, 0.8])),
                    st.one_of(any_float, st.floats(-1.0, 2.0)), st.one_of(any_float, st.floats(0.0, 100.0)),
                    st.booleans(), st.one_of(any_float, st.floats(0.0, 3.0)))


def prop_holder(ops, safe_action):
    TALLY.count("command_holder")
    h = CommandHolder(safe_action)
    t = 0.0
    for op in ops:
        if isinstance(op, Command):
            h.offer(op)
            continue
        dt = op
        segs = h.segments(t, dt)
        assert abs(sum(s[0] for s in segs) - dt) <= 1e-9 * max(1.0, dt)
        cur = h.current
        for dur, on, d, sw in segs:
            assert dur >= -1e-12
            if on or (0.0 <= sw < dur):
                assert cur is not None and check_command(cur) is None and _unit_finite(d)
        if safe_action == "engine_off" and cur is not None:
            # nothing burns past the end of the held command's hold
            t_on_end = t + sum(s[0] for s in segs if s[2] is not None)
            assert t_on_end <= cur.stamp_s + cur.hold_s + 1e-6 or not any(s[1] for s in segs)
        t += dt
    assert h.command_timeouts == h.timeouts_burning + h.timeouts_coasting


holder_ops = st.lists(st.one_of(command, st.floats(1e-3, 2.0), st.just(1.0)), max_size=25)


def _start():
    """(wall, this thread's CPU) clocks at the start of a bounded call."""
    return time.perf_counter(), time.thread_time()


def allowed_overrun_s(wall_s: float, cpu_s: float) -> float:
    """OVERRUN_S scaled by the share of a CPU the call got (wall / CPU time, at least 1)."""
    return OVERRUN_S * max(1.0, wall_s / max(cpu_s, 1e-6))


def _bounded(t0, name):
    dt = time.perf_counter() - t0[0]
    cpu = time.thread_time() - t0[1]
    over = dt - WALL_S
    TALLY.max_solve_s = max(TALLY.max_solve_s, dt)
    TALLY.slowest[name] = max(TALLY.slowest.get(name, 0.0), dt)
    TALLY.max_overrun_s = max(TALLY.max_overrun_s, over)
    allowed = allowed_overrun_s(dt, cpu)
    TALLY.max_overrun_share = max(TALLY.max_overrun_share, over / allowed)
    assert over <= allowed, (f"took {dt:.3f} s ({cpu:.3f} s CPU), {over * 1e3:.0f} ms past the {WALL_S} s budget "
                             f"(allowed {allowed * 1e3:.0f} ms)")


def prop_guidance(states):
    TALLY.count("guidance_update")
    g = Guidance(TINY)
    for t, r, v, m in states:
        t0 = _start()
        out = g.update(t, r, v, m)
        _bounded(t0, "guidance_update")
        cmd = command_from_output(out, float(t) if math.isfinite(float(t)) else 0.0)
        assert check_command(cmd) is None or not cmd.valid
        if cmd.valid:
            assert _unit_finite(cmd.direction) and math.isfinite(cmd.switch_after_s)


def prop_plan_deorbit(case):
    TALLY.count("plan_deorbit")
    r, v, m, seq = case
    t0 = _start()
    try:
        plan = plan_deorbit(0.0, r, v, m, TINY, sequence=seq, budget=Budget(WALL_S, 200, "fuzz"))
    except PlanError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    finally:
        _bounded(t0, "plan_deorbit")
    assert plan.converged or plan.reason


def prop_solver(case):
    TALLY.count("solver_solve")
    r, v, m, seq = case
    try:
        unit = choose_target(0.0, r, v, CFG).unit
    except Exception:              # noqa: BLE001 - a state choose_target cannot use: no target
        unit = np.array([1.0, 0.0, 0.0])
    t0 = _start()
    plan = Solver(CFG, seq, unit).solve(0.0, r, v, m, budget=Budget(WALL_S, 100, "fuzz"))
    _bounded(t0, "solver_solve")
    assert plan.converged or plan.reason
    if plan.converged:
        assert all(math.isfinite(a.duration_s) and a.duration_s >= 0 for a in plan.arcs)


guidance_state = st.one_of(
    st.tuples(any_float, vector, vector, any_float),
    st.builds(lambda t, rv, m: (t, rv[0], rv[1], m), st.floats(0.0, 1e5), orbit_state(), mass))
seqs = st.sampled_from(["BC", "CBC", "BCB", "BCBC"])


orbit_case = st.tuples(orbit_state(), mass, seqs).map(lambda a: (a[0][0], a[0][1], a[1], a[2]))


# --- running -------------------------------------------------------------------------------------
# name -> (property, strategies, examples at scale 1.0)
PROPERTIES = {
    "check_state": (prop_check_state, (frame, vector, vector, st.one_of(any_float, odd), st.booleans()), 3000),
    "check_command": (prop_check_command, (st.booleans(), vector, any_float, any_float, st.booleans(),
                                           any_float, frame), 3000),
    "command_holder": (prop_holder, (holder_ops, st.sampled_from(["engine_off", "hold_last"])), 3000),
    "guidance_update": (prop_guidance, (st.lists(guidance_state, min_size=1, max_size=3),), 400),
    "plan_deorbit": (prop_plan_deorbit, (orbit_case,), 400),
    "solver_solve": (prop_solver, (orbit_case,), 400),
}


def run(scale: float = 1.0, seed: int | None = 0, names=None) -> dict:
    """Run every property with round(examples * scale) cases; returns the tally as a dict.
    A failing property raises (hypothesis prints the shrunk example)."""
    TALLY.cases.clear()
    TALLY.failed.clear()
    TALLY.crashes = TALLY.violations = 0
    TALLY.max_solve_s = 0.0
    TALLY.max_overrun_s = TALLY.max_overrun_share = -math.inf
    TALLY.slowest.clear()
    compile_all()                  # load the compiled kernels once: not a cost of any one solve
    t0 = time.perf_counter()
    for name, (prop, strategies, n) in PROPERTIES.items():
        if names and name not in names:
            continue
        examples = max(1, round(n * scale))
        cfg = settings(max_examples=examples, deadline=None, database=None, derandomize=seed is None,
                       suppress_health_check=list(HealthCheck))
        test = given(*strategies)(cfg(_counted(prop)))
        if seed is not None:
            test = hyp_seed(seed)(test)
        try:
            test()
        except Exception as exc:       # noqa: BLE001 - recorded; the caller decides
            TALLY.failed[name] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    return {"cases": dict(TALLY.cases), "total": TALLY.total, "crashes": TALLY.crashes,
            "violations": TALLY.violations, "failed": dict(TALLY.failed),
            "max_solve_s": TALLY.max_solve_s, "slowest_s": dict(TALLY.slowest), "solve_budget_s": WALL_S,
            "max_overrun_s": TALLY.max_overrun_s, "max_overrun_share": TALLY.max_overrun_share,
            "overrun_limit_s": OVERRUN_S, "wall_s": time.perf_counter() - t0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0, help="examples per property relative to the full run")
    ap.add_argument("--seed", type=int, default=0, help="derandomised run (same cases each time)")
    ap.add_argument("--out", help="write the tally as JSON here")
    args = ap.parse_args(argv)
    res = run(args.scale, args.seed)
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    return 0 if not res["failed"] else 1


if __name__ == "__main__":
    sys.exit(main())
