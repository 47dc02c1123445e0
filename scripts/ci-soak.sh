#!/usr/bin/env bash
# Clean-clone CI runs in a row with a load beside them, as CI's load targets
# ask (docs/ci.md, "No test fails by chance"): two CPU hogs (`yes >/dev/null`),
# or an unrelated lock-step flight of the nodes on a domain of its own, flown
# again and again.
#
#   scripts/ci-soak.sh [--runs N] [--beside hogs|flight|none] [--table FILE]
#
#   --runs N      how many runs in a row (default 5)
#   --beside      what runs beside them (default hogs); `flight` flies
#                 scripts/fly-dds.sh --controllers pid on ROS_DOMAIN_ID=7
#                 (outside every test's domains) with this checkout's release
#                 binaries, over and over
#   --table FILE  the table of runs (default target/ci-soak.tsv): start time,
#                 load, commit, verdict, seconds, the run's log file
#
# Each run clones this checkout's HEAD into a temporary directory and runs
# `CI=true bash .ci/run` there (so the persistent CI checkout and its target
# directory are used as CI uses them). What the script starts beside the runs
# is stopped when it ends, also on Ctrl-C. Exits 1 if any run failed.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
me="${0##*/}"

runs=5
beside=hogs
table=target/ci-soak.tsv
while [[ $# -gt 0 ]]; do
  case "$1" in
    --runs) runs="${2:-}"; shift 2 ;;
    --beside) beside="${2:-}"; shift 2 ;;
    --table) table="${2:-}"; shift 2 ;;
    -h | --help) sed -n '2,20p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "$me: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ "$runs" =~ ^[1-9][0-9]*$ ]] || { echo "$me: --runs wants a positive whole number, not '$runs'" >&2; exit 2; }
case "$beside" in
  hogs | flight | none) ;;
  *) echo "$me: --beside is hogs, flight or none, not '$beside'" >&2; exit 2 ;;
esac
if [[ -n "$(git status --porcelain)" ]]; then
  echo "$me: warning: uncommitted changes are not tested: the runs clone HEAD" >&2
fi

commit="$(git rev-parse --short HEAD)"
work="$(mktemp -d "${TMPDIR:-/tmp}/ci-soak.XXXXXX")"
load_pgids=()

stop_load() {
  local pgid
  for pgid in "${load_pgids[@]}"; do
    kill -TERM -- "-$pgid" 2>/dev/null || true
  done
  load_pgids=()
}
trap 'stop_load' EXIT
trap 'echo "$me: interrupted"; stop_load; exit 130' INT TERM

# Each load in a process group of its own (job control on while it starts), so
# that stopping the group stops all of it.
start_load() {
  set -m
  case "$beside" in
    hogs)
      (yes >/dev/null & yes >/dev/null & wait) &
      load_pgids+=("$!")
      ;;
    flight)
      # shellcheck source=scripts/lib/release-build.sh
      source "$repo/scripts/lib/release-build.sh"
      CARGO_TERM_QUIET=true release_build
      (
        while :; do
          if ROS_DOMAIN_ID=7 "$repo/scripts/fly-dds.sh" --controllers pid --out "$work/beside" \
            >"$work/beside.log" 2>&1; then
            echo flown >>"$work/beside-flights"
          else
            echo "$me: the flight beside failed: $work/beside.log" >&2
          fi
        done
      ) &
      load_pgids+=("$!")
      ;;
    none) ;;
  esac
  set +m
}

mkdir -p "$(dirname "$table")"
[[ -f "$table" ]] || printf 'started\tbeside\tcommit\tverdict\tseconds\tlog\n' >"$table"
echo "$me: $runs clean-clone CI run(s) of $commit with '$beside' beside them; table in $table"
start_load
failed=0
for ((run = 1; run <= runs; run++)); do
  clone="$work/run-$run/main"
  log="$work/run-$run.log"
  git clone -q "$repo" "$clone"
  started="$(date -u +%FT%TZ)"
  begin=$SECONDS
  if (cd "$clone" && CI=true bash .ci/run) >"$log" 2>&1; then
    verdict=passed
  else
    verdict=failed
    failed=1
  fi
  seconds=$((SECONDS - begin))
  printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$started" "$beside" "$commit" "$verdict" "$seconds" "$log" >>"$table"
  echo "$me: run $run of $runs: $verdict in $seconds s ($log)"
  rm -rf "$work/run-$run"
done
stop_load
if [[ "$beside" == flight ]]; then
  echo "$me: $(wc -l <"$work/beside-flights" 2>/dev/null || echo 0) flight(s) flown beside the runs"
fi
exit "$failed"
