"""The planned Path (nodes.adapters.plan_path) is predicted with the guidance's own models and
draws the same trajectory as the plant used to (sim_node.plant.Plant flown step by step with
the plan's direction at each step's middle, the old way): same times, positions within metres."""
from __future__ import annotations

import numpy as np
import pytest

from deorbit_guidance.cases import get_case
from deorbit_guidance.config import GuidanceConfig
from deorbit_guidance.planning import plan_deorbit

pytestmark = pytest.mark.ros        # adapters builds nav_msgs/Path

ad = pytest.importorskip("deorbit_guidance.nodes.adapters")


def _old_points(plan, t_s, r_m, v_mps, mass_kg, config, max_time_s=86400.0):
    """The Path's points as the guidance node drew them before (through the plant)."""
    from sim_node.plant import Plant
    plant = Plant(r_m, v_mps, t_s=t_s, mass_kg=mass_kg, vehicle=config.vehicle,
                  gravity_model="kepler", mu_m3ps2=config.profile.mu_m3ps2)
    dt0 = t_s - plan.t0_s
    edges = sorted({a.start_s - dt0 for a in plan.arcs} | {a.start_s + a.duration_s - dt0 for a in plan.arcs})

    def burning(rel):
        return any(a.kind == "burn" and a.start_s - dt0 <= rel < a.start_s + a.duration_s - dt0 for a in plan.arcs)
    out = [(plant.t_s, plant.r_m.copy())]
    while not plant.done and plant.t_s - t_s < max_time_s:
        rel = plant.t_s - t_s
        nxt = min([e for e in edges if e > rel + 1e-9] + [rel + ad.PATH_STEP_S])
        dt = min(ad.PATH_STEP_S, nxt - rel)
        on = burning(rel + 0.5 * dt)
        d = plan.direction_at(dt0 + rel + 0.5 * dt) if on else None
        on = on and d is not None
        plant.advance(dt, on, None if d is None else tuple(float(c) for c in d))
        out.append((plant.t_s, plant.r_m.copy()))
    return out


@pytest.fixture(scope="module")
def planned():
    cfg = GuidanceConfig()
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    plan = plan_deorbit(0.0, r, v, cfg.vehicle.mass_kg, cfg)
    assert plan.converged, plan.reason
    return cfg, plan, r, v


@pytest.mark.parametrize("coasted", [0.0, 0.5])
def test_the_path_matches_the_plant_drawn_one(planned, coasted):
    cfg, plan, r0, v0 = planned
    m0 = cfg.vehicle.mass_kg
    assert plan.arcs[0].kind == "coast"
    t_s = coasted * plan.arcs[0].duration_s     # a later state: part of the coast before the burn flown
    if t_s:
        from deorbit_guidance.kepler import coast_si
        r0, v0 = coast_si(r0, v0, t_s, cfg.profile.mu_m3ps2)
    new = ad.predicted_points(plan, t_s, r0, v0, m0, cfg)
    old = _old_points(plan, t_s, r0, v0, m0, cfg)
    assert len(new) == len(old) > 10
    t_new, t_old = np.array([p[0] for p in new]), np.array([p[0] for p in old])
    assert np.max(np.abs(t_new[:-1] - t_old[:-1])) < 1e-9       # the same steps
    assert abs(t_new[-1] - t_old[-1]) < 0.01                      # EI found at the same time
    err = max(float(np.linalg.norm(a[1] - b[1])) for a, b in zip(new, old, strict=True))
    assert err < 5.0, f"Path {err:.3f} m from the plant-drawn one"
    path = ad.plan_path(plan, t_s, r0, v0, m0, cfg)
    assert len(path.poses) == len(new)
    last = path.poses[-1].pose.position
    assert np.allclose([last.x, last.y, last.z], new[-1][1])
    # it ends at the EI radius, within metres of the plan's EI
    assert abs(np.linalg.norm(new[-1][1]) - (cfg.profile.r_ref_m + cfg.targets.ei_altitude_m)) < 1e-3
    assert abs(new[-1][0] - (plan.t0_s + plan.ei["time_s"])) < 5.0


def test_the_path_needs_no_plant():
    """adapters imports nothing from sim_node (test_architecture checks every import; this the source)."""
    src = open(ad.__file__, encoding="utf-8").read()
    assert "sim_node" not in src
