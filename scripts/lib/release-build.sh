# Sourced (not run) by the scripts that need the release binaries:
# scripts/test-all.sh, scripts/fly-dds.sh, tests/harness/run.sh, docker/run.sh.
#
#   release_build [extra cargo arguments]
#
# Builds every release binary they use (the nodes, quadsim, dds_bench) in one
# cargo invocation. Always the same set of packages, so that cargo resolves one
# set of features and each script finds the others' build fresh, instead of
# building shared dependencies again with other features. DDS Security is
# compiled in (a default feature): OpenSSL's development files are needed
# (scripts/lib/openssl-dev.sh installs them as root).
release_build() {
  cargo build --release --locked -p quad-nodes -p quadsim -p quad-bench --bins "$@"
}
