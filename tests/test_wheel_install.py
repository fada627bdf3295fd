"""The package as a user gets it (issue 27): every third-party module the code imports is declared
where pip (setup.py install_requires) and rosdep (package.xml) read it, the CLI imports no ROS, and
a wheel built from the repo, installed into a fresh venv with requirements.txt's pins, runs
`deorbit solve`, `deorbit solve --method convex`, `deorbit montecarlo --runs 2` and
`deorbit validate` from a directory outside the repo with no ROS installed."""
import ast
import json
import os
import re
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("deorbit_guidance", "sim_node")
# the ROS side: from the ROS install (package.xml exec_depend of the same name), never from pip
ROS_MODULE = re.compile(r"^(rclpy|rcl_\w+|ament_index_python|\w+_msgs)$")
# imported under `except ImportError` for an optional measurement only (cli/bench.py: a
# reference Kepler step when the library happens to be installed)
OPTIONAL = {"hapsira"}
# import name -> distribution name (PyPI), where they differ
DIST_OF = {"yaml": "pyyaml", "mcap_ros2": "mcap-ros2-support"}
# distribution -> rosdep key, where it is not python3-<distribution>
ROSDEP_OF = {"pyyaml": "python3-yaml"}
# what the clean venv must not have: the commands below run without them
ROS_PROBE = ("rclpy", "deorbit_msgs", "rcl_interfaces")


def third_party_imports():
    """{top-level module: [files importing it]} over the two packages, stdlib and own excluded."""
    out: dict = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for top in {n.split(".")[0] for n in names}:
                    if top not in sys.stdlib_module_names and top not in PACKAGES:
                        out.setdefault(top, []).append(str(f.relative_to(ROOT)))
    return out


def install_requires():
    """The names in setup.py's install_requires (a literal list: read, not executed)."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            return {re.split(r"[<>=!~\[; ]", ast.literal_eval(e))[0].lower() for e in node.value.elts}
    raise AssertionError("setup.py has no install_requires")


def exec_depends():
    return {e.text.strip() for e in ET.parse(ROOT / "package.xml").getroot().iter("exec_depend")}


def test_every_imported_module_is_declared_for_pip_and_rosdep():
    imports, pip_names, ros_deps = third_party_imports(), install_requires(), exec_depends()
    assert "numpy" in imports and "rclpy" in imports       # the walk sees the imports at all
    missing_pip, missing_ros = [], []
    for mod, files in sorted(imports.items()):
        if mod in OPTIONAL:
            continue
        if ROS_MODULE.match(mod):
            if mod not in ros_deps:
                missing_ros.append(f"{mod} ({files[0]})")
            continue
        dist = DIST_OF.get(mod, mod).lower()
        if dist not in pip_names:
            missing_pip.append(f"{dist} ({files[0]})")
    # and every pip requirement has its rosdep key, so a colcon/rosdep install gets the same set
    missing_ros += [ROSDEP_OF.get(d, f"python3-{d}") for d in sorted(pip_names)
                    if ROSDEP_OF.get(d, f"python3-{d}") not in ros_deps]
    assert not missing_pip, f"imported but not in setup.py install_requires: {missing_pip}"
    assert not missing_ros, f"not an exec_depend of package.xml: {missing_ros}"


def test_the_cli_builds_without_ros():
    """`deorbit`'s parser (every sub-command module) imports no rclpy or ROS message package."""
    code = ("import sys\n"
            f"for m in {ROS_PROBE!r}: sys.modules[m] = None   # importing it raises ImportError\n"
            "from deorbit_guidance.cli import build_parser\n"
            "build_parser()\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            f"{ROS_PROBE!r} and sys.modules[m] is not None))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    assert p.stdout.strip() == "[]"


# a `deorbit` command run with some modules made unimportable (as if not installed)
WITHOUT = ("import sys\n"
           "for m in sys.argv[1].split(','):\n"
           "    sys.modules[m] = None   # importing it raises ImportError\n"
           "from deorbit_guidance.cli import main\n"
           "sys.exit(main(sys.argv[2:]))\n")


