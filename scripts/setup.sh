#!/usr/bin/env bash
# Set up (or refresh) the project's virtual environment .venv/ at the repository root:
# pinned dependencies (ROS 2 Jazzy wheels, numpy, scipy, control, slycot, rosbags, ...),
# mill_msgs built and installed into the venv, the Python packages installed editable,
# and the ament layout (index markers, lib/<pkg>/<exe>) that `ros2 run` relies on.
# Quick when nothing changed: it compares a hash of its inputs with the last run's.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
venv="$root/.venv"
python=${MILL_PYTHON:-python3.11}
packages=(mill_common mill_ros mill_plant mill_control mill_trajectory mill_live mill_bag mill_sim mill_graph mill_cli
  mill_bringup)

if [ ! -x "$venv/bin/python" ]; then
  echo "setup: creating $venv" >&2
  "$python" -m venv "$venv"
fi

inputs=$(cat requirements.txt constraints.txt scripts/setup.sh scripts/install_ament_layout.py \
  src/mill_msgs/CMakeLists.txt src/mill_msgs/package.xml src/mill_msgs/msg/*.msg \
  $(for p in "${packages[@]}"; do echo "src/$p/setup.py src/$p/setup.cfg src/$p/package.xml"; done) \
  | sha256sum | cut -d' ' -f1)
stamp="$venv/.mill-setup-stamp"

# The live-view tests' Foxglove protocol client (tests/mill_live/client: Foxglove's
# ws-protocol client, ros2msg parser and CDR reader under node, pinned by its
# package-lock.json): `npm ci` once per lock file. Without npm the stack still sets up and
# runs, and tests/mill_live fails saying why.
install_live_client() {
  local dir=tests/mill_live/client
  local lock_hash
  lock_hash=$(sha256sum "$dir/package-lock.json" | cut -d' ' -f1)
  if [ -f "$dir/node_modules/.mill-lock-sha256" ] \
      && [ "$(cat "$dir/node_modules/.mill-lock-sha256")" = "$lock_hash" ]; then
    return 0
  fi
  if ! command -v npm >/dev/null 2>&1 || ! command -v node >/dev/null 2>&1; then
    echo "setup: node/npm not found: the live-view tests (tests/mill_live) need them" \
      "(Debian: apt-get install nodejs npm)" >&2
    return 0
  fi
  echo "setup: installing the live-view test client (npm ci in $dir)" >&2
  (cd "$dir" && npm ci --no-audit --no-fund --loglevel=error >/dev/null) \
    || { echo "setup: npm ci in $dir failed" >&2; exit 1; }
  echo "$lock_hash" >"$dir/node_modules/.mill-lock-sha256"
}

if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$inputs" ]; then
  # quick path; the ament layout is refreshed anyway (links files added to a package)
  "$venv/bin/python" scripts/install_ament_layout.py
  install_live_client
  exit 0
fi

echo "setup: installing pinned dependencies" >&2
"$venv/bin/python" -m pip install -q --disable-pip-version-check -r requirements.txt -c constraints.txt

echo "setup: building mill_msgs" >&2
mkdir -p build
export AMENT_PREFIX_PATH="$venv"
cmake -S src/mill_msgs -B build/mill_msgs -DCMAKE_INSTALL_PREFIX="$venv" \
  -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF >build/mill_msgs.log 2>&1 \
  && cmake --build build/mill_msgs -j2 >>build/mill_msgs.log 2>&1 \
  && cmake --install build/mill_msgs >>build/mill_msgs.log 2>&1 \
  || { tail -n 30 build/mill_msgs.log >&2; echo "setup: mill_msgs build failed (log: build/mill_msgs.log)" >&2; exit 1; }

echo "setup: installing the project packages" >&2
editable=()
for p in "${packages[@]}"; do editable+=(-e "src/$p"); done
"$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation "${editable[@]}"
"$venv/bin/python" scripts/install_ament_layout.py
install_live_client

# `. .venv/bin/activate` also puts the project's ROS packages on the ament index path.
if ! grep -q "mill-ament-prefix" "$venv/bin/activate"; then
  cat >>"$venv/bin/activate" <<'HOOK'
# mill-ament-prefix: the ament index of this venv (ROS packages, mill_msgs, mill_*)
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
HOOK
fi
echo "$inputs" >"$stamp"
echo "setup: done" >&2
