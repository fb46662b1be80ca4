#!/usr/bin/env bash
# Replay and triage throughput: a 15-minute synthetic recording (about 450 tracks) converted
# to MCAP, replayed and triaged through the shipped 3D-A model in the same run. Prints the
# replay's real-time factor, both times, their ratio (the floor: triage at most 1.5x replay),
# peak memory and the output sizes.
# usage: benches/triage.sh [MODEL_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
model="${1:-assets/models/3d-a}"
# shellcheck source=benches/common/prelude.sh
source benches/common/prelude.sh
"$roundview" --quiet synth --minutes 15 --seed 7 -o "$work/data" >/dev/null
"$roundview" --quiet convert "$work/data" -o "$work/02.mcap" >/dev/null
/usr/bin/time -f "%e %M" -o "$work/replay.time" "$roundview" --quiet replay "$work/02.mcap" --model "$model" -o "$work/02.rrd" > /dev/null
/usr/bin/time -f "%e %M" -o "$work/triage.time" "$roundview" --quiet triage "$work/02.mcap" --model "$model" -o "$work/triage" > "$work/triage.out"
read -r replay_s replay_kb < "$work/replay.time"
read -r triage_s triage_kb < "$work/triage.time"
head -1 "$work/triage.out"
rrd=$(stat -c %s "$work/02.rrd")
echo "replay: ${replay_s} s for 900 s of traffic ($(echo "900 / $replay_s" | bc -l | cut -c1-5)x real time), peak $((replay_kb / 1024)) MB"
echo ".rrd: $((rrd / 1000000)) MB, $(echo "$rrd / 15 / 1000000" | bc -l | cut -c1-5) MB per recording-minute"
echo "triage: ${triage_s} s, peak $((triage_kb / 1024)) MB"
echo "triage / replay: $(echo "$triage_s / $replay_s" | bc -l | cut -c1-5)x"
echo "worst.rrd: $(($(stat -c %s "$work/triage/worst.rrd") / 1000000)) MB, metrics.parquet: $(($(stat -c %s "$work/triage/metrics.parquet") / 1000)) kB"
