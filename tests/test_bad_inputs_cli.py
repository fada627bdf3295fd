"""Clear ends for the last bad inputs a new user tried (issue 29, item 3).

"No solution" is exit 1 with one stderr line; physical parameters outside their sane ranges
are exit 2 naming the range; a first plan no retry can make (too little propellant to reach
EI at all, an unreachable site) ends the run at once, while a transient failure keeps the
back-off. Each end is one stderr line and its exit code, well within 60 s.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from deorbit_guidance.cases import get_case
from deorbit_guidance.cli import main
from deorbit_guidance.closed_loop import fly
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.guidance import Guidance, propellant_shortfall
from deorbit_guidance.interfaces import Phase

CFG = GuidanceConfig()
R15, V15 = get_case("circular-15").state(CFG.profile.mu_m3ps2)
R_LOW_INC = np.array([6778137.0, 0.0, 0.0])                 # 10 deg inclination: KSC unreachable
V_LOW_INC = np.array([0.0, 7551.9, 1331.6])


def _cli(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("argv,needle", [
    (["--altitude-km", "1e9"], "at most 100000 km"),
    (["--altitude-km", "250", "--mu", "1"], "3.9461e+14..4.0259e+14 m^3/s^2"),
    (["--altitude-km", "250", "--ei-speed", "20000"], "escape speed 11076.3 m/s"),
    (["--altitude-km", "250", "--ei-speed", "7000"], "circular speed 7832.1 m/s"),
    (["--altitude-km", "250", "--ei-altitude-km", "5000"], "in (0, 1000) km"),
    (["--table", "4.2", "--ei-speed", "12000"], "escape speed"),
])
def test_impulsive_out_of_range_physics_is_exit_2_naming_the_range(argv, needle, capsys):
    rc, out, err = _cli(["impulsive", *argv], capsys)
    assert rc == 2 and out == "" and err.count("\n") == 1 and needle in err, err


@pytest.mark.parametrize("json_out", [False, True])
def test_impulsive_no_solution_is_exit_1_with_one_stderr_line(json_out, capsys):
    """5000 km is a sane orbit, but above the transfer apogee: the report, then exit 1."""
    rc, out, err = _cli(["impulsive", "--altitude-km", "5000", *(["--json"] if json_out else [])], capsys)
    assert rc == 1 and err.count("\n") == 1 and err.startswith("deorbit: no solution: circular orbit at 5000 km")
    if json_out:
        assert json.loads(out)["exists"] is False
    else:
        assert "no solution" in out


def test_impulsive_in_range_still_solves(capsys):
    rc, out, err = _cli(["impulsive", "--altitude-km", "250", "--mu", "thesis", "--ei-speed", "7900"], capsys)
    assert rc == 0 and err == "" and "delta_v_mps" in out


def test_sim_with_too_little_propellant_ends_at_once_with_one_line():
    """The reported run: 1,000 kg on board, a day of retries, exit 1, nothing on stderr."""
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "sim", "--in-process", "--case",
                        "circular-15", "--mass", "51000"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 1 and p.stderr.count("\n") == 1, p.stderr
    assert "only 1000 kg on board" in p.stderr and time.monotonic() - t0 < 60


def test_propellant_shortfall_is_a_lower_bound():
    """Circular-15 (340 km): lowering the perigee to EI needs 64.4 m/s, about 1 t from 51 t; a
    full tank passes, so does a state already descending through EI."""
    assert "needs at least 1036 kg" in propellant_shortfall(R15, V15, 51000.0, CFG)
    assert propellant_shortfall(R15, V15, CFG.vehicle.mass_kg, CFG) == ""
    assert propellant_shortfall(R15, 0.97 * V15, 50000.5, CFG) == ""       # perigee below EI already


def test_guidance_does_not_retry_a_plan_no_retry_can_make():
    """Too little propellant: `infeasible` at the first update, and no solve after it."""
    g = Guidance(CFG)
    out = g.update(0.0, R15, V15, 51000.0)
    assert out.infeasible and out.phase == Phase.FAULT and not out.valid and "1000 kg on board" in out.reason
    assert not g.will_solve(10_000.0)
    again = g.update(5000.0, R15, V15, 51000.0)
    assert again.infeasible and again.iterations == 0


def test_unreachable_site_is_permanent_and_the_loop_ends_there():
    """A PlanError (an orbit that never comes near the site) is geometry: fly() stops at t = 0
    with the reason in the report and the verdict."""
    t0 = time.monotonic()
    rep = fly(CFG, R_LOW_INC, V_LOW_INC, CFG.vehicle.mass_kg)
    assert "unreachable landing site" in rep["infeasible"] and rep["sim_time_s"] == 0.0
    assert not rep["ok"] and rep["verdict"]["reasons"][0].startswith("stopped: no first plan")
    assert time.monotonic() - t0 < 60


def test_transient_first_plan_failure_keeps_the_back_off(monkeypatch):
    """A failure a later state may not have (here a budget) is retried, not final."""
    import deorbit_guidance.guidance as gmod
    from deorbit_guidance.solution import Plan
    monkeypatch.setattr(gmod, "plan_deorbit",
                        lambda t_s, r, v, m, config: Plan(False, "budget exceeded (wall-clock)", "CBC", "set3", t_s))
    g = Guidance(CFG)
    out = g.update(0.0, R15, V15, CFG.vehicle.mass_kg)
    assert not out.infeasible and out.phase == Phase.FAULT and g.retry_at_s == gmod.FIRST_RETRY_S
    assert g.will_solve(gmod.FIRST_RETRY_S)


def test_dds_sim_with_too_little_propellant_ends_before_starting_the_nodes(capsys):
    """Over DDS (no --in-process) the same check ends the run before any process starts."""
    t0 = time.monotonic()
    rc, out, err = _cli(["sim", "--case", "circular-15", "--mass", "51000", "--run-dir", "/nonexistent/x"], capsys)
    assert rc == 1 and out == "" and err.count("\n") == 1 and "only 1000 kg on board" in err
    assert time.monotonic() - t0 < 60
