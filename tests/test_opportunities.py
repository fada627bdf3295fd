"""Opportunities (planning/opportunities.py): the listing, the policies, plans kept on the
chosen pass, and the choice unchanged by small changes of the state (issue 26)."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import ConfigError, GuidanceConfig, parse_opportunity
from deorbit_guidance.planning import plan_deorbit
from deorbit_guidance.planning.opportunities import TIE_RATIO, list_opportunities, ranked
from deorbit_guidance.solution import target_is_ahead
from deorbit_guidance.targets import TargetSpec

CFG = GuidanceConfig(targets=TargetSpec("set3"), sequence="CBC")
R15, V15 = get_case("circular-15").state(CFG.profile.mu_m3ps2)
M = CFG.vehicle.mass_kg


@pytest.fixture(scope="module")
def opps15():
    return list_opportunities(0.0, R15, V15, M, CFG)


def test_the_listing_is_every_pass_in_time_order(opps15):
    assert len(opps15) >= 2 and [o.index for o in opps15] == list(range(len(opps15)))
    times = [o.ei_time_s for o in opps15]
    assert times == sorted(times) and 0.0 < times[0] and times[-1] <= 86400.0
    for o in opps15:
        lo, hi = o.burn_start_window_s
        assert lo <= o.ignition_s <= hi and o.ignition_s < o.ei_time_s
        assert o.usable and o.crossrange_km * 1e3 <= CFG.limits.crossrange_tol_m
        assert CFG.ei_constraints.in_window(o.range_angle_rad)
    assert {o.point for o in opps15} == {0, 1}        # both target points have passes in a day


def test_policies_rank_as_documented(opps15):
    cheapest = ranked(opps15, parse_opportunity("cheapest"))
    least = min(o.propellant_kg for o in opps15)
    ties = [o for o in opps15 if o.propellant_kg <= least * (1 + TIE_RATIO)]
    assert cheapest[0] is min(ties, key=lambda o: o.ei_time_s)
    assert [o.index for o in ranked(opps15, parse_opportunity("earliest"))] == [o.index for o in opps15]
    assert [o.index for o in ranked(opps15, parse_opportunity("index:1"))] == [1]
    later = ranked(opps15, parse_opportunity(f"not_before:{opps15[0].ignition_s + 1:.0f}"))
    assert later and all(o.ignition_s > opps15[0].ignition_s for o in later)


def test_the_listing_carries_a_seed_that_stays_out_of_the_data(opps15):
    """Each opportunity's seed is its template moved to that revolution: a converged BC plan
    whose burn starts at the listed ignition (ignoring the window shift); as_dict and a kept
    commitment (without_seed) carry none."""
    from deorbit_guidance.planning.opportunities import Opportunity
    for o in opps15:
        assert o.seed is not None and o.seed.converged and o.seed.sequence == "BC"
        assert o.final_coast_s >= CFG.ei_constraints.min_final_coast_s and not o.final_coast_short
        d = o.as_dict()
        assert "seed" not in d and d["final_coast_s"] == o.final_coast_s
        back = Opportunity.from_dict(json.loads(json.dumps(d)))
        assert back == o and back.seed is None and o.without_seed().seed is None


@pytest.mark.slow
def test_a_seeded_search_finds_the_plan_the_cold_search_finds_for_fewer_residuals():
    """Off a circle the template seeds the search's first plan (search.seeded_first_plan)
    and the search stops at its branch's ends: the same plan as the search started by cold
    solves (search.first_plan) over the whole revolution, for fewer shooting residuals."""
    from deorbit_guidance.shooting import ShootingProblem
    cfg = GuidanceConfig(targets=TargetSpec("set3"), sequence="BC")
    r, v = get_case("elliptic-11").state(cfg.profile.mu_m3ps2)
    opp = ranked(list_opportunities(0.0, r, v, M, cfg), cfg.opportunity_policy)[0]
    calls = [0]
    residual = ShootingProblem.residual

    def counted(self, *a, **k):
        calls[0] += 1
        return residual(self, *a, **k)
    out = {}
    try:
        ShootingProblem.residual = counted
        for name, o in (("seeded", opp), ("cold", opp.without_seed())):
            calls[0] = 0
            out[name] = (plan_deorbit(0.0, r, v, M, cfg, opportunity=o), calls[0])
    finally:
        ShootingProblem.residual = residual
    (seeded, n_seeded), (cold, n_cold) = out["seeded"], out["cold"]
    assert seeded.usable and cold.usable
    assert seeded.burn_time_s == pytest.approx(cold.burn_time_s, rel=1e-4)
    assert abs(seeded.t0_s + seeded.ei.time_s - (cold.t0_s + cold.ei.time_s)) < 60.0
    assert n_seeded < n_cold, (n_seeded, n_cold)


@pytest.mark.parametrize("text", ["soon", "index:-1", "index:x", "not_before:nan", "cheapest:1", ""])
def test_a_bad_policy_is_refused_with_the_choices(text):
    with pytest.raises(ConfigError, match="cheapest, earliest, index:N"):
        GuidanceConfig(opportunity=text)


def test_the_profiles_default_policies():
    assert GuidanceConfig().opportunity == "cheapest"
    assert GuidanceConfig.from_params({"profile.name": "thesis"}).opportunity == "thesis"
    assert GuidanceConfig.from_params({"guidance.opportunity": "index:2"}).opportunity == "index:2"


def test_a_plan_for_a_given_opportunity_reaches_ei_in_that_pass(opps15):
    """index:1 is a pass ~15 h after #0: the plan's EI is there, usable, the target ahead."""
    opp = opps15[1]
    plan = plan_deorbit(0.0, R15, V15, M, CFG, opportunity=opp)
    assert plan.usable and plan.opportunity is opp
    assert abs(plan.t0_s + plan.ei.time_s - opp.ei_time_s) < 300.0
    assert abs(plan.burn_time_s - opp.burn_time_s) < 0.05 * opp.burn_time_s
    assert plan.usability.target_ahead


