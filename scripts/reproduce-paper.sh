#!/usr/bin/env bash
# Regenerates every number and picture in docs/paper-reproduction.md:
#   1. `quadsim compare` on config/scenarios/paper.yaml, all three controllers
#      (release build), full output in out/paper/ (git-ignored: CSVs, PNGs, JSON);
#   2. the five figures copied to docs/img/paper/, metrics.json to
#      docs/paper-metrics.json;
#   3. the metrics table and the claims table written between the GENERATED
#      markers of docs/paper-reproduction.md (examples/paper_report.rs).
# Usage: scripts/reproduce-paper.sh   (from anywhere; CARGO_TARGET_DIR is honoured)
# Deterministic: a rerun changes nothing but the wall_time_s figures.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

scenario=config/scenarios/paper.yaml
out=out/paper
doc=docs/paper-reproduction.md

cargo run --release --locked -q -p quadsim --bin quadsim -- \
  compare --scenario "$scenario" --out "$out"

mkdir -p docs/img/paper
for figure in position attitude trajectory error inputs; do
  cp "$out/$figure.png" "docs/img/paper/$figure.png"
done
cp "$out/metrics.json" docs/paper-metrics.json

cargo run --release --locked -q -p quadsim --example paper_report -- "$scenario" "$out" "$doc"
