#!/usr/bin/env bash
# Trains the four shipped variants from scratch on the synthetic training set
# (tools/make_training_set.sh) and evaluates them together, in distribution and, with OOD set
# to a folder from tools/make_ood_sets.sh, out of distribution. Each epoch sees MAX_SAMPLES
# training samples (default 120,000 of about 430,000), drawn anew every epoch; 0 means every
# training sample. 5 MSE epochs, as the method, then 20 NLL epochs instead of its 3, the last
# 3 of them at a tenth of the learning rate (DECAY_EPOCHS), the epoch of lowest validation
# loss kept (the method's rule). SEED is the training seed (the initialisation and the draws
# of samples). About 25 minutes per pair of models here with JOBS=2, which trains two variants
# side by side, one core each. The figures use 20,000 evenly spaced samples per set.
# The shipped models are not this script's output at these defaults: they are longer
# from-scratch runs (45 epochs of every sample) warm-started on each regenerated training
# set (`train --init-from`; each model's command.txt lists its chain). At the defaults here
# 3D-A-W scored 4.59 m and 3D 4.17 m at 4 s on the randomised set's test split (README).
# OUT (default assets/models) is where the model folders go: train elsewhere and copy them
# over once done, so that the shipped models stay usable meanwhile.
# usage: [VARIANTS="3d-a 3d-m 3d 2d"] [JOBS=1] [SEED=1] [MSE_EPOCHS=5] [NLL_EPOCHS=20] \
#        [DECAY_EPOCHS=3] [OUT=assets/models] [OOD=DIR] tools/train_models.sh DATASET_DIR [MAX_SAMPLES]
set -euo pipefail
data="${1:?usage: tools/train_models.sh DATASET_DIR [MAX_SAMPLES]}"
max="${2:-120000}"
out="${OUT:-assets/models}"
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
roundview="$CARGO_TARGET_DIR/release/roundview"
jobs="${JOBS:-1}"
if [ "$jobs" -gt 1 ]; then export RAYON_NUM_THREADS=1; fi
printf '%s\n' ${VARIANTS:-3d-a 3d-m 3d 2d} | xargs -P "$jobs" -I{} \
  "$roundview" --quiet train "$data" --variant {} --seed "${SEED:-1}" \
  --max-samples-per-epoch "$max" --mse-epochs "${MSE_EPOCHS:-5}" \
  --nll-epochs "${NLL_EPOCHS:-20}" --decay-epochs "${DECAY_EPOCHS:-3}" -o "$out/{}"
ood=()
if [ -n "${OOD:-}" ]; then ood=(--ood-data "$OOD"); fi
"$roundview" eval "$data" --max-samples 20000 --models "$out/2d,$out/3d,$out/3d-m,$out/3d-a" \
  --compare 3D-A-W,3D "${ood[@]}" --json="$out/eval.json"
