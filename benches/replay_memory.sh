#!/usr/bin/env bash
# Replay's peak memory against the recording's length (issue 19: a replay is bounded by its
# window, so the hour within 1.2x of the quarter hour). Synthesises seed 7 for 15 and for 60
# minutes (the hour begins with the quarter hour; its last quarter is busier), converts both,
# then replays the quarter hour, the hour and the hour's last quarter (`--from-s 2700`, the
# same length as the first at the hour's own density) RUNS times each, alternating, through
# the shipped 3D-A model. Prints every run's peak RSS and time, the medians, and the ratios
# of the medians. Run it on an otherwise idle machine: a busy one lets the file writer fall
# behind, and the queues in front of it hold more.
# usage: [RUNS=3] benches/replay_memory.sh [MODEL_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
model="${1:-assets/models/3d-a}"
runs="${RUNS:-3}"
# shellcheck source=benches/common/prelude.sh
source benches/common/prelude.sh
for minutes in 15 60; do
  "$roundview" --quiet synth --minutes "$minutes" --seed 7 -o "$work/s$minutes" >/dev/null
  "$roundview" --quiet convert "$work/s$minutes" -o "$work/s$minutes.mcap" >/dev/null
done
# name, input, extra options
cases=("quarter-hour s15.mcap" "hour s60.mcap" "busiest-quarter s60.mcap --from-s 2700")
for run in $(seq "$runs"); do
  for case in "${cases[@]}"; do
    read -r name input extra <<<"$case"
    # shellcheck disable=SC2086 # $extra is two words or none
    /usr/bin/time -f "%M %e" -o "$work/time" "$roundview" --quiet replay "$work/$input" \
      --model "$model" $extra -o "$work/x.rrd" >/dev/null
    read -r kb s < "$work/time"
    echo "$name run $run: peak $((kb / 1024)) MB, $s s"
    echo "$kb" >> "$work/$name.kb"
  done
done
median() { sort -n "$1" | awk '{v[NR] = $1} END {print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}'; }
quarter=$(median "$work/quarter-hour.kb")
hour=$(median "$work/hour.kb")
busiest=$(median "$work/busiest-quarter.kb")
mb() { echo "$1 / 1024" | bc -l | xargs printf "%.1f"; }
echo "medians: quarter hour $(mb "$quarter") MB, hour $(mb "$hour") MB, busiest quarter $(mb "$busiest") MB"
echo "hour / quarter hour: $(echo "$hour / $quarter" | bc -l | xargs printf "%.3f")x (floor 1.2x)"
echo "hour / its busiest quarter: $(echo "$hour / $busiest" | bc -l | xargs printf "%.3f")x"
