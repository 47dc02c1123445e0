#!/usr/bin/env bash
# The batch benchmark of docs/benchmarks.md: the 1,000-flight Monte-Carlo sweep
# (60 s at 1 kHz each) flown by `quadsim batch` on all cores and on one, and the
# same sweep with a tenth of the draws (100 flights, statistics and plots too) to
# show that memory does not grow with the number of flights. Prints wall time,
# CPU time and peak memory (GNU time) of each run.
#
#   scripts/bench-batch.sh [OUT_DIR]     (default out/bench-batch)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/bench-batch}"
sweep=config/sweeps/paper_monte_carlo.yaml
# The same release build as every other script (one package selection, so
# nothing is rebuilt with other features).
# shellcheck source=scripts/lib/release-build.sh
source scripts/lib/release-build.sh
release_build
bin="$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/release/quadsim"
mkdir -p "$out"
measure() {
    local name="$1" file="$2"
    shift 2
    /usr/bin/time -f "$name: wall %e s, user %U s, sys %S s, max RSS %M KiB" \
        "$bin" batch --sweep "$file" --out "$out/$name" "$@" >/dev/null 2>"$out/$name.log" || {
        cat "$out/$name.log" >&2
        return 1
    }
    grep -E "flights in|wall" "$out/$name.log"
}
echo "==> $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo "==> load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
measure all_cores "$sweep"
measure one_thread "$sweep" --threads 1
# A tenth of the draws, beside the sweep so that its relative paths hold.
tenth="config/sweeps/.bench-tenth.yaml"
trap 'rm -f "$tenth"' EXIT
sed 's/draws: 50/draws: 5/' "$sweep" >"$tenth"
measure tenth "$tenth"
echo "==> load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
# The two whole runs wrote the same files (the thread count changes nothing).
for f in runs.csv summary.json report.md; do
    cmp "$out/all_cores/$f" "$out/one_thread/$f"
done
echo "==> all_cores and one_thread wrote identical runs.csv, summary.json, report.md"
