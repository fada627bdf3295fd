#!/usr/bin/env bash
# Build the ROS 2 interface package deorbit_msgs (msg_defs/) with plain CMake
# and install it INTO the venv prefix, so that
#   .venv/bin/python -c "from deorbit_msgs.msg import VehicleState"
# works with no environment variables (the ROS wheels' bootstrapper puts the
# venv's lib/ on the library path).
#
#   scripts/build_msgs.sh           build + install unless already up to date
#   scripts/build_msgs.sh --force   always rebuild
#
# Env: DEORBIT_VENV (default <repo>/.venv), must already hold the pinned ROS
# wheels from requirements.txt (scripts/dev.sh installs them first).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${DEORBIT_VENV:-$root/.venv}"
src="$root/msg_defs"
bld="$root/build/deorbit_msgs"
py="$venv/bin/python"
pyver="$("$py" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')"
site="$venv/lib/python$pyver/site-packages"
stamp="$venv/share/deorbit_msgs/.deorbit-build-stamp"

force=0
[ "${1:-}" = "--force" ] && force=1

# One build at a time per tree (two dev.sh runs at once would clobber build/ and the install).
mkdir -p "$root/build"
if command -v flock >/dev/null; then
  exec 9>"$root/build/.build_msgs.lock"
  flock 9
fi

# Up to date: stamp exists, the generated module and its C type support are
# installed, and no file of msg_defs/ (nor requirements.txt: the ROS wheels it links
# against) is newer than the stamp.
if [ "$force" = 0 ] && [ -f "$stamp" ] \
   && [ -f "$site/deorbit_msgs/msg/_vehicle_state.py" ] \
   && compgen -G "$site/deorbit_msgs/deorbit_msgs_s__rosidl_typesupport_c*.so" >/dev/null \
   && [ -z "$(find "$src" "$root/requirements.txt" -type f -newer "$stamp" -print -quit)" ]; then
  echo "build_msgs: deorbit_msgs is up to date in $venv"
  exit 0
fi

# Tools: prefer the pinned cmake/ninja wheels in the venv, fall back to PATH.
cmake_bin="$venv/bin/cmake"; [ -x "$cmake_bin" ] || cmake_bin="$(command -v cmake || true)"
[ -n "$cmake_bin" ] || { echo "build_msgs: no cmake (pip install the cmake wheel from requirements.txt)" >&2; exit 1; }
gen=()
if [ -x "$venv/bin/ninja" ] || command -v ninja >/dev/null; then gen=(-G Ninja); fi

# The PyPI-wheel hints (venv python, AMENT_PREFIX_PATH, manylinux include dirs) are in
# msg_defs/cmake/pypi_ros.cmake, shared with colcon; this script only points CMake at the venv.
export CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export PATH="$venv/bin:$PATH"
export PYTHONDONTWRITEBYTECODE=1

t0=$(date +%s)
# A cache from another source tree, cmake binary or generator cannot be reused.
if [ -f "$bld/CMakeCache.txt" ]; then
  if ! grep -qxF "CMAKE_HOME_DIRECTORY:INTERNAL=$src" "$bld/CMakeCache.txt" \
     || [ "$(cat "$bld/.cmake-bin" 2>/dev/null)" != "$cmake_bin" ] \
     || { [ ${#gen[@]} -gt 0 ] && ! grep -qxF "CMAKE_GENERATOR:INTERNAL=Ninja" "$bld/CMakeCache.txt"; }; then
    rm -rf "$bld"
  fi
fi
mkdir -p "$bld"
echo "$cmake_bin" > "$bld/.cmake-bin"
echo "build_msgs: configuring deorbit_msgs ($("$cmake_bin" --version | head -1))"
"$cmake_bin" -S "$src" -B "$bld" "${gen[@]}" \
  -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_INSTALL_PREFIX="$venv" \
  > "$bld/configure.log" 2>&1 || { tail -40 "$bld/configure.log" >&2; echo "build_msgs: configure failed (log: $bld/configure.log)" >&2; exit 1; }
echo "build_msgs: building"
"$cmake_bin" --build "$bld" --parallel "$(nproc 2>/dev/null || echo 2)" > "$bld/build.log" 2>&1 \
  || { tail -40 "$bld/build.log" >&2; echo "build_msgs: build failed (log: $bld/build.log)" >&2; exit 1; }
"$cmake_bin" --install "$bld" > "$bld/install.log" 2>&1 \
  || { tail -40 "$bld/install.log" >&2; echo "build_msgs: install failed" >&2; exit 1; }

# Check it imports and is usable from the venv's python with no variables.
env -u AMENT_PREFIX_PATH -u CMAKE_PREFIX_PATH "$py" -c '
from deorbit_msgs.msg import VehicleState, ThrustCommand, PlannedArc, GuidanceStatus, EntryInterfaceReport
from rclpy.serialization import serialize_message
serialize_message(VehicleState())
' || { echo "build_msgs: installed deorbit_msgs does not import" >&2; exit 1; }
touch "$stamp"
echo "build_msgs: installed deorbit_msgs into $venv in $(( $(date +%s) - t0 )) s"
