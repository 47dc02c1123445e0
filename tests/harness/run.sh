#!/usr/bin/env bash
# The rclpy harness: the nodes checked from Python over real DDS, as a ROS 2 user
# would (see conftest.py and the test_*.py files for what is checked).
#
#   tests/harness/run.sh [extra pytest arguments, e.g. -k tracking or -x]
#
# 1. setup_env.sh: the virtual environment with the pinned ROS 2 Jazzy wheels
#    (requirements.txt) and msgs/quadrotor_msgs built for Python.
# 2. Builds the release binaries (cargo build --release -p quad-nodes -p quadsim
#    -p quad-bench, the set scripts/test-all.sh builds, so there it is already
#    done; DDS Security is compiled in, and needs libssl-dev and pkg-config). The
#    target directory comes from `cargo metadata`, so CARGO_TARGET_DIR is
#    honoured; cargo waits if another build holds the lock.
# 3. Runs pytest on tests/harness with ROS_PYTHON_CHECK_FIELDS=1; each test on its own
#    ROS_DOMAIN_ID in 150..232, the nodes' logs in QUAD_HARNESS_LOG_DIR (default: a new
#    directory under ${TMPDIR:-/tmp}, printed at the end).
#
# Besides the tests over DDS, the unit tests of flight_figures.py (pairing and the
# tracking figures, shared with the container check) and of docker/check_flight.py
# and docker/flight_checks.py run without DDS, in seconds:
#   tests/harness/run.sh -k 'flight_figures or check_flight or flight_checks'
#
# Exits with pytest's status; "no tests collected" (5) counts as a failure.
# About 4 to 5 minutes on 2 cores, most of it the three 60 s paper flights.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/../.." && pwd)"

log() { echo "run.sh: $*" >&2; }

command -v cargo >/dev/null 2>&1 || {
    log "cargo not found"
    exit 1
}

VENV="$(bash "$HERE/setup_env.sh")"

cd "$REPO"
# shellcheck source=scripts/lib/openssl-dev.sh
source "$REPO/scripts/lib/openssl-dev.sh"
ensure_openssl_dev || exit 1
# shellcheck source=scripts/lib/release-build.sh
source "$REPO/scripts/lib/release-build.sh"
release_build
QUAD_BIN_DIR="$(release_bin_dir)"
export QUAD_BIN_DIR
for binary in plant controller reference recorder quadsim; do
    if [[ ! -x "$QUAD_BIN_DIR/$binary" ]]; then
        log "built binary not found at $QUAD_BIN_DIR/$binary"
        exit 1
    fi
done

export ROS_PYTHON_CHECK_FIELDS=1
if [[ -z "${QUAD_HARNESS_LOG_DIR:-}" ]]; then
    QUAD_HARNESS_LOG_DIR="$(mktemp -d "${TMPDIR:-/tmp}/quad-harness-logs.XXXXXX")"
fi
export QUAD_HARNESS_LOG_DIR
# A marker of another ROS wheels venv would make the child Python skip its own set-up.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
# No bytecode or pytest cache left in the work tree.
export PYTHONDONTWRITEBYTECODE=1

status=0
"$VENV/bin/python" -m pytest "$HERE" -p no:cacheprovider -q -rA --durations=15 "$@" || status=$?
log "node logs: $QUAD_HARNESS_LOG_DIR"
if [[ $status -eq 5 ]]; then
    log "pytest collected no tests: counted as a failure"
fi
exit "$status"
