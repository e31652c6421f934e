#!/usr/bin/env bash
# Runs the whole test suite (unit and integration tests), after any missing set-up.
# Release mode, so the build is shared with ./launch.sh and the training smoke tests are quick.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
source scripts/env.sh
cargo test --release --workspace "$@"
