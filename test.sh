#!/usr/bin/env bash
# Runs the whole test suite (unit and integration tests, then the Python package's pytest
# suite), after any missing set-up, and ends with one summary line: passed / failed / ignored
# (pytest's skipped) and the names of the failures.
# Release mode, so the build is shared with ./launch.sh and the training smoke tests are quick.
# Every test binary runs even when an earlier one fails (--no-fail-fast), so all failures show
# at once. Extra arguments go to `cargo test` (a test name filter, `-p world`, ...).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
source scripts/env.sh
# The distributed tests start the real actor binary next to the learner; cargo test alone does
# not build another package's binaries.
cargo build --release --bins
log="$(mktemp "${TMPDIR:-/tmp}/navrl-test.XXXXXX")"
trap 'rm -f "$log"' EXIT
set +e
# The test binaries first. Each links libtorch and Zenoh, two at once on two cores; a build that
# fails is tried once more with one job, which links one at a time. A compile error fails that
# way too, and then again below, where the summary names it.
if ! cargo test --release --workspace --no-run "$@"; then
  echo "test.sh: the test build failed; trying it again with one job" >&2
  cargo test --release --workspace --no-run --jobs 1 "$@"
fi
cargo test --release --workspace --no-fail-fast "$@" 2>&1 | tee "$log"
status=${PIPESTATUS[0]}
# The Python package in a virtual environment of its own (.venv-python/); -rfE lists each
# failure and error by name for the summary.
scripts/test-python.sh -rfE 2>&1 | tee -a "$log"
python_status=${PIPESTATUS[0]}
[[ $python_status -ne 0 && $status -eq 0 ]] && status=$python_status
set -e
scripts/test-summary.sh "$log" "$status"
