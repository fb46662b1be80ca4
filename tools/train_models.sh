#!/usr/bin/env bash
# Trains the four shipped variants on the synthetic training set (tools/make_training_set.sh)
# and evaluates them together. Each epoch sees at most MAX_SAMPLES training samples, drawn anew
# every epoch; 0 (the default, as the shipped models) means every training sample: the method's
# 5 + 3 full epochs of the 475,519 training samples, about 20 minutes per model here (about
# 3,000 samples/s on one core of this machine; two variants can train side by side with
# RAYON_NUM_THREADS=1).
# The test-split figures use 20,000 (per model) and 30,000 (the table) evenly spaced test samples.
# usage: [VARIANTS="3d-a 3d-m 3d 2d"] tools/train_models.sh DATASET_DIR [MAX_SAMPLES]
set -euo pipefail
data="${1:?usage: tools/train_models.sh DATASET_DIR [MAX_SAMPLES]}"
max="${2:-0}"
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
roundview="$CARGO_TARGET_DIR/release/roundview"
for variant in ${VARIANTS:-3d-a 3d-m 3d 2d}; do
  "$roundview" --quiet train --data "$data" --variant "$variant" --max-samples-per-epoch "$max" --out "assets/models/$variant"
done
"$roundview" eval --data "$data" --max-samples 30000 --models assets/models/2d,assets/models/3d,assets/models/3d-m,assets/models/3d-a --json assets/models/eval.json
