"""`deorbit report BAG --out DIR`: PNG plots of the expected pixel size and summary.md."""
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from deorbit_guidance.cli import main
from deorbit_guidance.recording.report import FIG_H_PX, FIG_W_PX, PLOTS, lat_lon_deg, thrust_angle_deg

# the bag reader deserializes with rclpy
pytestmark = pytest.mark.ros

BAGS = Path(__file__).resolve().parents[1] / "bags"
REF = BAGS / "circular-15-cbc"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def png_size(path):
    head = Path(path).read_bytes()[:24]
    assert head[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def test_report_files(tmp_path, capsys):
    out = tmp_path / "report"
    rc = main(["report", str(REF), "--out", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0
    for name in PLOTS:
        p = out / name
        assert p.is_file() and p.stat().st_size > 1000, name
        assert png_size(p) == (FIG_W_PX, FIG_H_PX), name
        assert str(p) in printed
    md = (out / "summary.md").read_text()
    assert md.startswith("# Run report: circular-15")
    for text in ("| flight-path angle |", "| inertial speed |", "| crossrange |",
                 "| burn time |", "guidance.sequence", "targets.set", "git_revision",
                 "thrust_angle.png"):
        assert text in md, text


def test_report_bad_bag_exits_2(tmp_path, capsys):
    rc = main(["report", str(tmp_path / "missing"), "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "no such bag" in capsys.readouterr().err


def test_thrust_angle_convention():
    r = np.array([7000e3, 0.0, 0.0])
    v = np.array([0.0, 7500.0, 0.0])         # n = V x (r x V) is +x (radially up)
    assert thrust_angle_deg(r, v, v / 7500.0) == pytest.approx(0.0, abs=1e-12)
    assert thrust_angle_deg(r, v, -v / 7500.0) == pytest.approx(180.0)
    a = math.radians(10.0)
    up = np.array([math.sin(a), math.cos(a), 0.0])          # along V, tilted up
    down_retro = np.array([-math.sin(a), -math.cos(a), 0.0])  # retro, tilted down
    assert thrust_angle_deg(r, v, up) == pytest.approx(10.0)
    assert thrust_angle_deg(r, v, down_retro) == pytest.approx(190.0)
    assert thrust_angle_deg(r, v, np.array([-1.0, 0.0, 0.0])) == pytest.approx(270.0)


def test_ground_track_longitude():
    # on the x axis at t = 0 with theta0 = 0: lon 0; a quarter sidereal rotation later: -90
    assert lat_lon_deg([7e6, 0, 0], 0.0, 0.0) == pytest.approx((0.0, 0.0))
    t = (math.pi / 2) / 7.2921159e-5
    assert lat_lon_deg([7e6, 0, 0], t, 0.0)[1] == pytest.approx(-90.0)
    assert lat_lon_deg([0, 0, 7e6], 0.0, 30.0)[0] == pytest.approx(90.0)
