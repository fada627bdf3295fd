"""examples/third_party_plant.py (written from docs/interfaces.md alone) flies a J2 case against
the guidance node over DDS and reaches EI within 0.02 deg / 2 m/s of the project's own loop.

The reference is the in-process loop (`deorbit_guidance.closed_loop.fly`, J2 plant) of the same
case and parameters. Domain 64; waits on matching and messages only.
"""
import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

from ros_harness import PY, REPO, RosProbe, domain_id, ros_env

EXAMPLE = REPO / "examples" / "third_party_plant.py"
SITE = (28.615, -120.0)


def test_example_imports_nothing_of_the_project():
    tree = ast.parse(EXAMPLE.read_text())
    mods = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
            for a in n.names}
    mods |= {n.module.split(".")[0] for n in ast.walk(tree)
             if isinstance(n, ast.ImportFrom) and n.module}
    assert not mods & {"deorbit_guidance", "sim_node"}, mods
    assert {"numpy", "scipy", "rclpy", "deorbit_msgs"} <= mods


@pytest.mark.slow
@pytest.mark.ros
def test_third_party_plant_flies_j2_case_to_ei(tmp_path):
    from deorbit_guidance.cases import get_case
    from deorbit_guidance.closed_loop import fly
    from deorbit_guidance.config import GuidanceConfig

    params = {"site.name": "custom", "site.lat_deg": SITE[0], "site.lon_deg": SITE[1],
              "targets.set": "set3", "guidance.sequence": "CBC"}
    cfg = GuidanceConfig.from_params(params)
    r, v = get_case("circular-15").state(cfg.profile.mu_m3ps2)
    ref = fly(cfg, r, v, plant_gravity="j2", case_name="circular-15")
    assert ref["reached"]

    gyaml = tmp_path / "guidance.yaml"
    gyaml.write_text("/**:\n  ros__parameters:\n" + "".join(
        f"    {k}: {json.dumps(val)}\n" for k, val in params.items()))
    probe = RosProbe(tmp_path)
    probe.domain = domain_id(64)
    probe.env = ros_env(tmp_path, probe.domain)
    with probe as p:
        g = p.start("guidance_node", [PY, "-m", "deorbit_guidance.nodes.guidance_node",
                                      "--ros-args", "--params-file", str(gyaml)])
        state = ",".join(repr(float(c)) for c in (*r, *v))
        plant = subprocess.run([PY, str(EXAMPLE), "--state", state, "--j2", "--json"],
                               env=p.env, capture_output=True, text=True, timeout=1800)
        assert plant.returncode == 0, plant.stderr[-3000:] + g.text()[-3000:]
        rep = json.loads(plant.stdout)
    print(f"third-party plant vs in-process loop: dfpa {rep['fpa_deg'] - ref['fpa_deg']:+.2e} deg, "
          f"dV {rep['speed_mps'] - ref['speed_mps']:+.2e} m/s, dt {rep['time_s'] - ref['time_s']:+.3f} s, "
          f"dCR {rep['crossrange_km'] - ref['crossrange_km']:+.3e} km")
    assert rep["reached"] and rep["command_timeouts"] == 0
    assert rep["sequence"] == "CBC"
    assert abs(rep["fpa_deg"] - ref["fpa_deg"]) < 0.02, (rep, ref)
    assert abs(rep["speed_mps"] - ref["speed_mps"]) < 2.0, (rep, ref)
    assert abs(rep["crossrange_km"] - ref["crossrange_km"]) < 5.0, (rep, ref)
    assert abs(rep["time_s"] - ref["time_s"]) < 5.0, (rep, ref)
