#!/usr/bin/env bash
# The training set of roundview's shipped models: like the paper's RounD recordings 02..23
# at Neuweiler, 22 synthetic recordings of 15 minutes, each with its own seed.
# usage: tools/make_training_set.sh OUT_DIR     (writes OUT_DIR/data/02_*.csv ... 23_*)
set -euo pipefail
out="${1:?usage: tools/make_training_set.sh OUT_DIR}"
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
for id in $(seq 2 23); do
  "$CARGO_TARGET_DIR/release/roundview" --quiet synth --minutes 15 --seed $((1000 + id)) --recording-id "$id" -o "$out"
done