def test_ahead_and_behind_are_told_apart():
    """Θ_EI is unsigned, so an EI past the target point has a range in the window too: the
    usability check asks target_is_ahead (a point 90° ahead along the flight, or behind)."""
    r, v = R15 / np.linalg.norm(R15), V15
    u_ahead = np.cross(np.cross(r, v), r)         # 90° ahead along the flight
    assert target_is_ahead(r, v, u_ahead / np.linalg.norm(u_ahead))
    assert not target_is_ahead(r, v, -u_ahead / np.linalg.norm(u_ahead))


def test_deorbit_opportunities_lists_and_marks_the_choice(tmp_path):
    out = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "opportunities", "--case", "circular-15",
                          "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["policy"] == "cheapest" and d["chosen"] == d["order"][0] == 0
    assert len(d["opportunities"]) >= 2 and all(math.isfinite(o["ei_time_s"]) for o in d["opportunities"])
    bad = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "opportunities", "--case", "circular-15",
                          "--horizon-h", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--horizon-h" in bad.stderr


# --- closed loop and determinism (slow: CI) ----------------------------------------------------
J2CFG = GuidanceConfig(targets=TargetSpec("set3"), sequence="CBC", gravity="j2")


@pytest.fixture(scope="module")
def nominal_j2_flight():
    from deorbit_guidance.closed_loop import fly
    return fly(J2CFG, R15, V15, M, plant_gravity="j2", case_name="circular-15")


@pytest.mark.slow
@pytest.mark.parametrize("change", ["along 50 m", "radial 0.05 m/s"])
def test_a_small_change_of_the_state_keeps_the_opportunity(nominal_j2_flight, change):
    """Issue 26: tens of metres of navigation error moved the deorbit to another pass (153 of
    1,000 Monte Carlo runs). In a J2 plant with J2-aware guidance the flight keeps its
    opportunity and its propellant (within 0.5 %), and flies what it planned (within 1 %)."""
    from deorbit_guidance.closed_loop import fly
    r, v = R15.copy(), V15.copy()
    if change.startswith("along"):
        r = r + 50.0 * v / np.linalg.norm(v)
    else:
        v = v + 0.05 * r / np.linalg.norm(r)
    nom = nominal_j2_flight
    rep = fly(J2CFG, r, v, M, plant_gravity="j2", case_name="circular-15")
    assert nom["ok"] and rep["ok"] and rep["usable"] and rep["retargets"] == 0
    assert rep["opportunity"]["index"] == nom["opportunity"]["index"]
    assert abs(rep["time_s"] - nom["time_s"]) < 60.0
    assert abs(rep["propellant_kg"] - nom["propellant_kg"]) <= 0.005 * nom["propellant_kg"]
    for flight in (nom, rep):
        assert abs(flight["propellant_kg"] - flight["planned_propellant_kg"]) <= 0.01 * flight["planned_propellant_kg"]


def _plan_json(extra_env=None):
    out = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", "solve", "--case", "circular-15",
                          "--sequence", "auto", "--json"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr

    def strip(o):
        if isinstance(o, dict):
            return {k: strip(x) for k, x in o.items() if k != "solve_time_ms"}
        return [strip(x) for x in o] if isinstance(o, list) else o
    return strip(json.loads(out.stdout))


@pytest.mark.slow
def test_the_plan_does_not_depend_on_the_machines_load():
    """Iteration counts decide, the wall clock is only a watchdog (budget.py): `deorbit solve
    --sequence auto` gives the same plan idle and beside two CPU-bound processes."""
    idle = _plan_json()
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        loaded = _plan_json()
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    assert loaded == idle


@pytest.mark.slow
def test_the_convex_method_plans_the_same_opportunity(opps15):
    """Both methods fly the pass the policy picks: the convex plan's ignition within 60 s of
    the indirect plan's (issue 31 measured a 76,718 s coast against 25,520 s)."""
    from deorbit_guidance.convex import ConvexGuidance
    g = ConvexGuidance(GuidanceConfig(targets=TargetSpec("set3"), sequence="CBC", method="convex"))
    g.update(0.0, R15, V15, M)
    indirect = plan_deorbit(0.0, R15, V15, M, CFG)
    assert g.first_plan is not None and g.first_plan.converged and g.committed.index == indirect.opportunity.index
    ign = indirect.t0_s + next(a.start_s for a in indirect.arcs if a.kind == "burn")
    assert abs(g.first_plan.t0_s + g.first_plan.ignition_s - ign) < 60.0
