# shellcheck shell=bash
# Sourced (not run) by the scripts that need the release binaries:
# scripts/test-all.sh, scripts/fly-dds.sh, scripts/record-golden.sh,
# tests/harness/run.sh, docker/run.sh.
#
#   release_build                  (CARGO_TERM_QUIET=true for no progress lines)
#   release_bin_dir                prints where they are (CARGO_TARGET_DIR honoured)
#
# Builds every release binary they use (the nodes, quadsim, dds_bench) in one
# cargo invocation. Always the same set of packages, so that cargo resolves one
# set of features and each script finds the others' build fresh, instead of
# building shared dependencies again with other features. DDS Security is
# compiled in (a default feature): OpenSSL's development files are needed
# (scripts/lib/openssl-dev.sh installs them as root).
release_build() {
  cargo build --release --locked -p quad-nodes -p quadsim -p quad-bench --bins
}

release_bin_dir() {
  local target
  target="$(cargo metadata --format-version 1 --no-deps |
    python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')" || return 1
  echo "$target/release"
}

# The nodes a script started in the background: `node_pids+=("$!")` after each,
# `stop_nodes` to end them (SIGTERM, on which the nodes stop cleanly) and wait
# for them; a script sets `trap stop_nodes EXIT` so that none outlives it.
node_pids=()
stop_nodes() {
  local pid
  for pid in "${node_pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${node_pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  node_pids=()
}
