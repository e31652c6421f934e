#!/usr/bin/env bash
# Runs ./test.sh once per CPU kernel family that libtorch may pick on an x86-64 machine, so a
# suite that is green here is green on machines without AVX-512 (or without AVX2) too:
#   native   whatever this CPU offers (AVX-512 where it has it)
#   avx2     ATen's AVX2 kernels, oneDNN and MKL capped at AVX2 (a CPU without AVX-512)
#   default  ATen's portable kernels, oneDNN capped at SSE4.1, MKL at SSE4.2
# Usage: scripts/test-kernels.sh [native|avx2|default ...] [-- cargo test arguments]
# With no family named it runs all three. Ends with one summary line per family.
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
families=()
while [[ $# -gt 0 && "$1" != "--" ]]; do
  case "$1" in
    native|avx2|default) families+=("$1") ;;
    *) echo "error: unknown kernel family '$1' (expected native, avx2 or default)" >&2; exit 2 ;;
  esac
  shift
done
[[ "${1:-}" == "--" ]] && shift
[[ ${#families[@]} -eq 0 ]] && families=(native avx2 default)

declare -A summary
failed=0
for f in "${families[@]}"; do
  case "$f" in
    native) vars=() ;;
    avx2) vars=(ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2) ;;
    default) vars=(ATEN_CPU_CAPABILITY=default ONEDNN_MAX_CPU_ISA=SSE41 MKL_ENABLE_INSTRUCTIONS=SSE4_2) ;;
  esac
  echo "=== kernels: $f ${vars[*]:-}" >&2
  out="$(mktemp)"
  env "${vars[@]}" ./test.sh "$@" 2>&1 | tee "$out"
  rc=${PIPESTATUS[0]}
  summary[$f]="$(grep '^SUMMARY:' "$out" | tail -1)"
  [[ -z "${summary[$f]}" ]] && summary[$f]="SUMMARY: no summary (exit status $rc)"
  rm -f "$out"
  [[ $rc -ne 0 ]] && failed=1
done
for f in "${families[@]}"; do
  echo "kernels $f: ${summary[$f]#SUMMARY: }"
done
exit $failed
