#!/usr/bin/env bash
# The unit tests of our rustdds patch (patches/rustdds-0.15.1: receive-path
# hardening, seeded fuzz, the DDS Security plugins; about 740 tests), run only
# when the patch changed since they last passed.
#
#   scripts/patch-suite.sh            run the suite unless the stamp says this tree passed it
#   scripts/patch-suite.sh --force    run it whatever the stamp says
#   scripts/patch-suite.sh --check    only say whether the stamp matches (exit 0) or not (exit 1)
#
# The stamp, patches/rustdds-0.15.1.suite-passed, is committed: one line with
# the tree's hash, the date and the count of tests that passed. The hash covers
# every file of patches/rustdds-0.15.1 that git tracks or would track (path and
# content, as they are in the work tree) and the Rust toolchain's version, so
# any edit of the patch, or another compiler, makes the stamp stale and the
# suite runs. After a passing run the stamp is rewritten: commit it with the
# change of the patch, and CI skips the suite from then on (it runs it, and
# passes or fails on it, whenever the committed stamp does not match).
#
# The patch is its own package outside the workspace, built in its own target
# directory (CARGO_TARGET_DIR/rustdds-patch), with its `security` feature, which
# needs OpenSSL's development files (installed as root when missing).
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
patch_dir="patches/rustdds-0.15.1"
stamp="$patch_dir.suite-passed"
me="${0##*/}"

mode=run
case "${1:-}" in
  "") ;;
  --force) mode=force ;;
  --check) mode=check ;;
  -h | --help)
    sed -n '2,21p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
    exit 0
    ;;
  *)
    echo "$me: unknown argument '$1' (--force, --check or --help)" >&2
    exit 2
    ;;
esac

# The hash of the patch tree as it is now, and of the toolchain that tests it.
tree_hash() {
  {
    rustc -V
    if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
      git ls-files -z --cached --others --exclude-standard -- "$patch_dir"
    else
      find "$patch_dir" -type f -print0
    fi | sort -z | xargs -0 sha256sum
  } | sha256sum | cut -d' ' -f1
}

want="$(tree_hash)"
have="$(cut -d' ' -f1 "$stamp" 2>/dev/null || true)"

if [[ "$mode" == check ]]; then
  if [[ "$have" == "$want" ]]; then
    echo "$me: $stamp matches this tree ($(cut -d' ' -f2- "$stamp"))"
    exit 0
  fi
  echo "$me: $stamp does not match this tree: the suite would run" >&2
  exit 1
fi

if [[ "$mode" == run && "$have" == "$want" ]]; then
  echo "$me: skipped: $patch_dir is unchanged since its suite last passed ($(cut -d' ' -f2- "$stamp")); --force runs it"
  exit 0
fi

# shellcheck source=scripts/lib/openssl-dev.sh
source "$repo/scripts/lib/openssl-dev.sh"
ensure_openssl_dev || exit 1

log="$(mktemp "${TMPDIR:-/tmp}/patch-suite.XXXXXX")"
trap 'rm -f "$log"' EXIT
status=0
CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$repo/target}/rustdds-patch" \
  cargo test --manifest-path "$patch_dir/Cargo.toml" --features security --lib --quiet 2>&1 |
  tee "$log" || status=$?
if [[ "$status" -ne 0 ]]; then
  echo "$me: the suite failed: $stamp left as it was" >&2
  exit "$status"
fi
passed="$(grep -Eo '[0-9]+ passed' "$log" | tail -n 1 | cut -d' ' -f1)"
if [[ -z "$passed" || "$passed" == 0 ]]; then
  echo "$me: the suite ran no test" >&2
  exit 1
fi
printf '%s %s %s passed\n' "$want" "$(date -u +%Y-%m-%d)" "$passed" >"$stamp"
echo "$me: $passed passed; $stamp written for this tree (commit it with the patch)"
