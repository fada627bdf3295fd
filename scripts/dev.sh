#!/usr/bin/env bash
# One entry point for a fresh machine: set up .venv (idempotent: pinned wheels incl. ROS 2 Jazzy,
# then the deorbit_msgs interfaces via scripts/build_msgs.sh), then run a job.
#   scripts/dev.sh run       -> closed-loop run of the default case
#   scripts/dev.sh test      -> the quick tests (-m "not slow", about two minutes)
#   scripts/dev.sh test-all  -> the whole suite but the campaign-scale tests (what CI runs)
#   (test, test-all: on DEORBIT_TEST_WORKERS pytest-xdist workers, default 2; 0: in this process)
#   scripts/dev.sh test-campaign -> the campaign-scale tests (Monte Carlo on dask, 10k fuzz, DDS faults)
#   scripts/dev.sh lint      -> ruff over the repo, mypy on the core (pyproject.toml; what CI runs)
# Extra arguments go to pytest (test, test-all) or are not allowed (lint).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv="$root/.venv"
stamp="$venv/.setup-stamp"
want="$(cat requirements.txt setup.py 2>/dev/null | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check -r requirements.txt
  "$venv/bin/pip" install -q --disable-pip-version-check --no-deps -e .
  echo "$want" > "$stamp"
fi
# compile the numba arc kernels once (cached next to the source), so no node or test pays it
"$venv/bin/python" -c "import deorbit_guidance.arc_kernels as k, deorbit_guidance.perturbed as p; k.compile_all(); p.compile_all()"
# ROS 2 interfaces (msg_defs/ -> deorbit_msgs installed into .venv); skips itself when up to date.
DEORBIT_VENV="$venv" bash "$root/scripts/build_msgs.sh"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/.ros_log}"
# test, test-all: most tests are single-core (numba/numpy solves, one flight), so two pytest-xdist
# workers keep two cores busy; --dist worksteal evens out the long tests at the end. The DDS tests
# take their ROS_DOMAIN_ID from a block per worker (tests/helpers/domains.py).
workers="${DEORBIT_TEST_WORKERS:-2}"
if [ "$workers" = 0 ]; then xdist=(-p no:xdist); else xdist=(-n "$workers" --dist worksteal); fi
case "${1:-test}" in
  run)  shift
        out="$root/out/circular-15"
        rm -rf "$out/bag"; mkdir -p "$out"
        "$venv/bin/deorbit" sim --case circular-15 --targets set3 --sequence CBC --bag "$out/bag" "$@"
        if "$venv/bin/deorbit" report --help >/dev/null 2>&1; then
          exec "$venv/bin/deorbit" report "$out/bag" --out "$out/report"
        fi ;;
  test) shift; exec "$venv/bin/python" -m pytest -q -m "not slow" "${xdist[@]}" "$@" ;;
  test-all) shift; exec "$venv/bin/python" -m pytest -q -m "not campaign" "${xdist[@]}" "$@" ;;
  test-campaign) shift; exec "$venv/bin/python" -m pytest -q -m campaign "$@" ;;
  lint) shift
        [ $# -eq 0 ] || { echo "usage: scripts/dev.sh lint (no arguments)" >&2; exit 2; }
        rc=0
        "$venv/bin/ruff" check . || rc=1
        "$venv/bin/mypy" || rc=1
        exit $rc ;;
  *) echo "usage: scripts/dev.sh run|test|test-all|test-campaign|lint [args]" >&2; exit 2 ;;
esac
