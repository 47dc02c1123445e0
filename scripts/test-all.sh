#!/usr/bin/env bash
# Runs every check of the project, cheapest first, and installs what they need:
#   1. cargo fmt --check
#   2. cargo clippy --workspace --all-targets -D warnings
#   3. cargo test (unit, property, closed-loop and CLI tests; debug build)
#   4. the DDS integration tests of the nodes (release build: they fly whole scenarios)
#   5. the plant cross-check against RotorPy (its own Python venv, pinned)
#   6. the rclpy system tests (their own Python venv with ROS 2 Jazzy wheels, pinned)
# Usage: scripts/test-all.sh            (from anywhere; exits non-zero on the first failure)
# Environment: CARGO_TARGET_DIR is honoured; SKIP_CROSSCHECK=1 skips step 5,
# SKIP_HARNESS=1 step 6.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

step() { printf '\n==> %s\n' "$*"; }

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "cargo test --workspace (debug; the DDS tests of quad-nodes run in release below)"
cargo test --workspace --locked --exclude quad-nodes

step "cargo test --release -p quad-nodes (nodes over DDS, each test on its own ROS_DOMAIN_ID)"
cargo test --release --locked -p quad-nodes

if [[ "${SKIP_CROSSCHECK:-0}" != "1" ]]; then
  step "plant cross-check against RotorPy (tests/crosscheck)"
  bash tests/crosscheck/run.sh
fi

if [[ "${SKIP_HARNESS:-0}" != "1" ]]; then
  step "rclpy system tests (tests/harness)"
  bash tests/harness/run.sh
fi

step "all checks passed"
