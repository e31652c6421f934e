#!/usr/bin/env bash
# The main job. With no arguments: train the default configuration on the built-in Town 02.
#   ./launch.sh [--local] [--config FILE] [--set section.key=value]... [--map FILE] [--out DIR]
#   ./launch.sh render-map [--map FILE] --out DIR
#   ./launch.sh sweep [--grid FILE] [--seeds N] [--parallel P] [--out DIR] [--config FILE]... [--set k=v]...
#   ./launch.sh report DIR
#   ./launch.sh eval --checkpoint PATH [--map FILE] [--episodes N] [--out DIR]
# Does any missing set-up (libtorch), builds in release mode, then runs.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
source scripts/env.sh
cargo build --release --quiet --bins
bin=target/release/learner
case "${1:-}" in
  render-map|sweep|report|eval) cmd=$1; shift; exec "$bin" "$cmd" "$@" ;;
  ""|-*) exec "$bin" train "$@" ;;
  *) echo "launch.sh: unknown command '$1' (commands: render-map, sweep, report, eval; or training flags such as --local, --config FILE)" >&2; exit 2 ;;
esac
