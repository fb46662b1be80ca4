#!/usr/bin/env bash
# Trains the four shipped variants from scratch on the synthetic training set
# (tools/make_training_set.sh), calibrates each on the validation split and evaluates them
# together, in distribution and, with OOD set to a folder from tools/make_ood_sets.sh, out of
# distribution. At the defaults this is how the shipped models were made (SEED=1; README,
# "Where the models come from"): every epoch sees every training sample (MAX_SAMPLES 0;
# about 430,000), 5 MSE epochs as the method, then 160 NLL epochs instead of its 3, in four
# stages of 40 (NLL_EPOCHS="40 80 120 160"), the last 5 of each stage at a tenth of the
# learning rate (DECAY_EPOCHS), the epoch of lowest validation loss over all 165 kept (the
# method's rule); NLL_EPOCHS=40 is the one-stage schedule of earlier releases. Then
# `calibrate --fit coverage` (CALIBRATE; `none` leaves it out): a deviation scale per step
# under which the most probable mode's 2-sigma ellipse holds 86.5 % of the validation truths.
# SEED is the training seed (the initialisation and the order of the samples). About 20
# minutes per stage and pair of models (80 minutes for the pair, under 3 hours for all four)
# on a 2-core machine with JOBS=2, which trains two variants side by side, one core each.
# The figures use 20,000 evenly spaced samples per set. OUT (default assets/models) is where
# the model folders go: train elsewhere and copy them over once done, so that the shipped
# models stay usable meanwhile.
# usage: [VARIANTS="3d-a 3d-m 3d 2d"] [JOBS=1] [SEED=1] [MSE_EPOCHS=5] \
#        [NLL_EPOCHS="40 80 120 160"] [DECAY_EPOCHS=5] [CALIBRATE=coverage|likelihood|none] \
#        [OUT=assets/models] [OOD=DIR] tools/train_models.sh DATASET_DIR [MAX_SAMPLES]
set -euo pipefail
data="${1:?usage: tools/train_models.sh DATASET_DIR [MAX_SAMPLES]}"
max="${2:-0}"
out="${OUT:-assets/models}"
calibrate="${CALIBRATE:-coverage}"
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
roundview="$CARGO_TARGET_DIR/release/roundview"
jobs="${JOBS:-1}"
if [ "$jobs" -gt 1 ]; then export RAYON_NUM_THREADS=1; fi
variants=$(printf '%s\n' ${VARIANTS:-3d-a 3d-m 3d 2d})
# NLL_EPOCHS may list stages: each stage after the first resumes the model of the one before
# (its checkpoint and optimiser state) and trains on to that many NLL epochs in all, the last
# DECAY_EPOCHS of every stage at the decayed rate; the kept epoch is the best of all of them.
resume=()
for nll in ${NLL_EPOCHS:-40 80 120 160}; do
  echo "$variants" | xargs -P "$jobs" -I{} \
    "$roundview" --quiet train "$data" --variant {} --seed "${SEED:-1}" \
    --max-samples-per-epoch "$max" --mse-epochs "${MSE_EPOCHS:-5}" \
    --nll-epochs "$nll" --decay-epochs "${DECAY_EPOCHS:-5}" "${resume[@]}" -o "$out/{}"
  resume=(--resume)
done
if [ "$calibrate" != none ]; then
  echo "$variants" | xargs -P "$jobs" -I{} \
    "$roundview" --quiet calibrate "$data" --model "$out/{}" --fit "$calibrate"
fi
ood=()
if [ -n "${OOD:-}" ]; then ood=(--ood-data "$OOD"); fi
# The variants trained, evaluated together; the paired comparisons where both rows exist.
has() { echo "$variants" | grep -qx "$1"; }
models=$(for v in 2d 3d 3d-m 3d-a; do if has "$v"; then echo "$out/$v"; fi; done | paste -sd, -)
compare=()
if has 3d-a && has 3d; then compare+=(--compare 3D-A-W,3D); fi
if has 3d-a && has 3d-m; then compare+=(--compare 3D-A-W,3D-M); fi
"$roundview" eval "$data" --max-samples 20000 --models "$models" \
  "${compare[@]}" "${ood[@]}" --json="$out/eval.json"
