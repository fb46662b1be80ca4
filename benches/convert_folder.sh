#!/usr/bin/env bash
# Converting a whole dataset folder: 24 fifteen-minute recordings (about 6 M rows, made by
# tools/make_real_shaped_dataset.sh) against one of them converted alone, in the same run.
# Prints the time per recording both ways, the floor's ratio (folder time against
# single-recording time x 24 / cores: at most 1.3) and the peak memory of the folder run
# (floor: under 1.5 GB).
# usage: benches/convert_folder.sh [DATASET_DIR]   (made in a scratch folder when not given)
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
roundview="$CARGO_TARGET_DIR/release/roundview"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
dataset="${1:-}"
if [ -z "$dataset" ]; then
  dataset="$work/rounD-dataset-v1.0"
  tools/make_real_shaped_dataset.sh "$dataset" 15 >/dev/null
fi
cores="$(nproc)"
rows=$(( $(cat "$dataset"/data/*_tracks.csv | wc -l) - 24 ))
single() {
  /usr/bin/time -f "%e %M" -o "$work/single.time" "$roundview" --quiet convert "$dataset/data/02_tracks.csv" -o "$work/single.mcap" >/dev/null
  read -r s _ < "$work/single.time"; echo "$s"
}
folder() {
  rm -rf "$work/mcaps"
  /usr/bin/time -f "%e %M" -o "$work/folder.time" "$roundview" --quiet convert "$dataset" -o "$work/mcaps" >/dev/null
  cat "$work/folder.time"
}
# Alternate: single, folder, single (the mean of the two singles is the baseline).
s1=$(single); read -r folder_s folder_kb <<< "$(folder)"; s2=$(single)
single_s=$(echo "($s1 + $s2) / 2" | bc -l)
echo "dataset: 24 recordings, $rows rows, $cores cores"
printf 'one recording alone:      %.2f s (%.2f and %.2f)\n' "$single_s" "$s1" "$s2"
printf 'the folder:               %.2f s, %.2f s per recording\n' "$folder_s" "$(echo "$folder_s / 24" | bc -l)"
printf 'folder / (single x 24 / cores): %.2fx (floor: at most 1.3x)\n' "$(echo "$folder_s / ($single_s * 24 / $cores)" | bc -l)"
printf 'folder / (single x 24):         %.2fx (what running them one after another would take)\n' "$(echo "$folder_s / ($single_s * 24)" | bc -l)"
echo "peak memory of the folder run: $((folder_kb / 1024)) MB (floor: under 1536 MB)"
echo "MCAP: $(du -sm "$work/mcaps" | cut -f1) MB for 24 x 15 minutes"
