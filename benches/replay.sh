#!/usr/bin/env bash
# Replay throughput: a 15-minute synthetic recording (about 500 tracks) converted to MCAP and
# replayed through the shipped 3D-A model at the default rate (every 4 frames). Prints the
# real-time factor, peak memory and the .rrd size per recording-minute.
# usage: benches/replay.sh [MODEL_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
model="${1:-assets/models/3d-a}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
roundview="$CARGO_TARGET_DIR/release/roundview"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$roundview" --quiet synth --minutes 15 --seed 7 --out "$work/data" >/dev/null
"$roundview" --quiet convert "$work/data" -o "$work/02.mcap" >/dev/null
/usr/bin/time -f "%e %M" -o "$work/time" "$roundview" --quiet replay "$work/02.mcap" --model "$model" -o "$work/02.rrd" > "$work/out"
read -r seconds kb < "$work/time"
bytes=$(stat -c %s "$work/02.rrd")
grep "^replayed" "$work/out"
echo "replay: ${seconds} s for 900 s of traffic: $(echo "900 / $seconds" | bc -l | cut -c1-5)x real time"
echo "peak memory: $((kb / 1024)) MB"
echo ".rrd: $((bytes / 1000000)) MB, $(echo "$bytes / 15 / 1000000" | bc -l | cut -c1-5) MB per recording-minute"
