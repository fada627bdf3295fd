"""examples/third_party_plant.py (written from docs/interfaces.md alone) flies a J2 case against
the J2-aware guidance node over DDS and reaches a usable EI on the Set 3 targets.

The check is the physics, not the project's own report or loop: the test takes the plant's own
final state (position and velocity at the EI radius, the time of its last engine cutoff) and the
target point the guidance published (GuidanceTarget, checked to lie on the site's latitude
circle), computes the EI geometry itself (flight-path angle, speed, range angle, crossrange) and
compares it with the Set 3 targeting functions γ*(Θ), V*(Θ) at the achieved range angle
(`targets.TargetSpec.ideal`, used only as the formula), and with the usable-EI constraints
(docs/usable_ei.md). Cheap: the flight starts 1,700 s into circular-15 (its J2 coast integrated
here with the plant's own gravity, the Earth's angle advanced to match), ~320 s before ignition.
Waits on matching and messages only.
"""
import ast
import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

from ros_harness import PY, REPO, RosProbe, domain_id, ros_env

EXAMPLE = REPO / "examples" / "third_party_plant.py"
SITE = (28.615, -120.0)
START_S = 1700.0           # circular-15 to this site ignites ~2,020 s into the case


def test_example_imports_nothing_of_the_project():
    tree = ast.parse(EXAMPLE.read_text())
    mods = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
            for a in n.names}
    mods |= {n.module.split(".")[0] for n in ast.walk(tree)
             if isinstance(n, ast.ImportFrom) and n.module}
    assert not mods & {"deorbit_guidance", "sim_node"}, mods
    assert {"numpy", "scipy", "rclpy", "deorbit_msgs"} <= mods


def _example_module():
    spec = importlib.util.spec_from_file_location("third_party_plant", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _angle(a, b):
    return math.atan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b)))


@pytest.mark.slow
@pytest.mark.ros
def test_third_party_plant_flies_j2_case_to_a_usable_ei_on_the_set3_targets(tmp_path):
    from deorbit_msgs.msg import GuidanceTarget
    from scipy.integrate import solve_ivp

    from deorbit_guidance.cases import get_case
    from deorbit_guidance.config import GuidanceConfig
    from deorbit_guidance.interfaces import TARGET_QOS, TARGET_TOPIC, qualified
    from deorbit_guidance.nodes.qos import qos_profile
    from deorbit_guidance.targets import TargetSpec

    ex = _example_module()
    base = {"site.name": "custom", "site.lat_deg": SITE[0], "site.lon_deg": SITE[1],
            "targets.set": "set3", "guidance.sequence": "CBC", "guidance.gravity": "j2"}
    cfg0 = GuidanceConfig.from_params(base)
    r0, v0 = get_case("circular-15").state(cfg0.profile.mu_m3ps2)
    # the case's first START_S seconds, coasted with the plant's own J2 gravity
    sol = solve_ivp(lambda t, x: np.r_[x[3:], ex.gravity(x[:3], True)], (0.0, START_S),
                    np.r_[r0, v0], method="DOP853", rtol=1e-12, atol=1e-6)
    x0 = sol.y[:, -1]
    earth_deg = (cfg0.profile.earth_angle_deg
                 + math.degrees(cfg0.profile.omega_earth_radps * START_S)) % 360.0
    params = dict(base, **{"profile.earth_angle_deg": earth_deg})
    cfg = GuidanceConfig.from_params(params)

    gyaml = tmp_path / "guidance.yaml"
    gyaml.write_text("/**:\n  ros__parameters:\n" + "".join(
        f"    {k}: {json.dumps(val)}\n" for k, val in params.items()))
    probe = RosProbe(tmp_path)
    probe.domain = domain_id(64)
    probe.env = ros_env(tmp_path, probe.domain)
    with probe as p:
        targets = []
        p.node.create_subscription(GuidanceTarget, qualified(TARGET_TOPIC), targets.append,
                                   qos_profile(TARGET_QOS))
        g = p.start("guidance_node", [PY, "-m", "deorbit_guidance.nodes.guidance_node",
                                      "--ros-args", "--params-file", str(gyaml)])
        state = ",".join(repr(float(c)) for c in x0)
        plant = subprocess.Popen([PY, str(EXAMPLE), "--state", state, "--j2", "--json"],
                                 env=p.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True)
        out, err = plant.communicate(timeout=900)
        assert plant.returncode == 0, err[-3000:] + g.text()[-3000:]
        p.wait(lambda: targets, 20, "the latched GuidanceTarget")
    rep = json.loads(out)
    tgt = targets[-1]
    # a J2-aware CBC flies as BC: its leading coast is part of the J2 manual coast
    assert rep["reached"] and rep["command_timeouts"] == 0 and rep["sequence"] in ("CBC", "BC"), rep

    # --- the EI, from the plant's own final state -----------------------------------------------
    r, v = np.array(rep["position_m"]), np.array(rep["velocity_mps"])
    rn, vn = float(np.linalg.norm(r)), float(np.linalg.norm(v))
    assert abs(rn - (tgt.r_ref_m + tgt.ei_altitude_m)) < 1.0, rn     # at the EI radius
    fpa_deg = math.degrees(math.asin(float(r @ v) / (rn * vn)))
    # the target point: a unit vector on the site's latitude circle (the 1_HAC of the interface)
    tp = np.array([tgt.target_unit_eci.x, tgt.target_unit_eci.y, tgt.target_unit_eci.z])
    assert abs(np.linalg.norm(tp) - 1.0) < 1e-9
    assert abs(tp[2] - math.sin(math.radians(SITE[0]))) < 1e-9, tp
    assert abs(tgt.earth_angle_deg - earth_deg) < 1e-9
    theta = _angle(r, tp)
    h = np.cross(r, v)
    ahead = float(np.cross(r, tp) @ h) > 0.0          # the target lies ahead along the flight
    t_ei = float(rep["time_s"])
    lam = math.radians(SITE[1] + earth_deg) + cfg.profile.omega_earth_radps * t_ei
    phi = math.radians(SITE[0])
    site = np.array([math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)])
    crossrange_km = abs(math.asin(float(site @ h) / float(np.linalg.norm(h)))) * tgt.r_ref_m / 1e3
    final_coast_s = t_ei - float(rep["last_cutoff_s"])

    # --- against the Set 3 targeting functions at the achieved range angle ----------------------
    fpa_star, v_star = TargetSpec("set3").ideal(theta)
    print(f"third-party J2 plant, J2-aware guidance: EI t {t_ei:.1f} s, Θ {theta:.4f} rad, "
          f"dfpa {fpa_deg - fpa_star:+.4f} deg, dV {vn - v_star:+.3f} m/s, CR {crossrange_km:.1f} km, "
          f"final coast {final_coast_s:.0f} s, burn {rep['burn_time_s']:.1f} s")
    assert abs(fpa_deg - fpa_star) <= 0.02, (fpa_deg, fpa_star, theta)
    assert abs(vn - v_star) <= 2.0, (vn, v_star, theta)

    # --- usable (docs/usable_ei.md): range window, engine off long enough, crossrange -----------
    c = cfg.ei_constraints
    assert c.ei_range_min_rad - 1e-3 <= theta <= c.ei_range_max_rad + 1e-3 and ahead, theta
    assert final_coast_s >= c.min_final_coast_s, final_coast_s
    assert crossrange_km * 1e3 <= cfg.limits.crossrange_tol_m, crossrange_km
    assert rep["burn_time_s"] > 60.0           # a burn was flown (not a coast into EI)
