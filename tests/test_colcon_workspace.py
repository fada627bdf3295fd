"""A ROS 2 workspace builds and runs the repo (README "In a ROS 2 workspace", issue 30).

One workspace in a temp folder, src/deorbit holding this checkout's files (tracked and new), built
with the README's `colcon build` (plain install, no cmake arguments) by this venv's colcon. Then,
in `bash -c 'source install/setup.bash && ...'` from outside the source tree: deorbit_msgs
imports from the workspace, guidance_node (on PATH) reaches active, `deorbit solve --case
circular-1` plans, the share files (dispersions, bags, launch) come from install/.../share, and
`colcon test` runs the architecture and share tests. About 60-90 s: slow, so CI runs it, the quick set not.
"""
import json
import os
import queue
import re
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.ros]

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
BASE_PATHS = "--base-paths src src/deorbit/msg_defs"      # as in the README


def _copy_checkout(dest: Path):
    """The checkout's files (tracked and untracked-not-ignored) copied to dest, as a clone has them."""
    names = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others",
                            "--exclude-standard"], capture_output=True, check=True).stdout
    for rel in filter(None, names.decode().split("\0")):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


def _env(ws: Path) -> dict:
    """A fresh shell's environment with the venv active (no sourced ROS or colcon); DDS on this
    host, in its own domain; ROS logs and colcon's home in the workspace."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("AMENT_", "COLCON_", "CMAKE_", "ROS_")) and k != "PYTHONPATH"}
    env.update(VIRTUAL_ENV=str(VENV_BIN.parent), PATH=f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}",
               ROS_DOMAIN_ID=str(1 + os.getpid() % 100), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(ws / "ros_log"), PYTHONUNBUFFERED="1",
               COLCON_HOME=str(ws / "colcon_home"))     # no user defaults.yaml or mixins
    return env


def _sourced(ws: Path, cmd: str, cwd: Path, **kw):
    """Popen of `cmd` in bash after sourcing the workspace."""
    script = f"source {shlex.quote(str(ws / 'install' / 'setup.bash'))} && {cmd}"
    return subprocess.Popen(["bash", "-c", script], cwd=cwd, env=_env(ws), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True, **kw)


def _run(ws, cmd, cwd, timeout):
    p = _sourced(ws, cmd, cwd)
    try:
        out, _ = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return p.returncode, out


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """The built workspace; `deorbit solve` starts right after the build, in the background."""
    ws = tmp_path_factory.mktemp("colcon_ws")
    _copy_checkout(ws / "src" / "deorbit")
    (ws / "elsewhere").mkdir()
    t0 = time.monotonic()
    build = subprocess.run(["bash", "-c", f"colcon build {BASE_PATHS}"], cwd=ws, env=_env(ws),
                           capture_output=True, text=True, timeout=600)
    ws_build = {"rc": build.returncode, "out": build.stdout + build.stderr, "s": time.monotonic() - t0}
    assert build.returncode == 0, ws_build["out"][-4000:]
    solve = _sourced(ws, "command -v deorbit && exec deorbit solve --case circular-1", ws / "elsewhere")
    yield {"path": ws, "build": ws_build, "solve": solve}
    if solve.poll() is None:
        os.killpg(solve.pid, signal.SIGKILL)
        solve.wait()


def test_colcon_builds_messages_then_guidance(ws):
    out = ws["build"]["out"]
    assert "Summary: 2 packages finished" in out, out[-2000:]
    assert out.index("Starting >>> deorbit_msgs") < out.index("Starting >>> deorbit_guidance"), out
    install = ws["path"] / "install"
    assert (install / "deorbit_msgs" / "share" / "deorbit_msgs" / "msg" / "VehicleState.msg").is_file()
    # a plain install: the package is copied, not linked back to the source
    pkg = install / "deorbit_guidance" / "lib" / "python3.{}".format(sys.version_info[1])
    assert not (pkg / "site-packages" / "deorbit_guidance").is_symlink()


def test_sourced_workspace_provides_messages_and_share_files(ws):
    path = ws["path"]
    probe = ("import json, deorbit_msgs.msg as m, deorbit_guidance as g, deorbit_guidance.share as s; "
             "from deorbit_msgs.msg import VehicleState; from rclpy.serialization import serialize_message; "
             "from sim_node.dispersions import default_spec_path, load_spec; "
             "from deorbit_guidance.recording.golden import default_bags_dir; "
             "serialize_message(VehicleState()); spec = default_spec_path(); load_spec(spec); "
             "print(json.dumps({'msgs': m.__file__, 'pkg': g.__file__, 'spec': str(spec), "
             "'bags': str(default_bags_dir()), 'launch': str(s.share_path('launch', 'deorbit_sim.launch.py'))}))")
    rc, out = _run(path, f"exec python -c {shlex.quote(probe)}", path / "elsewhere", 60)
    assert rc == 0, out
    got = json.loads(out.strip().splitlines()[-1])
    install = path / "install"
    assert Path(got["msgs"]).is_relative_to(install / "deorbit_msgs"), got
    assert Path(got["pkg"]).is_relative_to(install / "deorbit_guidance"), got
    share = install / "deorbit_guidance" / "share" / "deorbit_guidance"
    assert Path(got["spec"]) == share / "config" / "dispersions.yaml", got
    assert Path(got["bags"]) == share / "bags" and (share / "bags" / "circular-1-cbc").is_dir(), got
    assert Path(got["launch"]).is_file() and Path(got["launch"]).is_relative_to(share), got


def test_guidance_node_from_the_workspace_reaches_active(ws):
    path = ws["path"]
    node = _sourced(path, "command -v guidance_node && exec guidance_node", path / "elsewhere")
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in node.stdout], daemon=True).start()
    seen, deadline = [], time.monotonic() + 60
    try:
        while time.monotonic() < deadline and not any("active: answering states" in x for x in seen):
            try:
                seen.append(lines.get(timeout=max(0.1, deadline - time.monotonic())))
            except queue.Empty:
                break
        assert any("active: answering states" in x for x in seen), "".join(seen)
        assert seen[0].strip() == str(path / "install" / "deorbit_guidance" / "lib" / "deorbit_guidance"
                                      / "guidance_node"), "".join(seen)
        os.killpg(node.pid, signal.SIGINT)
        assert node.wait(timeout=20) == 0, "".join(seen)
    finally:
        if node.poll() is None:
            os.killpg(node.pid, signal.SIGKILL)
            node.wait()


def test_colcon_test_runs_the_architecture_and_share_tests(ws):
    """The README's `colcon test`, on two files (collecting the whole suite costs ~10 s more)."""
    path = ws["path"]
    rc, out = _run(path, f"colcon test {BASE_PATHS} --packages-select deorbit_guidance --pytest-args "
                         "-m 'not slow' tests/test_architecture.py tests/test_share.py "
                         "&& colcon test-result --all", path, 300)
    assert rc == 0, out[-4000:]
    summary = re.search(r"Summary: (\d+) tests, 0 errors, 0 failures", out)
    assert summary and int(summary.group(1)) > 100, out[-2000:]      # the tests did run


def test_deorbit_solve_from_outside_the_source_tree(ws):
    """Last: the solve started with the fixture ran while the tests above did."""
    solve = ws["solve"]
    out, _ = solve.communicate(timeout=240)
    assert solve.returncode == 0, out
    assert out.splitlines()[0] == str(ws["path"] / "install" / "deorbit_guidance" / "lib"
                                      / "deorbit_guidance" / "deorbit"), out
    assert "usable EI: yes" in out, out
