#!/usr/bin/env bash
# The cheap checks, which run in seconds and before the first compile:
#
#   1. cargo fmt --all -- --check
#   2. scripts/check-architecture.py: its self-test, then docs/architecture.md's
#      crate table against `cargo metadata` (no build)
#   3. shellcheck -x on every *.sh and every extension-less file with a bash or
#      sh shebang (.ci/run), outside patches/
#   4. ruff check (ruff.toml) on every *.py outside patches/, with the ruff of
#      tests/lint/requirements.txt in a pinned virtual environment outside the
#      work tree, "${XDG_CACHE_HOME:-$HOME/.cache}/quadrotor/venv-lint", created
#      on first use (scripts/lib/venv.sh)
#
#   scripts/lint.sh            (from anywhere)
#
# Prints a `==> ...` line before each check and stops at the first failure with
# a non-zero exit; ends with `==> lint passed in N s`. shellcheck is installed
# with apt-get when it is missing and this runs as root (otherwise the script
# says what to install). PYTHON=/path/to/python3 selects another interpreter
# (3.11 or later) for the check and the virtual environment.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
PYTHON="${PYTHON:-python3}"
cache="${XDG_CACHE_HOME:-$HOME/.cache}/quadrotor"
# shellcheck source=scripts/lib/venv.sh
source "$repo/scripts/lib/venv.sh"

# Debian's shellcheck package: installed with apt-get when missing and
# this runs as root, otherwise says what to install and returns non-zero.
ensure_shellcheck() {
  if command -v shellcheck >/dev/null 2>&1; then return 0; fi
  if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
    echo "lint.sh: installing shellcheck" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends shellcheck >&2 ||
      { apt-get update >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends shellcheck >&2; }
  fi
  command -v shellcheck >/dev/null 2>&1 || {
    echo "lint.sh: shellcheck not found: on Debian, apt-get install shellcheck" >&2
    return 1
  }
}

# The shell scripts, one a line: every *.sh, and every file without an extension
# whose first line is a bash or sh shebang, outside patches/. The files are git's
# (tracked, or untracked and not ignored), or find's outside a git work tree.
shell_scripts() {
  local file first
  {
    if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
      git ls-files -z --cached --others --exclude-standard
    else
      find . \( -path ./patches -o -path ./target -o -path ./out -o -name '.git' -o -name '.venv*' \) -prune \
        -o -type f -printf '%P\0'
    fi
  } | while IFS= read -r -d '' file; do
    if [[ "$file" == patches/* || ! -f "$file" ]]; then continue; fi
    case "${file##*/}" in
      *.sh) printf '%s\n' "$file" ;;
      *.*) ;;
      *)
        first=""
        IFS= read -r first <"$file" || true
        if [[ "$first" =~ ^#!.*[/[:space:]](ba)?sh([[:space:]]|$) ]]; then printf '%s\n' "$file"; fi
        ;;
    esac
  done
}

# step HEADER COMMAND...: runs COMMAND after a `==> HEADER` line; exits with its
# status when it fails.
step() {
  local header="$1" status=0
  shift
  echo "==> $header"
  "$@" || status=$?
  if [[ $status -ne 0 ]]; then
    echo "lint.sh: failed ($status): $header" >&2
    exit "$status"
  fi
}

# The check's self-test (its unittest report only when it fails), then the check.
architecture() {
  local out
  out="$("$PYTHON" scripts/check-architecture.py --self-test 2>&1)" || {
    printf '%s\n' "$out" >&2
    echo "lint.sh: scripts/check-architecture.py --self-test failed" >&2
    return 1
  }
  "$PYTHON" scripts/check-architecture.py
}

shellcheck_scripts() {
  ensure_shellcheck || return 1
  shellcheck -x "$@"
}

ruff_check() {
  local venv="$cache/venv-lint"
  pinned_venv "$venv" tests/lint/requirements.txt "$PYTHON" || return 1
  # Its cache beside the environment, not in the work tree.
  RUFF_CACHE_DIR="$cache/ruff-cache" "$venv/bin/ruff" check --quiet
}

start=$SECONDS
mapfile -t scripts < <(shell_scripts)
if [[ ${#scripts[@]} -eq 0 ]]; then
  echo "lint.sh: no shell scripts found" >&2
  exit 1
fi

step "cargo fmt --all -- --check" cargo fmt --all -- --check
step "scripts/check-architecture.py (its self-test, then docs/architecture.md against cargo metadata)" architecture
step "shellcheck -x on ${#scripts[@]} scripts" shellcheck_scripts "${scripts[@]}"
step "ruff check (ruff $(sed -n 's/^ruff==//p' tests/lint/requirements.txt), ruff.toml)" ruff_check
echo "==> lint passed in $((SECONDS - start)) s"
