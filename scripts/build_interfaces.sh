#!/usr/bin/env bash
# Build the interface packages (rosidl) into a venv that holds the ros-jazzy-* wheels:
# vendor/tf2_msgs (TFMessage for /tf; the wheels do not carry tf2_msgs) and dgn_interfaces.
# Usage: scripts/build_interfaces.sh VENV
# DESIGN.md §3: the wheels' exported CMake files name the wheel builder's Python and numpy
# include dirs; they are re-pointed at this interpreter's before configuring.
set -euo pipefail
venv=$(cd "$1" && pwd)
root=$(cd "$(dirname "$0")/.." && pwd)
py="$venv/bin/python"

py_inc=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
np_inc=$("$py" -c 'import numpy; print(numpy.get_include())')
if [ ! -f "$py_inc/Python.h" ]; then
  echo "build_interfaces: Python headers not found at $py_inc (install python3-dev)" >&2
  exit 1
fi
{ grep -rlZ "/opt/python/cp311-cp311" "$venv"/share/*/cmake/ 2>/dev/null || true; } \
  | xargs -0 -r sed -i \
      -e "s#/opt/python/cp311-cp311/include/python3.11#$py_inc#g" \
      -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_inc#g"

export CMAKE_PREFIX_PATH="$venv" AMENT_PREFIX_PATH="$venv" PATH="$venv/bin:$PATH"
for src in "$root/vendor/tf2_msgs" "$root/dgn_interfaces"; do
  pkg=$(basename "$src")
  build="$venv/build/$pkg"  # per venv: a CMake cache names its prefix
  mkdir -p "$build"
  cmake -S "$src" -B "$build" -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_INSTALL_PREFIX="$venv" -DPython3_EXECUTABLE="$py" -DBUILD_TESTING=OFF \
    -DPython3_FIND_STRATEGY=LOCATION -DPython3_ROOT_DIR="$venv" >"$build/configure.log" 2>&1 \
    || { echo "build_interfaces: $pkg: configure failed" >&2; tail -40 "$build/configure.log" >&2; exit 1; }
  cmake --build "$build" -j "$(nproc)" >"$build/build.log" 2>&1 \
    || { echo "build_interfaces: $pkg: build failed" >&2; tail -60 "$build/build.log" >&2; exit 1; }
  cmake --install "$build" >"$build/install.log" 2>&1 \
    || { echo "build_interfaces: $pkg: install failed" >&2; tail -40 "$build/install.log" >&2; exit 1; }
  echo "$pkg installed into $venv"
done
