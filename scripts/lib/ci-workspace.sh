# shellcheck shell=bash
# Sourced (not run) by scripts/test-all.sh.
#
#   ci_workspace_exec REPO [ARGS...]
#
# CI runs the tests on a clean clone, whose target directory is empty: about 19
# minutes of compiling on two cores before the first test. This runs the same
# commit in a persistent checkout instead, whose target directory every clean
# clone on this machine shares:
#
#   ${QUAD_CI_WORKSPACE:-~/.cache/quadrotor/ci}/main   (a git checkout)
#
# Cargo decides what to rebuild from the sources' paths and modification
# times. A persistent checkout keeps both: `git checkout` rewrites only the
# files that differ from the commit checked out before, so those get a new
# time and what depends on them is rebuilt, and everything else is reused.
# (Pointing a fresh clone at a shared target directory would not do: every
# file of a fresh clone is newer than every artifact, and the paths that
# `env!("CARGO_MANIFEST_DIR")` baked into test binaries would name the earlier
# clone.)
#
# `git clean -ffdx` (the target directory aside) leaves exactly the commit's
# files, as a clean clone has them. A lock makes concurrent runs take turns.
# It applies only when the clone is clean (uncommitted changes would not be in
# the commit) and CARGO_TARGET_DIR is unset; QUAD_CI_REUSE=0 runs in place.
# On success this does not return: it execs the checkout's scripts/test-all.sh
# with QUAD_CI_WORKSPACE_ACTIVE=1 and the stage times going to the clone's
# target/test-all-times.tsv. It returns (after saying why) when it does not
# apply, and the caller runs in place.
ci_workspace_exec() {
  local repo="$1"
  shift
  local root="${QUAD_CI_WORKSPACE:-${XDG_CACHE_HOME:-$HOME/.cache}/quadrotor/ci}"
  local ws="$root/main"
  local say="test-all.sh: CI"
  if [[ -n "$(git -C "$repo" status --porcelain 2>/dev/null)" ]]; then
    echo "$say: the tree has uncommitted changes: running in place, with its own target directory" >&2
    return 0
  fi
  local commit
  commit="$(git -C "$repo" rev-parse HEAD)" || return 0
  mkdir -p "$root" || return 0
  # The lock stays held (fd 9 is inherited) for the whole run after the exec.
  exec 9>"$root/lock"
  if ! flock -n 9; then
    echo "$say: another run holds $root/lock: waiting for it" >&2
    flock 9
  fi
  if [[ ! -d "$ws/.git" ]]; then
    git init -q "$ws" || return 0
  fi
  # Run in place rather than on a half-updated checkout.
  if ! git -C "$ws" fetch -q --no-tags "$repo" "+HEAD:refs/ci/clone" ||
    ! git -C "$ws" -c advice.detachedHead=false checkout -q --force --detach "$commit" ||
    ! git -C "$ws" clean -q -ffdx -e /target; then
    echo "$say: could not check $commit out in $ws: running in place" >&2
    exec 9>&-
    return 0
  fi
  mkdir -p "$repo/target"
  echo "$say: testing $commit in $ws, whose target directory clean clones share (QUAD_CI_REUSE=0: in place)" >&2
  export QUAD_CI_WORKSPACE_ACTIVE=1
  export QUAD_STAGE_TIMES="${QUAD_STAGE_TIMES:-$repo/target/test-all-times.tsv}"
  exec bash "$ws/scripts/test-all.sh" "$@"
}
