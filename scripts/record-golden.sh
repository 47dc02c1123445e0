#!/usr/bin/env bash
# Records the golden recording tests/golden/paper-0.2s-lockstep.mcap: the three
# nodes fly the first 0.2 s of the paper scenario in lock-step with
# integral_backstepping while the `recorder` node writes every topic. CI replays
# it (`quadsim replay ... --max-difference 0`, crates/quadsim/tests/cli.rs): a
# change to the physics, a law, the messages or the recording's format shows as
# a difference. Run this again only when such a change is meant, and say why in
# the commit.
#
# Usage: scripts/record-golden.sh [OUT.mcap]
# Environment: ROS_DOMAIN_ID (default 149, outside the test ranges).
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
out="${1:-tests/golden/paper-0.2s-lockstep.mcap}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-149}"

# shellcheck source=scripts/lib/release-build.sh
source "$repo/scripts/lib/release-build.sh"
CARGO_TERM_QUIET=true release_build
bin="$(release_bin_dir)"

trap 'stop_nodes' EXIT

log="$(mktemp -d)"
"$bin/recorder" --ros-args -p "output:=$out" >"$log/recorder.log" 2>&1 & recorder=$!
node_pids+=("$recorder")
"$bin/plant" --ros-args -p duration_s:=0.2 -p linger_s:=1.0 >"$log/plant.log" 2>&1 & plant=$!
node_pids+=("$plant")
# The recorder and the plant find each other before the first step (the
# lock-step plant waits for its controller).
sleep 3
"$bin/controller" --ros-args -p controller_type:=integral_backstepping >"$log/controller.log" 2>&1 & node_pids+=($!)
"$bin/reference" >"$log/reference.log" 2>&1 & node_pids+=($!)
wait "$plant" || { echo "record-golden.sh: the plant failed; logs in $log" >&2; exit 1; }
kill -INT "$recorder"
wait "$recorder" || { echo "record-golden.sh: the recorder failed; logs in $log" >&2; exit 1; }
stop_nodes
cat "$log/recorder.log"
"$bin/quadsim" replay "$out" --max-difference 0
