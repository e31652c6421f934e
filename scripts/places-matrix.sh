#!/usr/bin/env bash
# The levers of docs/places.md, each alone and combined, on configs/harder.toml over the grid of
# configs/places-grid.toml (2 settings x 3 seeds): one sweep folder per lever under OUT, then
# every split's curves, each sweep's report and one table across the levers (OUT/LEVERS.md).
# Resumable: the same command carries on where it stopped (finished runs are skipped).
#   scripts/places-matrix.sh [--out DIR] [--parallel P] [--grid FILE] [LEVER]...
# --grid: the settings and seeds (default configs/places-grid.toml; configs/places-grid-seed1.toml
# is its first seed).
# LEVER: baseline rad drac haze drac_haze same_place shared_encoder per_visit variants16 combination (default: all).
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
((${#levers[@]})) || levers=(baseline rad drac haze drac_haze same_place shared_encoder per_visit variants16 combination)

haze=(--set augment.haze_min_m=10 --set augment.haze_max_m=1000)
rad=(--set augment.shift_px=4 --set augment.brightness=0.1 --set augment.contrast=0.3 --set augment.gamma=0.2 --set augment.noise_std=0.01)
# The --set flags of a lever, in lever_args; unknown levers are refused before any run starts.
lever_args() {
  case $1 in
    baseline) lever_args=() ;;
    rad) lever_args=("${rad[@]}") ;;
    drac) lever_args=("${rad[@]}" --set augment.drac_weight=0.1) ;;
    haze) lever_args=("${haze[@]}") ;;
    drac_haze) lever_args=("${rad[@]}" "${haze[@]}" --set augment.drac_weight=0.1) ;;
    same_place) lever_args=(--set augment.same_place_weight=0.1 --set augment.same_place_nodes=16 --set augment.same_place_temperature=0.1) ;;
    shared_encoder) lever_args=(--set model.share_encoder=true) ;;
    per_visit) lever_args=(--set env.appearance=per_visit) ;;
    variants16) lever_args=(--set env.variants=16) ;;
    combination) lever_args=(--config configs/harder-places.toml) ;;
    *) echo "places-matrix.sh: unknown lever '$1' (levers: baseline rad drac haze drac_haze same_place shared_encoder per_visit variants16 combination)" >&2; exit 2 ;;
  esac
}
for lever in "${levers[@]}"; do lever_args "$lever"; done
for lever in "${levers[@]}"; do
  lever_args "$lever"
  args=(${lever_args[@]+"${lever_args[@]}"})
  echo "places-matrix: lever $lever -> $out/$lever"
  ./launch.sh sweep --config configs/harder.toml "${args[@]}" --set protocol.checkpoint_every=250 \
    --grid "$grid" --parallel "$parallel" --out "$out/$lever" --quiet
  ./launch.sh curves "$out/$lever"
  ./launch.sh report "$out/$lever"
done
python3 scripts/places_table.py "$out" > "$out/LEVERS.md"
python3 scripts/places_figure.py "$out" > "$out/levers.svg"
echo "places-matrix: the table across levers is $out/LEVERS.md, their curves $out/levers.svg"
