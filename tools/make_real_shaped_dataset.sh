#!/usr/bin/env bash
# A synthetic dataset folder shaped like the real rounD-dataset-v1.0: recordings 00..23,
# 00 labelled location 1 (Kackertstrasse), 01 location 2 (Thiergarten), 02..23 location 0
# (Neuweiler), as in ROUND_FORMAT.md. All are simulated at Neuweiler (roundview has no site
# for the other two); only their recordingMeta's locationId says otherwise, which is what
# the location-aware commands read. Never real data; do not commit the output.
# usage: tools/make_real_shaped_dataset.sh OUT_DIR [MINUTES]   (default 15 minutes each)
set -euo pipefail
out="${1:?usage: tools/make_real_shaped_dataset.sh OUT_DIR [MINUTES]}"
minutes="${2:-15}"
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
roundview="$CARGO_TARGET_DIR/release/roundview"
jobs="$(nproc)"
for id in $(seq 0 23); do
  "$roundview" --quiet synth --minutes "$minutes" --seed $((2000 + id)) --recording-id "$id" -o "$out" >/dev/null &
  while [ "$(jobs -r | wc -l)" -ge "$jobs" ]; do wait -n; done
done
wait
# locationId is the second field of the recordingMeta row (line 2).
sed -i '2s/^\([0-9]*\),[0-9]*,/\1,1,/' "$out/data/00_recordingMeta.csv"
sed -i '2s/^\([0-9]*\),[0-9]*,/\1,2,/' "$out/data/01_recordingMeta.csv"
echo "wrote 24 recordings of $minutes minutes to $out/data (00 at location 1, 01 at location 2)"
