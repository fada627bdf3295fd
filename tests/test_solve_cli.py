"""`deorbit solve`: JSON keys, readable output, exit code 2 on bad input."""
import json
import subprocess
import sys

import pytest

from deorbit_guidance.cli import main

KEYS = {"converged", "reason", "sequence", "targets", "manual_coast_s", "arcs", "burn_time_s",
        "propellant_kg", "delta_v_mps", "ei", "iterations", "solve_time_ms"}
EI_KEYS = {"time_s", "altitude_m", "speed_mps", "fpa_deg", "range_angle_rad", "crossrange_km"}


def test_json_output(capsys):
    assert main(["solve", "--case", "circular-15", "--targets", "set3", "--sequence", "CBC", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert KEYS <= set(out) and EI_KEYS <= set(out["ei"])
    assert out["converged"] and out["arcs"][0]["start_s"] == pytest.approx(out["manual_coast_s"])
    assert out["propellant_kg"] == pytest.approx(out["burn_time_s"] * 17.02)


def test_summary_output(capsys):
    # (the thesis profile: with the standard profile's EI constraints circular-3 Set 5 has no usable
    # BC, its final coast is fixed at 371 s by the EI conditions, below the 600 s minimum)
    assert main(["solve", "--case", "circular-3", "--targets", "set5", "--sequence", "BC",
                 "--profile", "thesis"]) == 0
    assert "EI at" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ["solve", "--case", "circular-99"],
    ["solve", "--state", "1,2,3,4,5,nan"],
    ["solve", "--state", "6000e3,0,0,0,7000,0"],            # below EI
    ["solve", "--state", "7000e3,0,0,0,11000,0"],           # escape
    ["solve", "--case", "circular-1", "--mass", "0"],
    ["solve", "--case", "circular-1", "--targets", "set9"],
    ["solve", "--case", "circular-1", "--sequence", "BBB"],
    ["solve", "--case", "circular-1", "--bogus"],
])
def test_bad_input_exits_2_with_one_line(argv):
    proc = subprocess.run([sys.executable, "-m", "deorbit_guidance.cli", *argv], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 2   # argparse may add a usage line
