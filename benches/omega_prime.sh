#!/usr/bin/env bash
# roundview convert against omega-prime's LevelX -> MCAP converter (PyPI omega-prime 0.3.7,
# the public tool), on the same 15-minute synthetic recording, in the same run.
# omega-prime writes an empty MCAP for recordings with pedestrian, bus, trailer or
# motorcycle tracks, so both convert a copy without those classes.
#
# usage: benches/omega_prime.sh [OMEGA_VENV]   (default $HOME/.cache/omega-venv, made with
#        python3 -m venv $HOME/.cache/omega-venv && $HOME/.cache/omega-venv/bin/pip install
#        omega-prime==0.3.7 mcap-protobuf-support click "typer<0.16"; omega-prime 0.3.7 does not
#        declare the last three, and fails with the typer of today)
set -euo pipefail
cd "$(dirname "$0")/.."
omega_venv="${1:-$HOME/.cache/omega-venv}"
clients_venv="$HOME/.cache/roundview-venv"
# shellcheck source=benches/common/prelude.sh
source benches/common/prelude.sh
"$roundview" --quiet synth --minutes 15 --seed 7 -o "$work/full" >/dev/null
"$clients_venv/bin/python" benches/keep_classes.py "$work/full/data" "$work/rounD-dataset-v1.0/data" 2 car,van,truck,bicycle
start=$(date +%s.%N)
"$omega_venv/bin/omega-prime" from-lxd "$work/rounD-dataset-v1.0" "$work/omega" >"$work/omega.log" 2>&1 || { cat "$work/omega.log"; exit 1; }
omega=$(echo "$(date +%s.%N) - $start" | bc)
start=$(date +%s.%N)
"$roundview" --quiet convert "$work/rounD-dataset-v1.0/data/02_tracks.csv" -o "$work/roundview.mcap" >/dev/null
ours=$(echo "$(date +%s.%N) - $start" | bc)
printf 'omega-prime from-lxd: %.2f s (%s)\n' "$omega" "$(du -sh "$work/omega" | cut -f1)"
printf 'roundview convert:    %.3f s (%s)\n' "$ours" "$(du -h "$work/roundview.mcap" | cut -f1)"
printf 'roundview is %.0fx faster\n' "$(echo "$omega / $ours" | bc -l)"
