# shellcheck shell=bash
# Sourced (not run) by the scripts that keep a pinned virtual environment in the
# work tree: tests/crosscheck/run.sh and tests/harness/setup_env.sh.
#
#   pinned_venv VENV REQUIREMENTS PYTHON [extra pip install arguments]
#
# Creates VENV with exactly the pins of REQUIREMENTS, or re-creates it when the
# pins or the interpreter that built it changed: the environment is keyed on a
# hash of both, kept in VENV/.requirements-sha256 and written only after pip has
# succeeded, so an interrupted install is redone on the next call. Installs wheels
# only and resolves no dependencies (the file must list the whole closure); the
# extra arguments go to pip, e.g. --no-binary=NAME for a package with no wheel.
# Progress and errors go to stderr; messages are prefixed with the calling
# script's name. Returns non-zero on any failure (each step is checked here, as a
# caller's `set -e` does not reach into a function called from `if` or `||`).

#   VENV="$(venv_dir NAME [OVERRIDE])"
#
# The environment's folder: OVERRIDE when given and not empty, else
# ${XDG_CACHE_HOME:-$HOME/.cache}/quadrotor/venv-NAME; its parent is created.
venv_dir() {
  local dir="${2:-${XDG_CACHE_HOME:-$HOME/.cache}/quadrotor/venv-$1}"
  mkdir -p "$(dirname "$dir")" || return 1
  echo "$dir"
}

pinned_venv() {
    local venv="$1" requirements="$2" python="$3"
    shift 3
    local me="${0##*/}" stamp="$venv/.requirements-sha256" want have=""
    want="$(
        {
            cat "$requirements"
            "$python" -c 'import sys; print(sys.executable, sys.version)'
        } | sha256sum | cut -d' ' -f1
    )" || {
        echo "$me: cannot hash $requirements and $python" >&2
        return 1
    }
    if [[ -x "$venv/bin/python" && -f "$stamp" ]]; then
        have="$(cat "$stamp")"
    fi
    if [[ "$have" == "$want" ]]; then
        return 0
    fi
    echo "$me: creating $venv" >&2
    rm -rf "$venv" || return 1
    if ! "$python" -m venv "$venv"; then
        echo "$me: '$python -m venv' failed (on Debian: apt-get install python3-venv)" >&2
        return 1
    fi
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
        --no-deps --only-binary=:all: "$@" -r "$requirements" >&2 || {
        echo "$me: installing $requirements into $venv failed" >&2
        return 1
    }
    echo "$want" >"$stamp"
}
