#!/usr/bin/env bash
# One of 2 actors SIGSTOPped for 30 s and continued, on the tiny test configuration: prints what
# the learner logged about it and the gaps between metrics rows (docs/distributed.md, "Slow and
# hung actors"). Extra arguments go to the learner (e.g. --set distributed.straggler_timeout_s=0).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/env.sh
cargo build --release --quiet --bins
dir=$(mktemp -d "${TMPDIR:-/tmp}/navrl-hung.XXXXXX")
trap 'kill -CONT "${victim:-0}" 2>/dev/null || true; kill -INT "${learner:-0}" 2>/dev/null || true; rm -rf "$dir"' EXIT
RUST_LOG=info target/release/learner train --quiet --actors 2 --out "$dir/run" \
  --config tests/fixtures/configs/tiny.toml --map world/maps/example/map.toml \
  --set protocol.train_episodes=1000000 --set protocol.eval_every=20 --set protocol.eval_episodes=10 "$@" 2>"$dir/log" &
learner=$!
sleep 30
victim=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))[0])" "$dir/run/actors.json")
echo "SIGSTOP actor 0 (pid $victim) at $(date +%T)"
kill -STOP "$victim"; sleep 30; kill -CONT "$victim" 2>/dev/null || true
echo "SIGCONT at $(date +%T)"
sleep 30
kill -INT "$learner"; wait "$learner" || true
grep -E 'straggler|not answering|issuing the evaluation' "$dir/log" | cut -c12-200 || true
python3 - "$dir/log" <<'PY'
import datetime, re, sys
t = [datetime.datetime.strptime(m.group(1), "%H:%M:%S.%f") for m in (re.search(r"T(\d\d:\d\d:\d\d\.\d{6})", l) for l in open(sys.argv[1]) if "evaluation episode=" in l) if m]
gaps = [(b - a).total_seconds() for a, b in zip(t, t[1:])]
print(f"{len(t)} rows; longest gap between rows {max(gaps):.1f} s; gaps over 3 s: {[round(g, 1) for g in gaps if g > 3]}")
PY
