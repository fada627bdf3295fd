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


# --- the guidance options, one definition for solve and sim (issue 27) ------------------------
GUIDANCE_ARGS = ["--case", "circular-15", "--vehicle", "shuttle-oms", "--site", "ksc", "--targets", "set5",
                 "--sequence", "BC", "--profile", "thesis", "--opportunity", "earliest",
                 "--guidance-gravity", "j2", "--mode", "optimal", "--method", "convex"]
GUIDANCE_DESTS = ("vehicle", "site", "targets", "sequence", "profile", "opportunity", "guidance_gravity",
                  "mode", "method")


def _actions(command):
    from deorbit_guidance.cli import build_parser
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return {a.dest: a for a in sub.choices[command]._actions}


def test_solve_takes_the_guidance_options_sim_takes():
    from deorbit_guidance.cli import build_parser
    solve, sim = _actions("solve"), _actions("sim")
    for dest in GUIDANCE_DESTS:
        a, b = solve[dest], sim[dest]
        assert (a.option_strings, a.choices, a.default) == (b.option_strings, b.choices, b.default), dest
    p = build_parser()
    got_solve, got_sim = p.parse_args(["solve", *GUIDANCE_ARGS]), p.parse_args(["sim", *GUIDANCE_ARGS])
    assert {d: getattr(got_solve, d) for d in GUIDANCE_DESTS} == {d: getattr(got_sim, d) for d in GUIDANCE_DESTS}


def test_the_guidance_options_reach_the_config():
    from deorbit_guidance.cli import build_parser
    from deorbit_guidance.cli.solve import config_from_args
    cfg = config_from_args(build_parser().parse_args(["solve", *GUIDANCE_ARGS]))
    assert (cfg.gravity, cfg.targets.name, cfg.sequence, cfg.profile.name, cfg.opportunity, cfg.site.name) == \
        ("j2", "set5", "BC", "thesis", "earliest", "ksc")
    cfg = config_from_args(build_parser().parse_args(["solve", "--case", "circular-15", "--site", "28.5,-80.6"]))
    assert (cfg.gravity, cfg.site.name, cfg.site.lat_deg, cfg.site.lon_deg) == ("kepler", "custom", 28.5, -80.6)


@pytest.mark.parametrize("argv,needle", [
    (["--guidance-gravity", "j9"], "--guidance-gravity"),
    (["--site", "nowhere"], "site name (ksc)"),
    (["--site", "1,2,3"], "LAT,LON"),
    (["--site", "95,0"], "lat"),             # "latitude" (solve) or "site.lat_deg must be in" (sim)
    (["--opportunity", "bogus"], "guidance.opportunity"),
    (["--method", "simplex"], "--method"),
    (["--mode", "manual"], "--mode"),
    (["--vehicle", "soyuz"], "--vehicle"),
])
@pytest.mark.parametrize("command", ["solve", "sim"])
def test_a_bad_guidance_option_exits_2_with_one_line(command, argv, needle, capsys):
    """Both commands, in this process: argparse's choices exit 2, values read later are UsageError
    (exit 2); no solve or flight starts."""
    try:
        rc = main([command, "--case", "circular-15", *argv, *(["--in-process"] if command == "sim" else [])])
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("deorbit: error:") and len(err.strip().splitlines()) == 1 and needle in err, err


@pytest.mark.slow                  # a J2-aware solve, ~10 s
def test_guidance_gravity_j2_gives_a_j2_aware_plan(capsys):
    assert main(["solve", "--case", "circular-15", "--guidance-gravity", "j2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # a J2-aware CBC is solved as BC from ignition, its leading coast flown with J2 (outer_loop.j2_sequence)
    assert out["converged"] and out["guidance_gravity"] == "j2" and out["sequence"] == "BC"
    assert out["arcs"][0]["kind"] == "burn" and out["arcs"][0]["start_s"] == pytest.approx(out["manual_coast_s"])
