#!/usr/bin/env bash
# Triage against replay: a 15-minute synthetic recording (about 450 tracks) converted to
# MCAP, replayed and triaged through the shipped 3D-A model in the same run. Prints both
# times, their ratio (the floor: triage at most 1.5x replay) and the output sizes.
# usage: benches/triage.sh [MODEL_DIR]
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
/usr/bin/time -f "%e %M" -o "$work/replay.time" "$roundview" --quiet replay "$work/02.mcap" --model "$model" -o "$work/02.rrd" > /dev/null
/usr/bin/time -f "%e %M" -o "$work/triage.time" "$roundview" --quiet triage "$work/02.mcap" --model "$model" -o "$work/triage" > "$work/triage.out"
read -r replay_s replay_kb < "$work/replay.time"
read -r triage_s triage_kb < "$work/triage.time"
head -1 "$work/triage.out"
echo "replay: ${replay_s} s, peak $((replay_kb / 1024)) MB"
echo "triage: ${triage_s} s, peak $((triage_kb / 1024)) MB"
echo "triage / replay: $(echo "$triage_s / $replay_s" | bc -l | cut -c1-5)x"
echo "worst.rrd: $(($(stat -c %s "$work/triage/worst.rrd") / 1000000)) MB, metrics.parquet: $(($(stat -c %s "$work/triage/metrics.parquet") / 1000)) kB"