@pytest.mark.parametrize("missing,argv,needle", [
    ("cvxpy", ["solve", "--case", "circular-15", "--method", "convex"], "pip install cvxpy clarabel"),
    ("clarabel", ["solve", "--case", "circular-15", "--method", "convex"], "pip install cvxpy clarabel"),
    ("dask,dask.distributed,distributed", ["montecarlo", "--runs", "1", "--out", "{tmp}/mc"],
     "pip install dask distributed"),
])
def test_a_missing_dependency_is_one_line_naming_what_to_install(missing, argv, needle, tmp_path):
    """A ROS (rosdep) install or a hand-made venv may lack a feature's package: the feature ends
    with exit 2 and one line saying what to install, and the rest of the package still imports."""
    p = subprocess.run([sys.executable, "-c", WITHOUT, missing, *(a.format(tmp=tmp_path) for a in argv)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    err = [line for line in p.stderr.splitlines() if line.startswith("deorbit: error:")]
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-3000:]
    assert len(err) == 1 and needle in err[0] and f"needs {missing.split(',')[0]}" in err[0], p.stderr


def test_require_imports_or_names_the_feature():
    from deorbit_guidance.errors import MissingDependency, UsageError, require
    assert require("json", "x", "y") is json
    with pytest.raises(MissingDependency, match=r"^the feature needs no_such_module_27, which is not installed "
                                                r"\(.*\): pip install no-such-dist") as exc:
        require("no_such_module_27", "the feature", "no-such-dist")
    assert isinstance(exc.value, UsageError)          # the CLI's one line and exit 2


# --- the wheel in a fresh venv ---------------------------------------------------------------
# what a source copy leaves out: VCS, venvs, build outputs (a stale build/lib would be packed
# into the wheel), caches, run outputs
COPY_IGNORE = shutil.ignore_patterns(".git", ".venv", "build", "install", "log", "out", ".ros_log",
                                     "__pycache__", "*.egg-info", ".pytest_cache", ".mypy_cache",
                                     ".ruff_cache", "*.partial.jsonl")
INSTALL_TIMEOUT_S = 900.0          # downloads the pinned wheels (~250 MB) when pip has no cache
COMMAND_TIMEOUT_S = 300.0


def _tail(text, n=4000):
    text = text.decode(errors="replace") if isinstance(text, bytes) else (text or "")
    return text[-n:]


def _run(what, argv, *, cwd, env, timeout_s=COMMAND_TIMEOUT_S):
    """Run one step; a failure or a hang fails the test with the step's own output."""
    t0 = time.monotonic()
    try:
        p = subprocess.run([str(a) for a in argv], capture_output=True, text=True, cwd=cwd, env=env,
                           timeout=timeout_s, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"{what}: no answer within {timeout_s:g} s\n--- stdout\n{_tail(exc.stdout)}"
                    f"\n--- stderr\n{_tail(exc.stderr)}")
    if p.returncode != 0:
        pytest.fail(f"{what}: exit {p.returncode}\n$ {' '.join(map(str, argv))}\n--- stdout\n"
                    f"{_tail(p.stdout)}\n--- stderr\n{_tail(p.stderr)}")
    print(f"{what}: {time.monotonic() - t0:.1f} s")
    return p


def _constraints(path: Path) -> Path:
    """requirements.txt as a pip constraints file: the same pins without extras (pip refuses
    `name[extra]==v` as a constraint)."""
    out = path / "constraints.txt"
    out.write_text("".join(re.sub(r"^([A-Za-z0-9_.-]+)\[[^\]]*\]", r"\1", line)
                           for line in (ROOT / "requirements.txt").read_text().splitlines(True)))
    return out


@pytest.mark.slow
def test_the_wheel_installs_into_a_fresh_venv_and_its_commands_run_outside_the_repo(tmp_path):
    """A registry that cannot be reached fails this test (pip's output in the message): a skip
    would hide an install step CI does not have."""
    src, wheels, venv, work = (tmp_path / d for d in ("src", "wheels", "venv", "work"))
    shutil.copytree(ROOT, src, ignore=COPY_IGNORE)
    work.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "AMENT_PREFIX_PATH", "PYTHONSTARTUP")}
    env.update(PIP_DISABLE_PIP_VERSION_CHECK="1", PIP_NO_INPUT="1", ROS_LOG_DIR=str(tmp_path / "ros_log"))
    _run("build the wheel", [sys.executable, "-m", "pip", "wheel", "--no-deps", "--wheel-dir", wheels, src],
         cwd=work, env=env, timeout_s=INSTALL_TIMEOUT_S)
    (wheel,) = wheels.glob("deorbit_guidance-*.whl")
    _run("create the venv", [sys.executable, "-m", "venv", venv], cwd=work, env=env)
    py, bindir = venv / "bin" / "python", venv / "bin"
    env["PATH"] = f"{bindir}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(venv)
    _run("install the wheel", [py, "-m", "pip", "install", "--no-compile", "-c", _constraints(tmp_path), wheel],
         cwd=work, env=env, timeout_s=INSTALL_TIMEOUT_S)
    # the installed copy is the one that runs, and there is no ROS in this venv
    where = _run("locate the package", [py, "-c", "import importlib.util as u, deorbit_guidance as d; "
                                        f"print(d.__file__); print([m for m in {ROS_PROBE!r} if u.find_spec(m)])"],
                 cwd=work, env=env).stdout.splitlines()
    assert Path(where[0]).resolve().is_relative_to(venv.resolve()), where
    assert where[1] == "[]", f"the fresh venv has ROS packages: {where[1]}"
    deorbit = bindir / "deorbit"

    # the cheapest runs of each: circular-15, whose convex first plan is a few seconds
    plan = json.loads(_run("deorbit solve", [deorbit, "solve", "--case", "circular-15", "--json"],
                           cwd=work, env=env).stdout)
    assert plan["converged"] and plan["case"] == "circular-15" and plan["burn_time_s"] > 0
    convex = json.loads(_run("deorbit solve --method convex",
                             [deorbit, "solve", "--method", "convex", "--case", "circular-15", "--json"],
                             cwd=work, env=env).stdout)
    assert convex["converged"] and convex["method"] == "convex" and convex["burn_time_s"] > 0

    # a short campaign (as tests/test_montecarlo_short.py: start just before the earliest pass)
    mc = work / "mc"
    _run("deorbit montecarlo --runs 2",
         [deorbit, "montecarlo", "--runs", "2", "--workers", "1", "--out", mc, "--quiet",
          "--plant-gravity", "kepler", "--guidance-gravity", "kepler", "--start-s", "25440",
          "--opportunity", "earliest", "--max-sim-time-s", "4000"], cwd=work, env=env)
    rows = [json.loads(line) for line in (mc / "rows.partial.jsonl").read_text().splitlines()]
    assert sorted(r["run_id"] for r in rows) == [0, 1] and all(r["reached"] for r in rows), rows
    assert (mc / "runs.parquet").stat().st_size > 0 and "2 of 2 runs" in (mc / "summary.md").read_text()

    val = _run("deorbit validate --cases circular-1",
               [deorbit, "validate", "--cases", "circular-1", "--sequence", "CBC", "--plant-gravity", "kepler",
                "--guidance-gravity", "kepler", "--jobs", "1", "--quiet", "--json",
                "--out-md", work / "v.md", "--out-json", work / "v.json"], cwd=work, env=env)
    res = json.loads(val.stdout)
    assert res["complete"] and [r["case"] for r in res["rows"]] == ["circular-1"]
    assert res["rows"][0]["reached"] and "circular-1" in (work / "v.md").read_text()
