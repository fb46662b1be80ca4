#!/usr/bin/env bash
# Converting a whole dataset folder: 24 fifteen-minute recordings (about 6 M rows, made by
# tools/make_real_shaped_dataset.sh) against one of them converted alone, in the same run.
# Three rounds of one recording alone, the same recording alone on one core (taskset), then
# the folder, then every recording of the folder alone twice; prints every time and the ratios
# of the best of each: the folder time against single-recording time x 24 / cores (the
# issue's floor: at most 1.3), against the recordings' own times / cores, against their
# processor time (user + system) / cores (what the folder could take at best with the same
# work: one conversion alone already keeps both cores partly busy, which the first ratio
# counts against the folder), and against the one-core time; each round's ratio, and the
# peak memory of the folder runs (floor: under 1.5 GB).
# usage: benches/convert_folder.sh [DATASET_DIR]   (made in a scratch folder when not given)
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=benches/common/prelude.sh
source benches/common/prelude.sh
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
single_one_core() {
  /usr/bin/time -f "%e %M" -o "$work/single1.time" taskset -c 0 "$roundview" --quiet convert "$dataset/data/02_tracks.csv" -o "$work/single1.mcap" >/dev/null
  read -r s _ < "$work/single1.time"; echo "$s"
}
folder() {
  rm -rf "$work/mcaps"
  /usr/bin/time -f "%e %M %U %S" -o "$work/folder.time" "$roundview" --quiet convert "$dataset" -o "$work/mcaps" >/dev/null
  cat "$work/folder.time"
}
# Three rounds, each one recording alone (on all cores, then on one) then the folder; the
# floor compares the best of each.
singles=(); ones=(); folders=(); peaks=(); folder_cpus=()
for round in 1 2 3; do
  singles+=("$(single)")
  ones+=("$(single_one_core)")
  read -r folder_s folder_kb folder_u folder_sys <<< "$(folder)"
  folders+=("$folder_s"); peaks+=("$folder_kb")
  folder_cpus+=("$(echo "$folder_u + $folder_sys" | bc -l)")
done
# Every recording of the folder alone, twice, the faster of the two kept for each: the
# recordings differ in length and traffic (09 of the synthetic folder has three times 02's
# rows), so the sum of their own times is the folder's single-recording time x 24. Their
# processor time (user + system) as well: one conversion alone keeps both cores partly busy,
# so the folder, which has every core to itself, can take no less than the recordings'
# processor time / cores unless it does less work than they do.
each_alone=0; each_cpu=0
for tracks in "$dataset"/data/*_tracks.csv; do
  best_e=""; best_cpu=""
  for _ in 1 2; do
    /usr/bin/time -f "%e %U %S" -o "$work/each.time" "$roundview" --quiet convert "$tracks" -o "$work/each.mcap" >/dev/null
    read -r e u s < "$work/each.time"
    if [ -z "$best_e" ] || [ "$(echo "$e < $best_e" | bc -l)" = 1 ]; then
      best_e="$e"; best_cpu=$(echo "$u + $s" | bc -l)
    fi
  done
  each_alone=$(echo "$each_alone + $best_e" | bc -l)
  each_cpu=$(echo "$each_cpu + $best_cpu" | bc -l)
done
best() { printf '%s\n' "$@" | sort -g | head -1; }
single_s=$(best "${singles[@]}"); one_s=$(best "${ones[@]}"); folder_s=$(best "${folders[@]}")
peak_kb=$(printf '%s\n' "${peaks[@]}" | sort -g | tail -1)
echo "dataset: 24 recordings, $rows rows, $cores cores"
echo "one recording alone (3 runs): ${singles[*]} s"
echo "one recording on one core:    ${ones[*]} s"
echo "the folder (3 runs):          ${folders[*]} s"
echo "the folder's processor time:  ${folder_cpus[*]} s (user + system)"
printf 'best: one recording %.2f s, the folder %.2f s (%.2f s per recording)\n' "$single_s" "$folder_s" "$(echo "$folder_s / 24" | bc -l)"
printf 'folder / (single x 24 / cores): %.2fx (floor: at most 1.3x)\n' "$(echo "$folder_s / ($single_s * 24 / $cores)" | bc -l)"
printf 'folder / (single on one core x 24 / cores): %.2fx (the cores'"'"' use)\n' "$(echo "$folder_s / ($one_s * 24 / $cores)" | bc -l)"
printf 'every recording alone: %.2f s in all; folder / (that / cores): %.2fx (the floor with each recording'"'"'s own time)\n' "$each_alone" "$(echo "$folder_s / ($each_alone / $cores)" | bc -l)"
printf 'every recording alone: %.2f s of processor time (%.2f cores busy on average); folder / (that / cores): %.2fx (the floor restated: how close the folder comes to all cores busy with the same work)\n' "$each_cpu" "$(echo "$each_cpu / $each_alone" | bc -l)" "$(echo "$folder_s / ($each_cpu / $cores)" | bc -l)"
for i in 0 1 2; do
  printf '  round %d: %.2fx\n' "$((i + 1))" "$(echo "${folders[$i]} / (${singles[$i]} * 24 / $cores)" | bc -l)"
done
printf 'folder / (single x 24):         %.2fx (what running them one after another would take)\n' "$(echo "$folder_s / ($single_s * 24)" | bc -l)"
echo "peak memory of the folder runs: at most $((peak_kb / 1024)) MB (floor: under 1536 MB)"
echo "MCAP: $(du -sm "$work/mcaps" | cut -f1) MB for the 24 recordings"
