#!/usr/bin/env bash
# Cross-checks against RotorPy (see docs/plant-crosscheck.md): the plant
# (quad-model vs Multirotor) and the SE(3) law (quad-control vs SE3Control).
#
#   tests/crosscheck/run.sh [extra pytest arguments]
#
# 1. Creates (or re-creates, when requirements.txt or the Python version changed)
#    a virtual environment, outside the work tree so that every clone reuses it,
#    at ${XDG_CACHE_HOME:-$HOME/.cache}/quadrotor/venv-crosscheck
#    (QUAD_CROSSCHECK_VENV to put it elsewhere) with the exact pins of
#    tests/crosscheck/requirements.txt (wheels only, no dependency resolution: the
#    file lists everything that is needed, and rotorpy's declared dependencies are
#    not).
# 2. Builds the replay_wrench and se3_command examples once, in release mode.
# 3. Runs pytest on tests/crosscheck with QUAD_REPLAY_BIN and QUAD_SE3_BIN
#    pointing at those binaries.
#
# Needs only python3 (with its venv module) and cargo. Exits non-zero on any failure.
# PYTHON=/path/to/python3 selects another interpreter.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/../.." && pwd)"
REQUIREMENTS="$HERE/requirements.txt"
PYTHON="${PYTHON:-python3}"
# shellcheck source=scripts/lib/venv.sh
source "$REPO/scripts/lib/venv.sh"
VENV="$(venv_dir crosscheck "${QUAD_CROSSCHECK_VENV:-}")"

if ! command -v "$PYTHON" >/dev/null 2>&1; then
    echo "run.sh: $PYTHON not found" >&2
    exit 1
fi
if ! command -v cargo >/dev/null 2>&1; then
    echo "run.sh: cargo not found" >&2
    exit 1
fi

pinned_venv "$VENV" "$REQUIREMENTS" "$PYTHON"

cd "$REPO"
cargo build --release -p quad-model --example replay_wrench
cargo build --release -p quad-control --example se3_command
TARGET_DIR="$(
    cargo metadata --format-version 1 --no-deps |
        "$VENV/bin/python" -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])'
)"
export QUAD_REPLAY_BIN="$TARGET_DIR/release/examples/replay_wrench"
export QUAD_SE3_BIN="$TARGET_DIR/release/examples/se3_command"
for bin in "$QUAD_REPLAY_BIN" "$QUAD_SE3_BIN"; do
    if [[ ! -x "$bin" ]]; then
        echo "run.sh: built binary not found at $bin" >&2
        exit 1
    fi
done

# No bytecode or pytest cache left in the work tree.
export PYTHONDONTWRITEBYTECODE=1
exec "$VENV/bin/python" -m pytest "$HERE" -p no:cacheprovider -q -s "$@"
