#!/usr/bin/env bash
# Plant cross-check: quad-model vs RotorPy (see docs/plant-crosscheck.md).
#
#   tests/crosscheck/run.sh [extra pytest arguments]
#
# 1. Creates (or re-creates, when requirements.txt or the Python version changed)
#    a virtual environment at $REPO/.venv-crosscheck with the exact pins of
#    tests/crosscheck/requirements.txt (wheels only, no dependency resolution: the
#    file lists everything that is needed, and rotorpy's declared dependencies are
#    not).
# 2. Builds the replay_wrench example once, in release mode.
# 3. Runs pytest on tests/crosscheck with QUAD_REPLAY_BIN pointing at that binary.
#
# Needs only python3 (with its venv module) and cargo. Exits non-zero on any failure.
# PYTHON=/path/to/python3 selects another interpreter.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/../.." && pwd)"
VENV="$REPO/.venv-crosscheck"
REQUIREMENTS="$HERE/requirements.txt"
PYTHON="${PYTHON:-python3}"
# shellcheck source=scripts/lib/venv.sh
source "$REPO/scripts/lib/venv.sh"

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
TARGET_DIR="$(
    cargo metadata --format-version 1 --no-deps |
        "$VENV/bin/python" -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])'
)"
export QUAD_REPLAY_BIN="$TARGET_DIR/release/examples/replay_wrench"
if [[ ! -x "$QUAD_REPLAY_BIN" ]]; then
    echo "run.sh: built binary not found at $QUAD_REPLAY_BIN" >&2
    exit 1
fi

# No bytecode or pytest cache left in the work tree.
export PYTHONDONTWRITEBYTECODE=1
exec "$VENV/bin/python" -m pytest "$HERE" -p no:cacheprovider -q -s "$@"
