#!/usr/bin/env bash
# The rclpy test harness environment: ROS 2 Jazzy from the PyPI wheels plus our
# msgs/quadrotor_msgs package, in one virtual environment.
#
#   VENV="$(bash tests/harness/setup_env.sh)"
#   ROS_PYTHON_CHECK_FIELDS=1 "$VENV/bin/python" -m pytest tests/harness
#
# 1. Creates (or re-creates, when requirements.txt or the Python interpreter
#    changed) a virtual environment, outside the work tree so that every clone on
#    the machine (CI's clean clones too) reuses it, at
#    ${XDG_CACHE_HOME:-$HOME/.cache}/quadrotor/venv-harness (QUAD_HARNESS_VENV
#    to put it elsewhere) with the exact pins of
#    tests/harness/requirements.txt (no dependency resolution: the file lists the
#    whole closure).
# 2. Builds msgs/quadrotor_msgs and tests/harness/interfaces/tf2_msgs (TFMessage:
#    tf2_msgs has no PyPI wheel) with plain cmake against the wheels and installs
#    them into the venv prefix (see /work/shared/docs/ros2-python-setup.md); each
#    rebuilt when anything under it changed (or the venv was re-created).
#    Afterwards `from quadrotor_msgs.msg import RotorCommand` and
#    `from tf2_msgs.msg import TFMessage` work in the venv's Python with no
#    further environment set-up.
# 3. Prints the venv path on stdout (and nothing else there; progress goes to stderr).
#
# Needs python3 = CPython 3.11 (the wheels are cp311) with its venv module and
# headers, gcc and g++. cmake comes from the pins. PYTHON=/path/to/python3.11
# selects another interpreter. Exits non-zero on any failure.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/../.." && pwd)"
REQUIREMENTS="$HERE/requirements.txt"
MSGS="$REPO/msgs/quadrotor_msgs"
PYTHON="${PYTHON:-python3}"
# shellcheck source=scripts/lib/venv.sh
source "$REPO/scripts/lib/venv.sh"
VENV="$(venv_dir harness "${QUAD_HARNESS_VENV:-}")"

log() { echo "setup_env.sh: $*" >&2; }
die() {
    log "$*"
    exit 1
}

command -v "$PYTHON" >/dev/null 2>&1 || die "$PYTHON not found"
for tool in gcc g++; do
    command -v "$tool" >/dev/null 2>&1 || die "$tool not found (on Debian: apt-get install build-essential)"
done
"$PYTHON" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' ||
    die "$PYTHON is $("$PYTHON" -c 'import sys; print(sys.version.split()[0])'); the ros-jazzy wheels need CPython 3.11 (set PYTHON=)"
"$PYTHON" -c 'import os, sys, sysconfig; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' ||
    die "Python.h not found for $PYTHON (on Debian: apt-get install python3.11-dev)"

# A Python process started from another ROS wheels venv exports this marker, and a
# child Python that inherits it skips the venv's own LD_LIBRARY_PATH set-up.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE

# One set-up at a time (two test runs starting together must not both rm -rf the venv).
exec 9>"$VENV.lock"
if command -v flock >/dev/null 2>&1; then
    flock 9
fi

# --- 1. the venv, keyed on the pins and on the interpreter that built it --------
# empy is published as an sdist only (pure Python); everything else must be a wheel.
pinned_venv "$VENV" "$REQUIREMENTS" "$PYTHON" --no-binary=empy

# --- 2. the interface packages, each keyed on every file under it --------------
# (and on this script, whose cmake flags shape the build): msgs/quadrotor_msgs,
# and tf2_msgs (TFMessage only), which has no PyPI wheel.
#   build_interfaces NAME SOURCE_DIR 'python import check'
build_interfaces() {
    local name="$1" src="$2" check="$3"
    local stamp="$VENV/.$name-sha256" build="$VENV/.build/$name" want have=""
    want="$(
        {
            cd "$src"
            find . -type f -print0 | LC_ALL=C sort -z | xargs -0 sha256sum
            sha256sum <"$HERE/setup_env.sh"
        } | sha256sum | cut -d' ' -f1
    )"
    if [[ -f "$stamp" ]]; then
        have="$(cat "$stamp")"
    fi
    if [[ "$have" == "$want" ]]; then
        return 0
    fi
    log "building $src into $VENV"
    rm -f "$stamp"
    # Remove what the previous build installed, so a deleted message does not linger.
    if [[ -f "$build/install_manifest.txt" ]]; then
        while IFS= read -r file; do
            rm -f -- "$file"
        done <"$build/install_manifest.txt"
    fi
    rm -rf "$build"
    mkdir -p "$(dirname "$build")"
    (
        export PATH="$VENV/bin:$PATH"
        export AMENT_PREFIX_PATH="$VENV"
        export CMAKE_PREFIX_PATH="$VENV"
        cmake -S "$src" -B "$build" \
            -DPython3_EXECUTABLE="$VENV/bin/python" \
            -DBUILD_TESTING=OFF \
            -DCMAKE_BUILD_TYPE=Release \
            -DCMAKE_INSTALL_PREFIX="$VENV" >"$build.configure.log" 2>&1 ||
            {
                cat "$build.configure.log" >&2
                exit 1
            }
        cmake --build "$build" --parallel "$(nproc 2>/dev/null || echo 2)" >"$build.build.log" 2>&1 ||
            {
                tail -n 60 "$build.build.log" >&2
                exit 1
            }
        cmake --install "$build" >"$build.install.log" 2>&1 ||
            {
                cat "$build.install.log" >&2
                exit 1
            }
    ) || die "building $name failed (logs: $build.*.log)"
    # The import must work with no environment set-up at all.
    env -u AMENT_PREFIX_PATH -u CMAKE_PREFIX_PATH -u LD_LIBRARY_PATH -u PYTHONPATH \
        "$VENV/bin/python" -c "$check" ||
        die "$name was built but does not import from $VENV/bin/python"
    echo "$want" >"$stamp"
}

build_interfaces quadrotor_msgs "$MSGS" \
    'from quadrotor_msgs.msg import RotorCommand, TrajectoryReference, ControllerStatus'
build_interfaces tf2_msgs "$HERE/interfaces/tf2_msgs" 'from tf2_msgs.msg import TFMessage'

echo "$VENV"
