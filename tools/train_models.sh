#!/usr/bin/env bash
# Trains the four shipped variants on the synthetic training set (tools/make_training_set.sh)
# and evaluates them together. Each epoch sees at most MAX_SAMPLES training samples, drawn anew
# every epoch; 0 (the default, as the shipped models) means every training sample (about
# 490,000). The shipped models use 5 MSE epochs, as the method, then 40 NLL epochs instead
# of its 3, the last 5 of them at a tenth of the learning rate (DECAY_EPOCHS): on this set the
# validation loss was still falling after 3, 10 and 20 NLL epochs, and the lower rate at the
# end helped 3D-A (validation loss falling with its RMSE) while 3D's validation loss rose
# steeply (its best epoch stays an earlier one, though its later means are better); the best
# epoch on validation is kept either way. The shipped 3D and 3D-A are this script's run on the
# current set; 2D and 3D-M are older (the same run on an older set, then a warm start,
# `train --init-from`, for 5 NLL epochs at 1e-4 each time the simulator's traffic changed;
# their command.txt lists every run). About 55 minutes
# per model here with JOBS=2, which trains two variants side by side, one core each.
# The test-split figures use 20,000 (per model) and 30,000 (the table) evenly spaced test samples.
# OUT (default assets/models) is where the model folders go: train elsewhere and copy them
# over once done, so that the shipped models stay usable meanwhile.
# usage: [VARIANTS="3d-a 3d-m 3d 2d"] [JOBS=1] [MSE_EPOCHS=5] [NLL_EPOCHS=40] [DECAY_EPOCHS=5] \
#        [OUT=assets/models] tools/train_models.sh DATASET_DIR [MAX_SAMPLES]
set -euo pipefail
data="${1:?usage: tools/train_models.sh DATASET_DIR [MAX_SAMPLES]}"
max="${2:-0}"
out="${OUT:-assets/models}"
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
roundview="$CARGO_TARGET_DIR/release/roundview"
jobs="${JOBS:-1}"
if [ "$jobs" -gt 1 ]; then export RAYON_NUM_THREADS=1; fi
printf '%s\n' ${VARIANTS:-3d-a 3d-m 3d 2d} | xargs -P "$jobs" -I{} \
  "$roundview" --quiet train "$data" --variant {} --max-samples-per-epoch "$max" \
  --mse-epochs "${MSE_EPOCHS:-5}" --nll-epochs "${NLL_EPOCHS:-40}" \
  --decay-epochs "${DECAY_EPOCHS:-5}" -o "$out/{}"
"$roundview" eval "$data" --max-samples 30000 --models "$out/2d,$out/3d,$out/3d-m,$out/3d-a" --json="$out/eval.json"
