#!/usr/bin/env bash
# Builds (or refreshes) the embedded ROS 2 Jazzy environment in .venv from the project's own
# files: pip wheels pinned in requirements.txt, the mo2mo_msgs interfaces built with CMake from
# the mo2mo_msgs/ package (and tf2_msgs' TFMessage from vendor/tf2_msgs/), and the mo2mo_ros/
# package installed editable with its executables where `ros2 run` looks
# (<prefix>/lib/mo2mo_ros/<name>). Idempotent: each step reruns only when its inputs changed.
#
# Source it to also get the environment (ROS_LOG_DIR, PATH):  source scripts/setup.sh
# Sourced, it leaves the caller's shell as it was but for those variables: the build runs in a
# child bash (this file, executed), so no shell option (set -e, pipefail), trap, function or
# helper variable of its own reaches an interactive shell; a failed setup returns non-zero there
# and changes nothing. Executed (bash scripts/setup.sh) it fails fast on the first error.
#   bash scripts/setup.sh --check     what a setup would redo, changing nothing (exit 1: something)

if [ "${BASH_SOURCE[0]}" != "$0" ]; then       # sourced: build in a child, export here
  # no arguments: a sourcing script's own ($@ of scripts/test.sh: pytest's) are not setup's
  if "${BASH:-bash}" "${BASH_SOURCE[0]}"; then
    MO2MO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
    export MO2MO_ROOT
    case ":$PATH:" in *":$MO2MO_ROOT/.venv/bin:"*) ;; *) export PATH="$MO2MO_ROOT/.venv/bin:$PATH" ;; esac
    export ROS_LOG_DIR="${ROS_LOG_DIR:-$MO2MO_ROOT/log/ros}"
    case ":${AMENT_PREFIX_PATH:-}:" in
      *":$MO2MO_ROOT/.venv:"*) ;;
      *) export AMENT_PREFIX_PATH="$MO2MO_ROOT/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
    esac
    mkdir -p "$ROS_LOG_DIR"
  else
    printf '[setup] failed (see above): your shell is unchanged; fix it and source scripts/setup.sh again\n' >&2
    false
  fi
  return                                         # the status of the last command
fi

set -eo pipefail
CHECK_ONLY=0
case "${1:-}" in
  '') ;;
  --check) CHECK_ONLY=1 ;;
  *) printf '[setup] unknown option %s (have: --check)\n' "$1" >&2; exit 2 ;;
esac

MO2MO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$MO2MO_ROOT/.venv"
PKG="$MO2MO_ROOT/mo2mo_ros"     # the ament_python package (its sibling: mo2mo_msgs/)
PYTHON_BIN="${MO2MO_PYTHON:-python3}"

_mo2mo_log() { printf '[setup] %s\n' "$*" >&2; }
_mo2mo_hash() { (cd "$MO2MO_ROOT" && cat "$@" | sha256sum | cut -d' ' -f1); }
STALE=()
_mo2mo_stale() {   # stamp name, hash: true when the step must run (--check: noted, not run)
  [ "$(cat "$VENV/.stamp-$1" 2>/dev/null)" != "$2" ] || return 1
  [ "$CHECK_ONLY" = 0 ] && return 0
  STALE+=("$1"); return 1
}
_mo2mo_mark() { echo "$2" > "$VENV/.stamp-$1"; }

_mo2mo_interfaces() {   # stamp name, source folder (relative to the root)
  local name=$1 src=$2 hash
  hash=$(_mo2mo_hash $(cd "$MO2MO_ROOT" && find "$src" mo2mo_msgs/cmake -type f | sort))
  _mo2mo_stale "$name" "$hash" || return 0
  _mo2mo_log "building $(basename "$src") ($src/) with CMake"
  local build="$MO2MO_ROOT/build/$(basename "$src")"
  rm -rf "$build" && mkdir -p "$build"
  (
    cd "$build"
    export CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV"
    cmake "$MO2MO_ROOT/$src" \
      -DCMAKE_INSTALL_PREFIX="$VENV" \
      -DPython3_EXECUTABLE="$VENV/bin/python" \
      -DBUILD_TESTING=OFF \
      -DCMAKE_PROJECT_INCLUDE="$MO2MO_ROOT/mo2mo_msgs/cmake/drop_missing_imported_includes.cmake" \
      > configure.log 2>&1 || { cat configure.log >&2; exit 1; }
    cmake --build . -j "$(nproc)" > build.log 2>&1 || { tail -50 build.log >&2; exit 1; }
    cmake --install . > install.log 2>&1 || { cat install.log >&2; exit 1; }
  )
  _mo2mo_mark "$name" "$hash"
}

