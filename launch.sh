#!/usr/bin/env bash
# The main job. With no arguments: train the default configuration on the built-in Town 02.
# ./launch.sh --help lists the training flags and the commands; each command takes --help.
#   ./launch.sh [train] [--local] [--config FILE] [--set section.key=value]... [--map FILE] [--out DIR]
#   ./launch.sh render-map [--map FILE] --out DIR
#   ./launch.sh town --map generate:NxM[:seed=S] --out FILE
#   ./launch.sh sweep [--grid FILE] [--seeds N] [--parallel P] [--out DIR] [--config FILE]... [--set k=v]...
#   ./launch.sh report DIR
#   ./launch.sh eval --checkpoint PATH [--map FILE] [--episodes N] [--out DIR]
#   ./launch.sh curves DIR... [--episodes N] [--threads N]
#   ./launch.sh bench [transport|compute|scaling|system|remote|render|protocol|all]... [--out DIR]
#   ./launch.sh predict --calibrate RUN_DIR [--check RUN_DIR]... [--episodes N]
# Actors on other machines, over Zenoh (docs/multi-host.md, docs/security.md):
#   ./launch.sh certs --out DIR [--learner-host NAME_OR_IP]... [--actor-host TAG]... [--force]
#   ./launch.sh --role learner --listen tls/0.0.0.0:7447 --config DIR/learner-host.toml [training flags]
#   ./launch.sh --role actors --connect tls/HOST:7447 --config DIR/actor-host-TAG.toml [--actors N] [--run-id ID] [--actor-id-offset K]
#   --insecure (either role): plain tcp/ endpoints with no authentication, on a trusted network only
# Does any missing set-up (libtorch), builds in release mode, then runs.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
source scripts/env.sh
cargo build --release --quiet --bins
bin=target/release/learner
# --role may stand anywhere among the flags; it picks the program, the rest passes through.
role="" rest=() listen=() insecure=0
while (($#)); do
  case "$1" in
    --role) [[ $# -ge 2 ]] || { echo "launch.sh: --role needs a value: learner or actors" >&2; exit 2; }; role=$2; shift 2 ;;
    --role=*) role=${1#--role=}; shift ;;
    --listen) [[ $# -ge 2 ]] || { echo "launch.sh: --listen needs a Zenoh endpoint, e.g. tcp/0.0.0.0:7447" >&2; exit 2; }; listen+=("\"$2\""); shift 2 ;;
    --listen=*) listen+=("\"${1#--listen=}\""); shift ;;
    --insecure) insecure=1; shift ;;
    *) rest+=("$1"); shift ;;
  esac
done
set -- ${rest[@]+"${rest[@]}"}
if ((${#listen[@]})) && [[ "$role" != learner ]]; then
  echo "launch.sh: --listen belongs to --role learner" >&2; exit 2
fi
if ((insecure)) && [[ -z "$role" ]]; then
  echo "launch.sh: --insecure belongs to --role learner or --role actors" >&2; exit 2
fi
case "$role" in
  "") ;;
  learner)
    if ((${#listen[@]})); then set -- --set "remote.listen=[$(IFS=,; echo "${listen[*]}")]" "$@"
    elif [[ " $* " != *" --help "* && " $* " != *" -h "* ]]; then
      echo "launch.sh: --role learner without --listen: remote.listen of the config decides" >&2
    fi
    if ((insecure)); then set -- --set remote.insecure=true "$@"; fi
    exec "$bin" train "$@" ;;
  actors) if ((insecure)); then set -- --insecure "$@"; fi; exec target/release/navrl-bridge actors "$@" ;;
  *) echo "launch.sh: --role '$role': expected learner or actors" >&2; exit 2 ;;
esac
# tests/readme.rs maps README command lines the same way; keep the two in step.
case "${1:-}" in
  train|render-map|town|sweep|report|eval|curves|bench|predict|help) cmd=$1; shift; exec "$bin" "$cmd" "$@" ;;
  certs) shift; exec target/release/navrl-bridge certs "$@" ;;
  ""|-*) exec "$bin" train "$@" ;;
  *) echo "launch.sh: unknown command '$1' (commands: render-map, town, sweep, report, eval, curves, bench, predict, certs; or training flags such as --local, --config FILE; ./launch.sh --help lists them)" >&2; exit 2 ;;
esac
