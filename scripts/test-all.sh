#!/usr/bin/env bash
# Runs every check of the project, cheapest first, and installs what they need:
#   1. cargo fmt --check
#   2. cargo clippy --workspace --all-targets -D warnings
#   3. cargo test (unit, property, closed-loop and CLI tests; debug build)
#   3b. the unit tests of our rustdds patch (patches/rustdds-0.15.1, with its
#       `security` feature: the DDS Security plugins' tests too), then clippy on
#       quad-nodes and ros2-edge with `--features security` (what step 2 leaves out)
#   4. the DDS integration tests of the nodes (release build: they fly whole scenarios)
#   4a. the DDS Security tests with the nodes built with `--features security`
#       (tests/dds_security.rs; scripts/build-secured.sh then keeps those binaries in
#       target/release/secured for the rclpy harness and restores the default ones;
#       installs libssl-dev and pkg-config with apt-get as root when missing)
#   4b. containers: `bash docker/run.sh --quick --prebuilt` (hadolint, base images
#       made locally, both images, the nodes' image from the release binaries of
#       step 4, the lock-step paper flight across containers checked from the
#       harness container; 40 s when the images are cached, 5 to 7 min from an
#       empty engine; needs Docker, and root for debootstrap the first time;
#       DOCKER_FROM_SOURCE=1 builds the binaries inside the image instead, as
#       `docker/run.sh` does by default: 8 more minutes on 2 cores;
#       SKIP_DOCKER=1 skips it; docs/docker.md)
#   5. the plant cross-check against RotorPy (its own Python venv, pinned)
#   6. the rclpy system tests (their own Python venv with ROS 2 Jazzy wheels, pinned)
# Usage: scripts/test-all.sh            (from anywhere; exits non-zero on the first failure)
# Environment: CARGO_TARGET_DIR is honoured; SKIP_CROSSCHECK=1 skips step 5,
# SKIP_HARNESS=1 step 6, SKIP_DOCKER=1 step 4b, DOCKER_FROM_SOURCE=1 see 4b.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

# Each stage prints `==> name` when it starts and `<== name: N s` when it ends.
stage=""
stage_started=$SECONDS
step() {
  if [[ -n "$stage" ]]; then printf '<== %s: %d s\n' "$stage" $((SECONDS - stage_started)); fi
  stage="$*"
  stage_started=$SECONDS
  printf '\n==> %s\n' "$*"
}

# OpenSSL's development files for the `security` feature.
# shellcheck source=scripts/lib/openssl-dev.sh
source "$repo/scripts/lib/openssl-dev.sh"

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "cargo test --workspace (debug; the DDS tests of quad-nodes run in release below)"
cargo test --workspace --locked --exclude quad-nodes

step "rustdds patch unit tests (patches/rustdds-0.15.1: receive-path hardening, seeded fuzz, security plugins)"
# Its own package outside the workspace: built in its own target directory. With
# the security feature, which needs OpenSSL's development files (installed here
# as root when missing).
ensure_openssl_dev || exit 1
CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$repo/target}/rustdds-patch" \
  cargo test --manifest-path patches/rustdds-0.15.1/Cargo.toml --features security --lib --quiet

step "cargo clippy --features security (quad-nodes, ros2-edge: the code and tests behind the feature)"
cargo clippy --locked -p quad-nodes -p ros2-edge --features quad-nodes/security --all-targets -- -D warnings

step "cargo test --release -p quad-nodes (nodes over DDS, each test on its own ROS_DOMAIN_ID)"
# The security tests make their keystores with the system's openssl
# (scripts/sros2-keystore.sh).
if ! command -v openssl >/dev/null 2>&1; then
  if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
    apt-get install -y --no-install-recommends openssl
  else
    echo "test-all.sh: openssl not found: the DDS Security tests need it (on Debian: apt-get install openssl)" >&2
    exit 1
  fi
fi
cargo test --release --locked -p quad-nodes

step "DDS Security over DDS: cargo test --release -p quad-nodes --features security --test dds_security"
# One flight at a time: a secured flight's start-up (authentication, key
# exchange) is slower, and with two in parallel beside a build on 2 cores one
# lock-step figure differed by 5e-7 once (1 run of 14; cause not found: the
# assertion now prints both nodes' logs).
cargo test --release --locked -p quad-nodes --features security --test dds_security -- --test-threads=1
# The secured binaries for the harness's test_security.py (already built: a copy),
# and the default ones back in target/release (a re-link at most).
bash scripts/build-secured.sh >/dev/null

if [[ "${SKIP_DOCKER:-0}" != "1" ]]; then
  # The nodes' image from the binaries the DDS tests above just flew (stripped of
  # their line tables): the same code, without a second release build of the
  # whole dependency tree inside the image (499 s of the stage's 719 s from an
  # empty engine, 2026-12-21, 2 cores). DOCKER_FROM_SOURCE=1 builds it there.
  docker_args=(--quick --prebuilt)
  if [[ "${DOCKER_FROM_SOURCE:-0}" == "1" ]]; then
    docker_args=(--quick)
  fi
  step "containers: docker/run.sh ${docker_args[*]} (images built locally, lock-step flight across containers)"
  if ! command -v docker >/dev/null 2>&1; then
    echo "test-all.sh: docker not found: the container stage needs Docker Engine and docker-compose" \
      "(or Compose v2); install them, or SKIP_DOCKER=1 to skip this stage" >&2
    exit 1
  fi
  bash docker/run.sh "${docker_args[@]}"
fi

if [[ "${SKIP_CROSSCHECK:-0}" != "1" ]]; then
  step "plant cross-check against RotorPy (tests/crosscheck)"
  bash tests/crosscheck/run.sh
fi

if [[ "${SKIP_HARNESS:-0}" != "1" ]]; then
  step "rclpy system tests (tests/harness)"
  bash tests/harness/run.sh
fi

step "all checks passed"
