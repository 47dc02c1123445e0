#!/usr/bin/env bash
# Runs every check of the project, cheapest first, and installs what they need.
# One debug build and one release build of the workspace serve every stage:
#   1. cheap checks, before anything is compiled (scripts/lint.sh: cargo fmt,
#      the crate dependency rules of docs/architecture.md from `cargo metadata`,
#      and the shell and Python linters)
#   2. cargo doc --no-deps with warnings denied, then cargo clippy -D warnings on
#      every target, and clippy on the nodes built without their default
#      features (no DDS Security: the code behind `cfg(not(feature = "security"))`)
#   3. cargo test (unit, property, closed-loop and CLI tests; debug build)
#   4. the unit tests of our rustdds patch, only when patches/rustdds-0.15.1
#      changed since they last passed (scripts/patch-suite.sh and its committed
#      stamp)
#   5. the DDS integration tests of the nodes (release build: they fly whole
#      scenarios), the DDS Security ones (and the Cyclone DDS interoperability
#      tests, which build a C peer against Debian's Cyclone DDS, installed as
#      root) one at a time
#   6. containers: `bash docker/run.sh --quick --prebuilt` (hadolint, base images
#      made locally, both images, the nodes' image from the release binaries of
#      step 5, the lock-step and the secured paper flights across containers;
#      needs Docker, and root for debootstrap the first time;
#      DOCKER_FROM_SOURCE=1 builds the binaries inside the image instead;
#      SKIP_DOCKER=1 skips it; docs/docker.md)
#   7. the plant cross-check against RotorPy (its own Python venv, pinned)
#   8. the rclpy system tests (their own Python venv with ROS 2 Jazzy wheels,
#      pinned), with the release binaries of step 5
# Usage: scripts/test-all.sh            (from anywhere; exits non-zero on the first failure)
# Environment: CARGO_TARGET_DIR is honoured; CI=true on a clean tree runs the
# commit in a persistent checkout whose target directory is reused
# (scripts/lib/ci-workspace.sh; QUAD_CI_REUSE=0 runs in place, QUAD_CI_WORKSPACE
# moves it); SKIP_CROSSCHECK=1 skips step 7,
# SKIP_HARNESS=1 step 8, SKIP_DOCKER=1 step 6, DOCKER_FROM_SOURCE=1 see 6;
# QUAD_STAGE_TIMES=FILE is where the stage times go (default
# TARGET/test-all-times.tsv).
#
# Each stage prints `==> name` when it starts and `<== name: N s` when it ends;
# the times are also written, one `name<TAB>seconds` line each and a `total`
# line, to the stage-times file (docs/ci.md quotes one such file).
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

# CI (CI=true, a clean clone): the same commit in a persistent checkout whose
# target directory clean clones share, instead of compiling everything again
# (scripts/lib/ci-workspace.sh; docs/ci.md).
if [[ "${CI:-}" == "true" && -z "${CARGO_TARGET_DIR:-}" && "${QUAD_CI_REUSE:-1}" != "0" &&
  -z "${QUAD_CI_WORKSPACE_ACTIVE:-}" ]]; then
  # shellcheck source=scripts/lib/ci-workspace.sh
  source "$repo/scripts/lib/ci-workspace.sh"
  ci_workspace_exec "$repo" "$@"
fi

target_dir="${CARGO_TARGET_DIR:-$repo/target}"
times_file="${QUAD_STAGE_TIMES:-$target_dir/test-all-times.tsv}"
mkdir -p "$(dirname "$times_file")"
: >"$times_file"

stage=""
stage_started=$SECONDS
end_stage() {
  if [[ -n "$stage" ]]; then
    local took=$((SECONDS - stage_started))
    printf '<== %s: %d s\n' "$stage" "$took"
    printf '%s\t%d\n' "$stage" "$took" >>"$times_file"
  fi
  stage=""
}
step() {
  end_stage
  stage="$1"
  stage_started=$SECONDS
  printf '\n==> %s\n' "$*"
}

# OpenSSL's development files: DDS Security is compiled into the nodes.
# shellcheck source=scripts/lib/openssl-dev.sh
source "$repo/scripts/lib/openssl-dev.sh"

step "cheap checks (scripts/lint.sh: fmt, architecture, shellcheck, ruff)"
bash scripts/lint.sh

ensure_openssl_dev || exit 1

step "cargo doc --workspace --no-deps (warnings denied)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked --quiet

step "cargo clippy -D warnings (every target; and the nodes without DDS Security)"
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo clippy -p quad-nodes -p ros2-edge --no-default-features --all-targets --locked -- -D warnings

step "cargo test --workspace (debug; the DDS tests of quad-nodes run in release below)"
cargo test --workspace --locked --exclude quad-nodes

step "rustdds patch unit tests (when patches/rustdds-0.15.1 changed)"
bash scripts/patch-suite.sh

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

step "cargo test --release -p quad-nodes (nodes over DDS, each test on its own ROS_DOMAIN_ID)"
# The release binaries every later stage uses, quadsim's among them, in one
# build (one feature set, so nothing is built twice).
# shellcheck source=scripts/lib/release-build.sh
source "$repo/scripts/lib/release-build.sh"
release_build
# The tests select the same packages as release_build: another selection
# would resolve other features for the shared dependencies and build them again.
release_packages=(-p quad-nodes -p quadsim -p quad-bench)
cargo test --release --locked "${release_packages[@]}" --lib --bins --test dds_flight --test dds_forged --test signals
# The secured flights one at a time: each start-up authenticates every pair of
# participants and exchanges keys, the heaviest part of any test here. The
# ignored tests are the Cyclone DDS interoperability ones (they need Cyclone
# DDS, which tests/interop/cyclone/build.sh installs as root).
cargo test --release --locked "${release_packages[@]}" --test dds_security -- --include-ignored --test-threads=1

if [[ "${SKIP_DOCKER:-0}" != "1" ]]; then
  # The nodes' image from the binaries the DDS tests above just flew (stripped of
  # their line tables): the same code, without a second release build of the
  # whole dependency tree inside the image. DOCKER_FROM_SOURCE=1 builds it there.
  docker_args=(--quick --prebuilt)
  if [[ "${DOCKER_FROM_SOURCE:-0}" == "1" ]]; then
    docker_args=(--quick)
  fi
  step "containers: docker/run.sh ${docker_args[*]} (images built locally, lock-step flights across containers)"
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

end_stage
printf 'total\t%d\n' "$SECONDS" >>"$times_file"
printf '\n==> stage times (%s)\n' "$times_file"
column -t -s $'\t' "$times_file" 2>/dev/null || cat "$times_file"
printf '\n==> all checks passed\n'
