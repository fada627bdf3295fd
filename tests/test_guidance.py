"""Closed-loop guidance with the ROS-free plant: EI on the targeting functions."""
import numpy as np
import pytest

from deorbit_guidance.cases import CASES
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.ei import achieved_ei
from deorbit_guidance.guidance import Guidance
from deorbit_guidance.interfaces import Phase
from deorbit_guidance.targets import TargetSpec
from sim_node.plant import Plant


def _fly(case, targets, seq="CBC"):
    cfg = GuidanceConfig(targets=TargetSpec(targets), sequence=seq)
    r, v = CASES[case].state(cfg.profile.mu_m3ps2)
    g = Guidance(cfg)
    plant = Plant(r, v, mass_kg=cfg.vehicle.mass_kg, mu_m3ps2=cfg.profile.mu_m3ps2)
    phases, iters, solving = [], [], 0
    while True:
        st = plant.state
        held, will_solve = g.plan, g.will_solve(st.t_s)
        out = g.update(st.t_s, st.r_m, st.v_mps, st.mass_kg)
        if not will_solve:        # a node answers these on its executor thread: no solve ran
            assert g.plan is held and out.iterations == 0, st.t_s
        solving += will_solve
        phases.append(out.phase)
        if out.phase in (Phase.BURN, Phase.COAST):
            iters.append(out.iterations)
        assert out.valid, out.reason
        step = plant.advance(1.0, out.engine_on, out.direction_eci, out.switch_after_s)
        if step.ei_reached:
            break
    e = plant.ei_state
    assert 0 < solving < len(phases) / 10      # the first plan and the re-solves in the burn
    return cfg, g, plant, achieved_ei(e.r_m, e.v_mps, e.t_s, cfg.site, cfg.profile, g.target_point), phases, iters


def test_closed_loop_set3_reaches_the_targeting_functions():
    cfg, g, plant, rep, phases, iters = _fly("circular-12", "set3")
    gam, vel = cfg.targets.ideal(rep["range_angle_rad"])
    assert abs(rep["altitude_m"] - 120e3) < 1e-3
    assert abs(rep["fpa_deg"] - gam) < 0.01
    assert abs(rep["speed_mps"] - vel) < 1.0
    assert abs(plant.total_burn_time_s - g.first_plan.burn_time_s) < 0.02 * g.first_plan.burn_time_s
    assert Phase.MANUAL_COAST in phases and Phase.BURN in phases and phases[-1] == Phase.FINAL_COAST
    assert max(iters[:-2]) <= 4     # warm re-solves: a few Newton steps
    # the last seconds of the last burn: with Θ_EI held at the window bound (k = 4) pitch and
    # duration steer four conditions; Newton needs more steps there (at most the quick 8), and
    # where the held solve fails the free fallback adds its own (AMD EPYC: in the last second
    # the held solve fails after its 8 and the free one converges in 2)
    assert max(iters) <= 2 * 8


def test_bad_state_gives_fault_and_guidance_keeps_working():
    cfg = GuidanceConfig(targets=TargetSpec("set5"))
    g = Guidance(cfg)
    r, v = CASES["circular-5"].state(cfg.profile.mu_m3ps2)
    out = g.update(0.0, r * np.nan, v, 9e4)
    assert out.phase == Phase.FAULT and "non-finite" in out.reason and not out.valid
    out = g.update(0.0, r, v, cfg.vehicle.mass_kg)
    assert out.valid and out.converged


def test_engine_stays_off_during_the_manual_coast_of_a_burn_first_plan():
    """BC/BCB/BCBC plans begin with a burn after the manual coast: no thrust before it."""
    cfg = GuidanceConfig(targets=TargetSpec("set5"), sequence="BC")
    r, v = CASES["circular-5"].state(cfg.profile.mu_m3ps2)
    g = Guidance(cfg)
    plant = Plant(r, v, mass_kg=cfg.vehicle.mass_kg, mu_m3ps2=cfg.profile.mu_m3ps2)
    out = g.update(0.0, r, v, cfg.vehicle.mass_kg)
    start = g.manual_end_s
    assert start > 2.0 and out.phase == Phase.MANUAL_COAST and not out.engine_on
    ignition = None
    while ignition is None:
        st = plant.state
        out = g.update(st.t_s, st.r_m, st.v_mps, st.mass_kg)
        if out.engine_on:
            ignition = st.t_s                                       # burn starts at the cycle
        elif out.switch_after_s >= 0:
            ignition = st.t_s + out.switch_after_s                  # ...or inside it
        else:
            assert out.phase == Phase.MANUAL_COAST and st.t_s < start
        plant.advance(1.0, out.engine_on, out.direction_eci, out.switch_after_s)
    assert abs(ignition - start) < 1e-6


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="known regression, stop 25: with the thesis rule's pass and J2-aware "
                   "guidance (no longer the standard profile's default) circular-24's first J2 plan, now solved "
                   "from ignition, reaches EI at 1.007 rad past the target point; the default policy flies it "
                   "usable (docs/validation_closed_loop.md)")
def test_a_free_resolve_that_leaves_the_ei_window_is_held_at_its_bound():
    """circular-24, Set 3, J2-aware CBC on a J2-J4 plant (docs/validation_closed_loop.md): the
    first plan is free with Θ_EI just inside the window (1.1002 rad); unheld, the re-solve at
    ignition fell onto the shallow clamp (0.073 rad) and the flight reached EI at 0.022 rad."""
    from deorbit_guidance.closed_loop import fly
    cfg = GuidanceConfig.from_params({"targets.set": "set3", "guidance.sequence": "CBC", "guidance.gravity": "j2",
                                      "profile.name": "standard", "guidance.opportunity": "thesis"})   # its pass
    r, v = CASES["circular-24"].state(cfg.profile.mu_m3ps2)
    g = Guidance(cfg)
    held = []

    def progress(t, out):
        if out is not None and out.reason.startswith("Θ_EI held at"):
            held.append(t)

    rep = fly(cfg, r, v, cfg.vehicle.mass_kg, "j2j3j4", guidance=g, progress=progress, case_name="circular-24")
    assert g.first_plan.solved.range_pin_rad is None and cfg.ei_constraints.in_window(g.first_plan.ei.range_angle_rad)
    assert len(held) == 1 and g.plan.solved.range_pin_rad is not None
    assert rep["reached"] and rep["usable"], rep.get("usable_reasons")
    assert abs(rep["range_angle_rad"] - 1.101) < 1e-3
