#!/usr/bin/env bash
# The protocol's speed, measured as alternating pairs (`bench protocol --pairs`), one bench folder
# per comparison under OUT; a comparison whose bench.json is there (written when its last pair
# ends) is skipped, so the same command carries on where it stopped (each comparison takes from
# 15 minutes to 2 hours on 2 cores).
#   scripts/speed-pairs.sh --old BIN [--out DIR] [--pairs N] [--bin LEARNER] [COMPARISON]...
# --old: the learner binary of an earlier commit (built with `cargo build --release --bins` in
#        its checkout), for the comparisons named *-against-old.
# --bin: the learner binary measured (default target/release/learner, built first); copy it
#        elsewhere before a long measurement so that a rebuild does not change it midway.
# COMPARISON (default: all, in this order):
#   fixed-modes              Town 02 fixed: single-process against 2 actors
#   fixed-against-old        Town 02 fixed, single-process: this binary against --old
#   fixed-actors-against-old Town 02 fixed, 2 actors: this binary against --old
#   per-visit-modes          configs/harder.toml per_visit: single-process against 2 actors
#   per-visit-against-old    configs/harder.toml per_visit, single-process: this binary against --old
#   per-visit-actors-against-old configs/harder.toml per_visit, 2 actors: this binary against --old
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out=runs/speed-pairs
pairs=3
old=
bin=
all=(fixed-modes fixed-against-old fixed-actors-against-old per-visit-modes per-visit-against-old per-visit-actors-against-old)
todo=()
while (($#)); do
  case $1 in
    --out) out=${2:?--out needs a folder}; shift 2 ;;
    --pairs) pairs=${2:?--pairs needs a count}; shift 2 ;;
    --old) old=${2:?--old needs a learner binary}; shift 2 ;;
    --bin) bin=${2:?--bin needs a learner binary}; shift 2 ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    -*) echo "speed-pairs.sh: unknown flag $1 (flags: --old BIN, --out DIR, --pairs N, --bin LEARNER)" >&2; exit 2 ;;
    *) todo+=("$1"); shift ;;
  esac
done
((${#todo[@]})) || todo=("${all[@]}")
[[ $pairs =~ ^[1-9][0-9]*$ ]] || { echo "speed-pairs.sh: --pairs $pairs: expected a positive integer" >&2; exit 2; }
per_visit=(--config configs/harder.toml --set env.appearance=per_visit)
# The bench flags of a comparison, in args; unknown names are refused before anything runs.
comparison_args() {
  case $1 in
    fixed-modes) args=() ;;
    fixed-against-old) args=(--against "$old") ;;
    fixed-actors-against-old) args=(--against "$old" --actors 2) ;;
    per-visit-modes) args=("${per_visit[@]}") ;;
    per-visit-against-old) args=(--against "$old" "${per_visit[@]}") ;;
    per-visit-actors-against-old) args=(--against "$old" --actors 2 "${per_visit[@]}") ;;
    *) echo "speed-pairs.sh: unknown comparison '$1' (comparisons: ${all[*]})" >&2; exit 2 ;;
  esac
  if [[ $1 == *old && ! -x $old ]]; then
    echo "speed-pairs.sh: $1 needs --old BIN, an executable learner binary of another commit (got '${old}')" >&2
    exit 2
  fi
}
for c in "${todo[@]}"; do comparison_args "$c"; done
if [[ -z $bin ]]; then
  source scripts/env.sh
  cargo build --release --quiet --bins
  bin=target/release/learner
fi
[[ -x $bin ]] || { echo "speed-pairs.sh: --bin $bin: not an executable learner binary" >&2; exit 2; }
for c in "${todo[@]}"; do
  if [[ -f $out/$c/bench.json ]]; then
    echo "speed-pairs: $c done before ($out/$c/bench.json), skipped"
    continue
  fi
  comparison_args "$c"
  echo "speed-pairs: $c -> $out/$c ($(date +%H:%M))"
  # bench.json is written when the last pair ends; a comparison stopped midway starts again
  # (its pairs alternate, so half of them is no measurement).
  "$bin" bench protocol --pairs "$pairs" ${args[@]+"${args[@]}"} --out "$out/$c"
done
echo "speed-pairs: every comparison's bench.json is under $out"
