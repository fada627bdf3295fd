"""`deorbit bench --quick`: the one speed command runs and reports every section (no timing
is asserted: the figures are measurements, docs/bench.md)."""
import json
import math

import pytest

from deorbit_guidance.cli import main


@pytest.mark.slow
def test_bench_quick_json_reports_every_section(capsys, tmp_path):
    out = tmp_path / "bench.md"
    assert main(["bench", "--quick", "--json", "--out", str(out)]) == 0
    fig = json.loads(capsys.readouterr().out)
    assert fig["reference"]["dop853_plan_ms"]["median_ms"] > 0
    for tg in ("set3", "set5"):
        for key in ("first_plan", "cold", "warm"):
            assert math.isfinite(fig["kepler"][tg][key]["median_ms"])
    assert fig["j2"]["warm"]["n"] > 0 and fig["loop"]["kepler_cbc"]["reached"]
    c = fig["convex"]
    assert c["converged"] and c["warm"]["n"] > 0 and "warm_reason" not in c, c
    assert abs(c["propellant_kg"] / c["indirect_propellant_kg"] - 1) < 2e-3
    text = out.read_text()
    assert "x DOP853" in text and "convex (SOCP)" in text


def test_bench_bad_case_exits_2(capsys):
    assert main(["bench", "--case", "circular-99"]) == 2
    assert "unknown case" in capsys.readouterr().err
