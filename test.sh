#!/usr/bin/env bash
# Runs the whole test suite (unit and integration tests), after any missing set-up.
# Release mode, so the build is shared with ./launch.sh and the training smoke tests are quick.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
source scripts/env.sh
# The distributed tests start the real actor binary next to the learner; cargo test alone does
# not build another package's binaries.
cargo build --release --bins
cargo test --release --workspace "$@"