_mo2mo_setup() {
  local t0=$SECONDS
  if [ ! -x "$VENV/bin/python" ] && [ "$CHECK_ONLY" = 1 ]; then
    STALE+=(venv)
  elif [ ! -x "$VENV/bin/python" ]; then
    _mo2mo_log "creating $VENV"
    "$PYTHON_BIN" -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
  fi

  local req_hash
  req_hash=$(_mo2mo_hash requirements.txt)
  if _mo2mo_stale requirements "$req_hash"; then
    _mo2mo_log "installing pinned wheels (requirements.txt)"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$MO2MO_ROOT/requirements.txt"
    _mo2mo_mark requirements "$req_hash"
    rm -f "$VENV/.stamp-msgs" "$VENV/.stamp-tf2_msgs"  # new wheels: rebuild the interfaces against them
  fi

  # the interfaces, each built with CMake into the venv: mo2mo_msgs, and tf2_msgs' TFMessage
  # (vendor/tf2_msgs: no tf2_msgs wheel exists; its COLCON_IGNORE keeps a workspace's colcon,
  # rosdep and bloom off it, so a ROS install uses its own tf2_msgs)
  _mo2mo_interfaces msgs mo2mo_msgs
  _mo2mo_interfaces tf2_msgs vendor/tf2_msgs

  # a colcon workspace holding this repository must not take build/'s generated setup.py for a package
  [ "$CHECK_ONLY" = 1 ] || { mkdir -p "$MO2MO_ROOT/build" && touch "$MO2MO_ROOT/build/COLCON_IGNORE"; }

  local pkg_hash
  pkg_hash=$(_mo2mo_hash mo2mo_ros/setup.py mo2mo_ros/setup.cfg mo2mo_ros/package.xml)  # editable install: code and config/ changes need no reinstall
  if _mo2mo_stale package "$pkg_hash"; then
    _mo2mo_log "installing mo2mo_ros (editable) and its executables"
    # compat: a path entry (.pth) for the package folder, not setuptools' import hook, so that the
    # repository root's folder mo2mo_ros/ (no __init__.py) never shadows the package from there
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
      --config-settings editable_mode=compat -e "$PKG"
    # ament index marker and share/ files, as colcon would install them
    mkdir -p "$VENV/share/ament_index/resource_index/packages" "$VENV/share/mo2mo_ros" "$VENV/lib/mo2mo_ros"
    cp "$PKG/resource/mo2mo_ros" "$VENV/share/ament_index/resource_index/packages/mo2mo_ros"
    cp "$PKG/package.xml" "$VENV/share/mo2mo_ros/package.xml"
    rm -rf "$VENV/share/mo2mo_ros/config" && ln -s "$PKG/config" "$VENV/share/mo2mo_ros/config"
    rm -rf "$VENV/share/mo2mo_ros/urdf" && ln -s "$PKG/urdf" "$VENV/share/mo2mo_ros/urdf"
    # ros2 run resolves <prefix>/lib/<package>/<executable>; pip put the console scripts in bin/
    rm -f "$VENV/lib/mo2mo_ros/"*
    "$VENV/bin/python" - "$VENV" <<'PY'
import importlib.metadata as md, os, sys
venv = sys.argv[1]
for ep in md.distribution('mo2mo_ros').entry_points.select(group='console_scripts'):
    os.symlink(os.path.join(venv, 'bin', ep.name), os.path.join(venv, 'lib', 'mo2mo_ros', ep.name))
PY
    _mo2mo_mark package "$pkg_hash"
  fi
  # the loop's compiled per-period work (mo2mo_ros/control/_periods.c, ~2 s; rebuilt only when its
  # source, flags or libmujoco change): now rather than at its first use. Not fatal: without a C
  # compiler everything but the compiled periods works, and their first use says how to fix it
  [ "$CHECK_ONLY" = 1 ] || MO2MO_CONTROL_BUILD="$MO2MO_ROOT/build/mo2mo_control" \
    "$VENV/bin/python" -m mo2mo_ros.control.compiled --build > /dev/null \
    || _mo2mo_log "the compiled control loop was not built (the line above says why)"
  [ "$CHECK_ONLY" = 1 ] || _mo2mo_log "environment ready in $((SECONDS - t0)) s ($VENV)"
}

_mo2mo_setup
if [ "$CHECK_ONLY" = 1 ]; then
  if [ "${#STALE[@]}" -gt 0 ]; then echo "a setup would redo: ${STALE[*]}"; exit 1; fi
  echo "up to date: a setup would change nothing"
fi
