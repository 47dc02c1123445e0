#!/usr/bin/env bash
# Builds the nodes with DDS Security (`--features security`, docs/security.md)
# and puts them in TARGET/release/secured/ (plant, controller, reference,
# recorder), then gives TARGET/release/ its default binaries back.
#
#   scripts/build-secured.sh            (from anywhere)
#
# Both builds share the target directory (CARGO_TARGET_DIR is honoured): only
# rustdds, ros2-client, ros2-edge and the nodes are built twice, and switching
# back re-links nothing (cargo keeps both variants). The security feature builds
# against the system's OpenSSL: on Debian `libssl-dev` and `pkg-config`, which
# this script installs with apt-get when it runs as root and they are missing
# (otherwise it says what to install).
# Prints the directory of the secured binaries on stdout.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

# shellcheck source=scripts/lib/openssl-dev.sh
source "$repo/scripts/lib/openssl-dev.sh"
ensure_openssl_dev || exit 1

target="${CARGO_TARGET_DIR:-$repo/target}"
cargo build --release --locked -p quad-nodes --features security --bins >&2
secured="$target/release/secured"
mkdir -p "$secured"
for binary in plant controller reference recorder; do
  # A copy, not a link: the next default build replaces target/release/$binary.
  cp -f "$target/release/$binary" "$secured/$binary.tmp"
  mv -f "$secured/$binary.tmp" "$secured/$binary"
done
cargo build --release --locked -p quad-nodes --bins >&2
echo "$secured"
