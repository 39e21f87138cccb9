#!/usr/bin/env bash
# Bring the torsion bench workspace up, idempotently. Run (not sourced) by
# bench.sh, test.sh and env.sh; safe to run again (a second run only checks
# stamps). scripts/_activate.sh then puts the workspace on a shell's path.
#
# What it installs, all inside the repository:
#   .venv/      Python venv: ROS 2 Jazzy wheels from PyPI (rclpy, Fast DDS,
#               common_interfaces, colcon, rosidl generators) unless a ROS 2
#               Jazzy install is already sourced, plus the core's libraries
#               (numpy, scipy, python-control, rosbags, mcap, matplotlib,
#               pyserial), ruff + mypy and type stubs (requirements-tools.txt),
#               all pinned by constraints.txt, and the core
#               itself (src/, editable) with its `torsion` command.
#   build/ install/ log/   colcon build of torsion_msgs, composition_interfaces (not
#               among the wheels) and the node packages.
# Debian packages: socat (virtual serial pairs, used by tests) if missing.
set -euo pipefail
TORSION_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$TORSION_ROOT"
# One setup at a time (parallel shells, test sessions): wait for the lock.
exec 9>"$TORSION_ROOT/.setup.lock"
flock 9
log() { printf '[setup] %s\n' "$*" >&2; }

PY=${TORSION_PYTHON:-python3}
VENV="$TORSION_ROOT/.venv"
SYSTEM_ROS=0
if [ "${ROS_DISTRO:-}" = "jazzy" ] && python3 -c 'import rclpy' 2>/dev/null; then
  SYSTEM_ROS=1
fi

hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -c1-16; }

# 1. venv + wheels -----------------------------------------------------------
want_venv="$(hash_of requirements.txt src/requirements-core.txt requirements-tools.txt constraints.txt src/pyproject.toml)-ros$SYSTEM_ROS-$($PY -c 'import sys;print(sys.version.split()[0])')"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$VENV/.torsion-stamp" 2>/dev/null)" != "$want_venv" ]; then
  log "creating/updating $VENV (pinned wheels, a few minutes on a fresh machine)"
  if [ $SYSTEM_ROS = 1 ]; then
    $PY -m venv --system-site-packages "$VENV"
  else
    $PY -m venv "$VENV"
  fi
  "$VENV/bin/python" -m pip install -q --upgrade pip
  if [ $SYSTEM_ROS = 0 ]; then
    "$VENV/bin/python" -m pip install -q -r requirements.txt -c constraints.txt
  fi
  "$VENV/bin/python" -m pip install -q -r src/requirements-core.txt -r requirements-tools.txt -c constraints.txt
  "$VENV/bin/python" -m pip install -q --no-deps -e src
  # Keep colcon from crawling the venv's ament packages.
  touch "$VENV/COLCON_IGNORE"
  echo "$want_venv" > "$VENV/.torsion-stamp"
  rm -f "$TORSION_ROOT/install/.torsion-stamp"
fi
# shellcheck disable=SC1091
. "$VENV/bin/activate"

# 2. CMake include-path fix for the PyPI message wheels (docs/ros-setup.md) ---------
if [ $SYSTEM_ROS = 0 ]; then
  PY_INC=$(python -c 'import sysconfig;print(sysconfig.get_paths()["include"])')
  NP_INC=$(python -c 'import numpy;print(numpy.get_include())')
  files=$(grep -l '/opt/python/cp' "$VENV"/share/*/cmake/*.cmake 2>/dev/null || true)
  if [ -n "$files" ]; then
    log "rewriting wheel include paths in $(echo "$files" | wc -l) CMake export files"
    # shellcheck disable=SC2086
    sed -i -E \
      -e "s#/opt/python/cp[0-9]+-cp[0-9]+/lib/python[0-9.]+/site-packages/numpy/_core/include#${NP_INC}#g" \
      -e "s#/opt/python/cp[0-9]+-cp[0-9]+/include/python[0-9.]+#${PY_INC}#g" $files
  fi
  export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi

# 3. socat for virtual serial ports (optional: the emulator uses os.openpty) -
if ! command -v socat >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  log "installing socat (Debian)"
  (apt-get install -y -qq socat >/dev/null 2>&1 || { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq socat >/dev/null 2>&1; }) || log "socat not installed (not required)"
fi

# 4. colcon build ------------------------------------------------------------
PKGS="torsion_msgs torsion_ros torsion_plant torsion_control torsion_rig_driver"
# composition_interfaces (the component container's services): not among the PyPI wheels; a full
# ROS 2 install has its own
[ $SYSTEM_ROS = 1 ] || PKGS="composition_interfaces $PKGS"
want_build="$(find $PKGS colcon.meta -type f -not -path '*/__pycache__/*' -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -c1-16)-$want_venv"
if [ ! -f install/local_setup.bash ] || [ "$(cat install/.torsion-stamp 2>/dev/null)" != "$want_build" ]; then
  log "colcon build ($PKGS)"; mkdir -p log
  # shellcheck disable=SC2086
  colcon --log-base log build --base-paths $PKGS --metas colcon.meta \
    --cmake-args -DPython3_EXECUTABLE="$(command -v python)" \
    > log/colcon-build.out 2>&1 || { mkdir -p log; tail -40 log/colcon-build.out >&2; log "colcon build failed (log/colcon-build.out)"; exit 1; }
  echo "$want_build" > install/.torsion-stamp
fi
