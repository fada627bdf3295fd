#!/usr/bin/env bash
# One entry point for a fresh machine: set up .venv (idempotent: pinned wheels incl. ROS 2 Jazzy,
# then the deorbit_msgs interfaces via scripts/build_msgs.sh), then run a job.
#   scripts/dev.sh run   -> closed-loop run of the default case
#   scripts/dev.sh test  -> the whole test suite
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
"$venv/bin/python" -c "import deorbit_guidance.arc_kernels as k; k.compile_all()"
# ROS 2 interfaces (msg_defs/ -> deorbit_msgs installed into .venv); skips itself when up to date.
DEORBIT_VENV="$venv" bash "$root/scripts/build_msgs.sh"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/.ros_log}"
case "${1:-test}" in
  run)  shift
        out="$root/out/circular-15"
        rm -rf "$out/bag"; mkdir -p "$out"
        "$venv/bin/deorbit" sim --case circular-15 --targets set3 --sequence CBC --bag "$out/bag" "$@"
        if "$venv/bin/deorbit" report --help >/dev/null 2>&1; then
          exec "$venv/bin/deorbit" report "$out/bag" --out "$out/report"
        fi ;;
  test) shift; exec "$venv/bin/python" -m pytest -q "$@" ;;
  *) echo "usage: scripts/dev.sh run|test [args]" >&2; exit 2 ;;
esac
