#!/usr/bin/env bash
# Runs every check of the project, cheapest first, and installs what they need:
#   1. cargo fmt --check
#   2. cargo clippy --workspace --all-targets -D warnings
#   3. cargo test --workspace (unit, property, closed-loop and CLI tests)
#   4. the plant cross-check against RotorPy (its own Python venv, pinned)
# Usage: scripts/test-all.sh            (from anywhere; exits non-zero on the first failure)
# Environment: CARGO_TARGET_DIR is honoured; SKIP_CROSSCHECK=1 skips step 4.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

step() { printf '\n==> %s\n' "$*"; }

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "cargo test --workspace"
cargo test --workspace --locked

if [[ "${SKIP_CROSSCHECK:-0}" != "1" ]]; then
  step "plant cross-check against RotorPy (tests/crosscheck)"
  bash tests/crosscheck/run.sh
fi

step "all checks passed"
