#!/usr/bin/env bash
# The main job: the three ROS 2 nodes (plant, controller, reference) fly a
# scenario over DDS in lock-step, once per controller; prints the tracking
# figures and writes the same outputs as `quadsim compare`: each plant writes
# DIR/<controller>/ (metrics.json, <controller>.csv, node logs), then
# `quadsim report` writes DIR/metrics.json for all of them, DIR/metrics.md and the
# PNG plots with the controllers overlaid.
#
# Usage: scripts/fly-dds.sh [--scenario FILE] [--controllers a,b,c] [--out DIR] [--realtime] [--mcap]
#   defaults: config/scenarios/paper.yaml, pid,backstepping,integral_backstepping, out/dds
#   --mcap: the recorder node also writes each flight to DIR/<controller>/flight.mcap
#           (`quadsim replay` re-flies it; docs/nodes.md, Recording and replay)
# Environment: ROS_DOMAIN_ID (default: one of 1..9 from the process id, outside
# the tests' domains).
# Ctrl-C stops every node this script started.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

scenario=config/scenarios/paper.yaml
controllers=pid,backstepping,integral_backstepping
out=out/dds
timing=lockstep
mcap=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --scenario) scenario="$2"; shift 2 ;;
    --controllers) controllers="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --realtime) timing=realtime; shift ;;
    --mcap) mcap=1; shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "fly-dds.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
[[ -f "$scenario" ]] || { echo "fly-dds.sh: no scenario file $scenario" >&2; exit 2; }
# A domain of its own unless one is given: 1..9, outside every test's range
# (docs/ci.md, "Domains"), so that a flight by hand never meets a test run.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( $$ % 9 + 1 ))}"

echo "==> building the nodes and quadsim (release)"
# shellcheck source=scripts/lib/release-build.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib/release-build.sh"
CARGO_TERM_QUIET=true release_build
bin="$(release_bin_dir)"

trap 'stop_nodes' EXIT
trap 'echo; echo "fly-dds.sh: interrupted, stopping the nodes"; stop_nodes; exit 130' INT TERM

mkdir -p "$out"
IFS=',' read -r -a list <<<"$controllers"
for controller in "${list[@]}"; do
  dir="$out/$controller"
  rm -rf "$dir"; mkdir -p "$dir"
  echo "==> $controller: plant, controller and reference on ROS_DOMAIN_ID=$ROS_DOMAIN_ID ($timing)"
  recorder=""
  if [[ $mcap -eq 1 ]]; then
    "$bin/recorder" --ros-args -p "output:=$dir/flight.mcap" >"$dir/recorder.log" 2>&1 & recorder=$!
    node_pids+=("$recorder")
  fi
  "$bin/reference" --ros-args -p "scenario_file:=$scenario" >"$dir/reference.log" 2>&1 & node_pids+=($!)
  "$bin/plant" --ros-args -p "scenario_file:=$scenario" -p "timing_mode:=$timing" \
      -p "output_dir:=$dir" -p "run_label:=$controller" >"$dir/plant.out" 2>"$dir/plant.log" &
  plant=$!
  node_pids+=("$plant")
  if [[ -n "$recorder" ]]; then
    # The recorder and the plant find each other before the first step: a
    # lock-step plant does not step before its controller answers.
    sleep 3
  fi
  "$bin/controller" --ros-args -p "scenario_file:=$scenario" -p "controller_type:=$controller" >"$dir/controller.log" 2>&1 & node_pids+=($!)
  status=0
  wait "$plant" || status=$?
  grep -E '^plant: (.* steps in|closed-loop|rejected|tracking)' "$dir/plant.out" || true
  if [[ -n "$recorder" ]]; then
    kill -INT "$recorder" 2>/dev/null || true
    wait "$recorder" 2>/dev/null || true
    grep -E '^recorder: wrote' "$dir/recorder.log" || echo "fly-dds.sh: the recorder wrote nothing; see $dir/recorder.log" >&2
  fi
  stop_nodes
  if [[ $status -ne 0 ]]; then
    echo "fly-dds.sh: the plant failed ($status); its log:" >&2
    tail -n 20 "$dir/plant.log" >&2
    exit 1
  fi
done

echo "==> tracking figures (computed by the plant from the odometry and the received references)"
# Only the controllers flown now: a directory left from an earlier run is not reported.
"$bin/quadsim" report --scenario "$scenario" --controllers "$controllers" --out "$out"
