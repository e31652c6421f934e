#!/usr/bin/env bash
# Builds the release binaries (after any missing set-up) and runs scripts/chaos.py: one
# distributed run under a schedule of faults drawn from a seed (docs/reliability.md).
#   scripts/chaos.sh [--short] [--seed S] [--episodes N] [--baseline] [--keep DIR] [--table FILE]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/env.sh
cargo build --release --quiet --bins
exec python3 scripts/chaos.py "$@"
