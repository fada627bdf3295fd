"""The independent direct method (validation/direct_method.py), seeded with the shooting
solution plus its own default start, finds no plan more than 0.1 % cheaper."""
import pytest

from deorbit_guidance.cases import CASES
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.planning import Solver
from deorbit_guidance.targets import TargetSpec
from validation.direct_method import solve_direct, u_hac_along_orbit


@pytest.mark.parametrize("case,targets,seq,hac_deg", [
    pytest.param("circular-1", "set5", "BC", None, marks=pytest.mark.slow),      # ~15 s
    ("circular-15", "set5", "BC", None),
    pytest.param("circular-22", "set3", "BCB", 227.0, marks=pytest.mark.slow),   # two burns, site
                                                    # downrange on the linear branch; ~10 s
])
def test_direct_method_finds_nothing_cheaper(case, targets, seq, hac_deg):
    cfg = GuidanceConfig(targets=TargetSpec(targets), sequence=seq)
    r, v = CASES[case].state(cfg.profile.mu_m3ps2)
    u = None if hac_deg is None else u_hac_along_orbit(r, v, hac_deg)
    plan = Solver(cfg, seq, u).solve(0.0, r, v, cfg.vehicle.mass_kg)
    assert plan.converged, plan.reason
    burns = [a.duration_s for a in plan.arcs if a.kind == "burn"]
    coasts = [a.duration_s for a in plan.arcs if a.kind == "coast"][:-1] if seq.endswith("C") else \
        [a.duration_s for a in plan.arcs if a.kind == "coast"]
    d = solve_direct(r, v, cfg.vehicle.mass_kg, cfg.vehicle, cfg.profile.mu_m3ps2, seq, targets, u_hac=u,
                     guess={"burn_times_s": burns, "coast_times_s": coasts}, starts=1)
    assert d.success
    assert d.total_burn_s >= plan.burn_time_s * (1 - 1e-3), (d.total_burn_s, plan.burn_time_s)
    # and the shooting solution is within 0.5 % of the direct optimum
    assert plan.burn_time_s <= d.total_burn_s * 1.005
