"""One declaration per parameter (issue 27, item 4): config.PARAMETERS and
nodes.params.NODE_PARAMETERS give the config round trip, config/guidance.yaml and the
parameter tables of docs/interfaces.md; the node's descriptors carry their ranges and choices."""
from __future__ import annotations

import math

import pytest

from deorbit_guidance.config import PARAMETERS, SPECS, ConfigError, GuidanceConfig
from deorbit_guidance.nodes import descriptors as D
from deorbit_guidance.nodes import params as P


def test_the_declarations_are_the_round_trip():
    cfg = GuidanceConfig()
    assert list(cfg.to_params()) == [s.name for s in PARAMETERS]
    assert cfg.to_params() == {s.name: s.default for s in PARAMETERS}
    assert GuidanceConfig.from_params({s.name: s.default for s in PARAMETERS}) == cfg
    for s in PARAMETERS:
        assert s.problem(s.default) is None, s.name
        assert D.type_problem(s, s.default) is None, s.name


def test_every_choice_is_accepted_and_others_refused():
    for s in PARAMETERS:
        for choice in s.choices:
            assert GuidanceConfig.from_params({s.name: choice}).to_params()[s.name] == choice
        if s.choices:
            with pytest.raises(ConfigError, match=s.name.replace(".", r"\.")):
                GuidanceConfig.from_params({s.name: "no-such-choice"})


def test_the_declared_ranges_are_enforced_by_from_params():
    with pytest.raises(ConfigError, match=r"site\.lat_deg must be in \[-90, 90\]"):
        GuidanceConfig.from_params({"site.lat_deg": 95.0})
    with pytest.raises(ConfigError, match="max_apoapsis_altitude_m"):
        GuidanceConfig.from_params({"limits.max_apoapsis_altitude_m": 0.0})
    ranged = [s for s in PARAMETERS if s.low is not None]
    assert {"limits.max_apoapsis_altitude_m", "vehicle.mass_flow_kgps"} <= {s.name for s in ranged}
    for s in ranged:
        assert s.low <= s.default <= s.high and math.isfinite(s.low) and math.isfinite(s.high), s.name


def test_the_choices_the_issue_found_missing_are_declared():
    assert SPECS["guidance.method"].choices == ("indirect", "convex")
    assert SPECS["guidance.cold_fallback"].choices == ("none", "convex")
    assert "not_before" in P.allowed(SPECS["guidance.opportunity"])


def test_committed_doc_tables_and_yaml_are_the_generated_ones():
    """Regenerate with `python -m deorbit_guidance.nodes.params` after changing a declaration."""
    assert P.DOC.read_text(encoding="utf-8") == P.doc_text(P.DOC.read_text(encoding="utf-8"))
    assert P.YAML.read_text(encoding="utf-8") == P.yaml_text()
    tables = P.doc_tables()
    for s in (*PARAMETERS, *P.NODE_PARAMETERS):
        assert f"| `{s.name}` |" in tables, s.name
    assert P.main(["--check"]) == 0


def test_the_yaml_parses_to_the_declared_defaults():
    yaml = pytest.importorskip("yaml")
    root = yaml.safe_load(P.YAML.read_text(encoding="utf-8"))["guidance_node"]["ros__parameters"]

    def flat(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v
    got = dict(flat(root))
    assert got.pop("use_sim_time") is True
    want = {s.name: s.default for s in (*P.NODE_PARAMETERS, *PARAMETERS)}
    assert got == want
    assert all(type(got[k]) is type(v) for k, v in want.items())


def test_a_changed_declaration_makes_the_check_fail(monkeypatch, tmp_path):
    doc, yml = tmp_path / "interfaces.md", tmp_path / "guidance.yaml"
    doc.write_text(f"x\n{P.BEGIN}\nold table\n{P.END}\ny\n")
    yml.write_text("old\n")
    monkeypatch.setattr(P, "DOC", doc)
    monkeypatch.setattr(P, "YAML", yml)
    monkeypatch.setattr(P, "ROOT", tmp_path)
    assert P.main(["--check"]) == 1 and "old table" in doc.read_text()
    assert P.main([]) == 0 and P.main(["--check"]) == 0
    assert doc.read_text().startswith("x\n") and doc.read_text().endswith("\ny\n")


@pytest.mark.ros
def test_descriptors_carry_ranges_choices_and_read_only():
    pytest.importorskip("rcl_interfaces")
    d = D.descriptor(SPECS["guidance.method"])
    assert d.additional_constraints == "one of indirect, convex" and "indirect, convex" in d.description
    d = D.descriptor(SPECS["limits.max_apoapsis_altitude_m"])
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (1.0, 1e9)
    assert "[m]" in d.description
    autostart = next(s for s in P.NODE_PARAMETERS if s.name == "autostart")
    assert D.descriptor(autostart).read_only


@pytest.mark.ros
def test_sim_yaml_holds_declared_sim_parameters_at_their_defaults():
    yaml = pytest.importorskip("yaml")
    from sim_node.node import SIM_PARAMETERS
    root = yaml.safe_load((P.ROOT / "config" / "sim.yaml").read_text(encoding="utf-8"))["sim_node"]["ros__parameters"]
    flat = {}
    for k, v in root.items():
        flat.update({f"{k}.{kk}": vv for kk, vv in v.items()} if isinstance(v, dict) else {k: v})
    specs = {s.name: s for s in SIM_PARAMETERS}
    assert set(flat) <= set(specs), set(flat) - set(specs)
    for name, value in flat.items():
        want = list(specs[name].default) if specs[name].kind is list else specs[name].default
        assert value == want and type(value) is type(want), name
        assert specs[name].problem(value) is None, name
    for s in SIM_PARAMETERS:
        assert s.problem(s.default) is None, s.name


@pytest.mark.ros
def test_the_node_checks_the_declared_types_itself(monkeypatch, tmp_path):
    """Declared with dynamic typing (to tell a given parameter from one not given), the node
    refuses a value of the wrong type itself: at start-up and at run time."""
    import sys
    from pathlib import Path

    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from deorbit_guidance.nodes.guidance_node import GuidanceNode
    sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))
    from domains import domain_id
    from fake_guidance import FakeGuidance

    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id(74))
    try:
        with pytest.raises(ConfigError, match="site.name must be a str"):
            GuidanceNode(guidance_factory=FakeGuidance, context=ctx,
                         parameter_overrides=[Parameter("site.name", value=5)])
        n = GuidanceNode(guidance_factory=FakeGuidance, context=ctx,
                         parameter_overrides=[Parameter("targets.set", value="set5")])
        assert n.config.targets.name == "set5" and n.get_parameter("site.lat_deg").value == 28.615
        desc = n.describe_parameter("guidance.cold_fallback")
        assert desc.additional_constraints == "one of none, convex"
        res = n.set_parameters([Parameter("site.lat_deg", value=35)])[0]
        assert not res.successful and "float" in res.reason
        res = n.set_parameters([Parameter("guidance.method", value=1.0)])[0]
        assert not res.successful and "guidance.method must be a str" in res.reason
        assert n.set_parameters([Parameter("targets.fpa_deg", value=-1.5)])[0].successful
        n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
