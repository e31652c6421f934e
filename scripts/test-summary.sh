#!/usr/bin/env bash
# Reads the output of `cargo test` (file $1) and its exit status ($2), prints one summary line
# (passed / failed / ignored, the failed tests by name, and any test binary that failed without
# naming a test, such as one that crashed), and exits non-zero when anything failed.
set -euo pipefail
log="$1"
status="${2:-0}"
awk -v status="$status" '
  function add(b) { if (!(b in seen)) { seen[b] = 1; binaries++; bins = bins (bins ? ", " : "") b } }
  /^test result: / {
    for (i = 1; i <= NF; i++) {
      if ($(i + 1) ~ /^passed;?$/) passed += $i
      if ($(i + 1) ~ /^failed;?$/) failed += $i
      if ($(i + 1) ~ /^ignored;?$/) ignored += $i
    }
  }
  # The closing line of pytest (`3 failed, 40 passed, 1 skipped in 9.1s`) and its -rfE list.
  /^(=+ )?[0-9]+ (passed|failed|skipped|errors?|deselected|xfailed|xpassed)(, [0-9]+ [a-z]+)* in [0-9.]+s( \([0-9:]+\))?( =+)?$/ {
    for (i = 1; i <= NF; i++) {
      w = $(i + 1); sub(/,$/, "", w)
      if (w == "passed") passed += $i
      if (w == "failed" || w == "error" || w == "errors") pyfailed += $i
      if (w == "skipped") ignored += $i
    }
  }
  /^(FAILED|ERROR) [^ ]+/ { n = $2; names = names (names ? ", " : "") n; pynamed++ }
  /^test .* \.\.\. FAILED$/ { sub(/^test /, ""); sub(/ \.\.\. FAILED$/, ""); names = names (names ? ", " : "") $0 }
  # A binary that crashed or could not start prints no FAILED line of its own; cargo names
  # each failed binary once per run, and again in its closing list.
  /^error: test failed, to rerun pass / { b = $0; sub(/^error: test failed, to rerun pass /, "", b); gsub(/`/, "", b); add(b) }
  listing && /^ *`[^`]+`$/ { b = $0; gsub(/^ *`|`$/, "", b); add(b); next }
  /^error: [0-9]+ targets? failed:$/ { listing = 1; next }
  { listing = 0 }
  END {
    failed += pyfailed
    line = sprintf("SUMMARY: %d passed, %d failed, %d ignored", passed, failed, ignored)
    if (names) line = line "; failed: " names
    if (binaries) line = line "; failing test binaries: " bins
    print line
    if (status != 0 && !failed && !binaries) print "SUMMARY: cargo test exited with status " status " (a build error?)"
    exit (failed || binaries || status != 0) ? 1 : 0
  }
' "$log"
