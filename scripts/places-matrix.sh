#!/usr/bin/env bash
# The levers of docs/places.md, each alone and combined, on configs/harder.toml over the grid of
# configs/places-grid.toml (2 settings x 3 seeds): one sweep folder per lever under OUT, then
# every split's curves, each sweep's report and one table across the levers (OUT/LEVERS.md).
# Resumable: the same command carries on where it stopped (finished runs are skipped).
#   scripts/places-matrix.sh [--out DIR] [--parallel P] [--grid FILE] [LEVER]...
# --grid: the settings and seeds (default configs/places-grid.toml; configs/places-grid-seed1.toml
# is its first seed).
# LEVER: baseline rad drac haze same_place shared_encoder per_visit variants16 combination (default: all).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out=runs/places-matrix
parallel=3
grid=configs/places-grid.toml
levers=()
while (($#)); do
  case $1 in
    --out) out=${2:?--out needs a folder}; shift 2 ;;
    --parallel) parallel=${2:?--parallel needs a count}; shift 2 ;;
    --grid) grid=${2:?--grid needs a file}; shift 2 ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    -*) echo "places-matrix.sh: unknown flag $1 (flags: --out DIR, --parallel P, --grid FILE)" >&2; exit 2 ;;
    *) levers+=("$1"); shift ;;
  esac
done
((${#levers[@]})) || levers=(baseline rad drac haze same_place shared_encoder per_visit variants16 combination)

rad=(--set augment.shift_px=4 --set augment.brightness=0.1 --set augment.contrast=0.3 --set augment.gamma=0.2 --set augment.noise_std=0.01)
for lever in "${levers[@]}"; do
  case $lever in
    baseline) args=() ;;
    rad) args=("${rad[@]}") ;;
    drac) args=("${rad[@]}" --set augment.drac_weight=0.1) ;;
    haze) args=(--set augment.haze_min_m=10 --set augment.haze_max_m=1000) ;;
    same_place) args=(--set augment.same_place_weight=0.1 --set augment.same_place_nodes=16 --set augment.same_place_temperature=0.1) ;;
    shared_encoder) args=(--set model.share_encoder=true) ;;
    per_visit) args=(--set env.appearance=per_visit) ;;
    variants16) args=(--set env.variants=16) ;;
    combination) args=(--config configs/harder-places.toml) ;;
    *) echo "places-matrix.sh: unknown lever '$lever' (levers: baseline rad drac haze same_place shared_encoder per_visit variants16 combination)" >&2; exit 2 ;;
  esac
  echo "places-matrix: lever $lever -> $out/$lever"
  ./launch.sh sweep --config configs/harder.toml "${args[@]}" --set protocol.checkpoint_every=250 \
    --grid "$grid" --parallel "$parallel" --out "$out/$lever" --quiet
  ./launch.sh curves "$out/$lever"
  ./launch.sh report "$out/$lever"
done
python3 scripts/places_table.py "$out" > "$out/LEVERS.md"
python3 scripts/places_figure.py "$out" > "$out/levers.svg"
echo "places-matrix: the table across levers is $out/LEVERS.md, their curves $out/levers.svg"
