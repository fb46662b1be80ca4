#!/usr/bin/env bash
# The out-of-distribution test sets of issue 20: one 15-minute recording per configuration in
# tools/ood/ (a driver population, flows, lane geometry, lane habits or a tracker that no
# training recording has), each on top of the simulator's defaults (its per-recording
# variation included) with seeds that training never uses (3000 + the recording id). All go
# into one dataset folder, recordings 40.. in the order below; `roundview eval DATA
# --ood-data OUT_DIR` reports them beside the in-distribution test split, and `--recordings
# 40` (etc.) on OUT_DIR evaluates one of them alone.
# usage: tools/make_ood_sets.sh OUT_DIR [MINUTES]   (default 15 minutes each)
set -euo pipefail
out="${1:?usage: tools/make_ood_sets.sh OUT_DIR [MINUTES]}"
minutes="${2:-15}"
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
roundview="$CARGO_TARGET_DIR/release/roundview"
id=40
for name in drivers-brisk drivers-cautious flows lane-geometry lane-habits tracker-noise; do
  "$roundview" --quiet synth --config "tools/ood/$name.toml" --minutes "$minutes" \
    --seed $((3000 + id)) --recording-id "$id" -o "$out" >/dev/null &
  echo "recording $id: $name"
  id=$((id + 1))
  while [ "$(jobs -r | wc -l)" -ge "$(nproc)" ]; do wait -n; done
done
wait
echo "wrote the out-of-distribution recordings to $out/data"
