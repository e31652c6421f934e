#!/usr/bin/env bash
# GPU check: builds the learner against a CUDA PyTorch 2.11.0, runs the CUDA tests
# (tests/cuda.rs: CUDA against the CPU, and a real training run on the GPU) and times the paper's
# protocol on the GPU at the full 256x691 network input (model.downsample = 1).
#
#   scripts/gpu-check.sh [--out DIR] [--episodes N] [--skip-build]
#
#   --out DIR      where gpu-check.json and the logs go (default: runs/gpu-check)
#   --episodes N   training episodes of the timed run (default: 5000, the paper's protocol)
#   --skip-build   no `cargo build` (the test step still compiles what it needs)
#
# For a machine with an NVIDIA GPU (a driver new enough for CUDA 13.0), Rust, and python3 with
# pip and venv. Steps:
#   1. a Python with torch 2.11.0 and a working CUDA: python3 if it has one, else the venv
#      .gpu-venv/ (made here, `pip install torch==2.11.0` from PyTorch's cu130 index, ~3 GB once);
#   2. LIBTORCH_USE_PYTORCH=1 (tch's way of building against a PyTorch install), LIBTORCH and
#      LD_LIBRARY_PATH at that install's torch/; `cargo build --release -p learner -p actor`
#      into target/cuda/ (kept apart from the CPU build in target/release/, so neither rebuilds
#      the other);
#   3. nvidia-smi's view of the GPU;
#   4. `cargo test --release -p learner --test cuda -- --ignored` (with NVIDIA_TF32_OVERRIDE=0:
#      the comparisons need full fp32 convolutions);
#   5. `learner train --local` with learner.device = "cuda" and model.downsample = 1 for N
#      episodes in a temporary folder: wall time and test success (its summary.json and
#      config.toml are kept in DIR/full-res-cuda/).
# Prints a summary table and writes it to DIR/gpu-check.json. Exits 1 when a step failed.
set -euo pipefail

prog="gpu-check.sh"
usage() { sed -n '2,10s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
die() { echo "$prog: error: $*" >&2; exit 1; }
bad_usage() { echo "$prog: $*" >&2; echo "usage: scripts/gpu-check.sh [--out DIR] [--episodes N] [--skip-build] (--help for more)" >&2; exit 2; }
step() { printf '\n== %s\n' "$*"; }

out="" episodes=5000 skip_build=0
while (($#)); do
  case "$1" in
    --out) [[ $# -ge 2 ]] || bad_usage "--out needs a folder"; out=$2; shift 2 ;;
    --out=*) out=${1#--out=}; shift ;;
    --episodes) [[ $# -ge 2 ]] || bad_usage "--episodes needs a number"; episodes=$2; shift 2 ;;
    --episodes=*) episodes=${1#--episodes=}; shift ;;
    --skip-build) skip_build=1; shift ;;
    -h|--help) usage; exit 0 ;;
    *) bad_usage "unknown flag '$1'" ;;
  esac
done
[[ "$episodes" =~ ^[1-9][0-9]*$ ]] || bad_usage "--episodes '$episodes': expected a whole number of at least 1"
[[ -z "$out" ]] || [[ "$out" == /* ]] || out="$PWD/$out"

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
out=${out:-$root/runs/gpu-check}

command -v nvidia-smi >/dev/null || die "nvidia-smi not found: this script needs an NVIDIA GPU and its driver"
nvidia-smi -L >/dev/null || die "nvidia-smi finds no GPU (is the driver loaded?)"
command -v cargo >/dev/null || die "cargo (Rust toolchain) is not installed"
command -v python3 >/dev/null || die "python3 is not installed"
mkdir -p "$out"
out=$(cd "$out" && pwd)

# --- 1. a Python with torch 2.11.0 and CUDA ----------------------------------------------------
want_torch=2.11.0
venv="$root/.gpu-venv"
# Prints "version cuda-version cuda-available" of PYTHON's torch; succeeds when that is a CUDA
# build of $want_torch that sees a GPU.
torch_info() {
  "$1" - "$want_torch" <<'PY' 2>/dev/null
import sys
import torch
ok = torch.__version__.split("+")[0] == sys.argv[1] and torch.version.cuda is not None and torch.cuda.is_available()
print(torch.__version__, torch.version.cuda, torch.cuda.is_available())
sys.exit(0 if ok else 1)
PY
}

step "1. PyTorch $want_torch with CUDA"
python=""
if [[ -x "$venv/bin/python" ]] && info=$(torch_info "$venv/bin/python"); then
  python="$venv/bin/python"
  echo "using $venv: torch $info"
elif info=$(torch_info python3); then
  python=$(command -v python3)
  echo "using $python: torch $info"
else
  found=$(torch_info python3) || true
  echo "python3 has no CUDA build of torch $want_torch that sees a GPU (torch, CUDA, available: ${found:-no torch}); installing one into $venv"
  if [[ ! -x "$venv/bin/python" ]]; then
    python3 -m venv "$venv" || die "python3 -m venv failed (on Debian/Ubuntu: apt-get install python3-venv)"
  fi
  "$venv/bin/python" -m pip install --upgrade pip >/dev/null
  "$venv/bin/python" -m pip install "torch==$want_torch" --index-url https://download.pytorch.org/whl/cu130 \
    || die "pip could not install torch==$want_torch from https://download.pytorch.org/whl/cu130"
  if ! info=$(torch_info "$venv/bin/python"); then
    die "torch is installed in $venv but is not a CUDA $want_torch that sees a GPU (torch, CUDA, available: ${info:-import failed}); CUDA 13.0 needs NVIDIA driver 580 or newer, nvidia-smi says driver $(nvidia-smi --query-gpu=driver_version --format=csv,noheader | head -n1)"
  fi
  python="$venv/bin/python"
  echo "installed: torch $info"
fi
read -r torch_version torch_cuda _ <<<"$info"
# torch-sys runs `python` inside a virtual environment and `python3` outside one: make either
# name the Python chosen above.
if [[ "$python" == "$venv/bin/python" ]]; then
  export VIRTUAL_ENV="$venv"
  export PATH="$venv/bin:$PATH"
else
  unset VIRTUAL_ENV
fi
torch_dir=$("$python" -c 'import os, torch; print(os.path.dirname(os.path.realpath(torch.__file__)))')
[[ -f "$torch_dir/lib/libtorch_cuda.so" ]] || die "$torch_dir/lib has no libtorch_cuda.so: not a CUDA build of torch"

# --- 2. build --------------------------------------------------------------------------------
export LIBTORCH_USE_PYTORCH=1
# LIBTORCH too: the project's build script gives each binary an rpath to $LIBTORCH/lib (it would
# otherwise point at the CPU libtorch in .libtorch/, see .cargo/config.toml).
export LIBTORCH="$torch_dir"
export LD_LIBRARY_PATH="$torch_dir/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export CARGO_TARGET_DIR="$root/target/cuda"
# rustc links with --as-needed, which drops libtorch_cuda.so (nothing calls into it directly;
# it registers the CUDA backend when loaded), and then tch::Cuda::is_available() is false. So
# the binaries and tests link it with --no-as-needed. An explicit --target keeps these flags off
# build scripts and proc macros, which must not need libtorch.
host=$(rustc -vV | sed -n 's/^host: //p')
[[ -n "$host" ]] || die "rustc -vV names no host triple"
export RUSTFLAGS="${RUSTFLAGS:+$RUSTFLAGS }-C link-arg=-L$torch_dir/lib -C link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed"
cargo_flags=(--release --target "$host")
learner="$CARGO_TARGET_DIR/$host/release/learner"
if ((skip_build)); then
  step "2. build: skipped (--skip-build)"
  [[ -x "$learner" ]] || die "--skip-build, but $learner does not exist: run once without --skip-build"
else
  step "2. cargo build --release -p learner -p actor (LIBTORCH_USE_PYTORCH=1, torch in $torch_dir, into $CARGO_TARGET_DIR)"
  cargo build "${cargo_flags[@]}" -p learner -p actor
fi
libs=$(ldd "$learner") || die "ldd $learner failed"
grep -E 'libtorch|libc10' <<<"$libs" || true
grep -q "=> $torch_dir/lib/libtorch_cuda.so" <<<"$libs" || die "$learner does not load $torch_dir/lib/libtorch_cuda.so (ldd above): CUDA would be unavailable"

# --- 3. the GPU ------------------------------------------------------------------------------
step "3. nvidia-smi"
gpu=$(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | head -n1)
echo "$gpu"
nvidia-smi --query-gpu=index,name,driver_version,memory.total,memory.used,utilization.gpu,temperature.gpu,power.draw --format=csv
IFS=, read -r gpu_name gpu_driver gpu_memory <<<"$gpu"
gpu_name=${gpu_name# } gpu_driver=${gpu_driver# } gpu_memory=${gpu_memory# }

# --- 4. the CUDA tests -----------------------------------------------------------------------
step "4. cargo test --release -p learner --test cuda -- --ignored"
tests_log="$out/cuda-tests.log"
if NVIDIA_TF32_OVERRIDE=0 cargo test "${cargo_flags[@]}" -p learner --test cuda -- --ignored --nocapture --test-threads=1 2>&1 | tee "$tests_log"; then
  tests=passed
else
  tests=failed
fi
tests_line=$(grep -E '^test result:' "$tests_log" | tail -n1 || true)

# --- 5. the protocol at full resolution on the GPU -------------------------------------------
step "5. learner train --local on CUDA at 256x691 (model.downsample = 1), $episodes episodes"
tmp=$(mktemp -d "${TMPDIR:-/tmp}/gpu-check.XXXXXX")
sampler=""
cleanup() {
  if [[ -n "$sampler" ]]; then kill "$sampler" 2>/dev/null || true; fi
  rm -rf "$tmp"
}
trap cleanup EXIT
run_dir="$tmp/run"
nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader,nounits -l 5 >"$out/full-res-cuda-gpu.csv" 2>/dev/null &
sampler=$!
start=$(date +%s.%N)
train_rc=0
"$learner" train --local --quiet --out "$run_dir" \
  --set 'learner.device="cuda"' --set model.downsample=1 --set "protocol.train_episodes=$episodes" \
  2>&1 | tee "$out/full-res-cuda.log" || train_rc=$?
end=$(date +%s.%N)
kill "$sampler" 2>/dev/null || true
wait "$sampler" 2>/dev/null || true
sampler=""
mkdir -p "$out/full-res-cuda"
for f in summary.json config.toml metrics.csv profile.json; do
  if [[ -f "$run_dir/$f" ]]; then cp "$run_dir/$f" "$out/full-res-cuda/"; fi
done

# --- summary ---------------------------------------------------------------------------------
GC_OUT="$out" GC_GPU="$gpu_name" GC_DRIVER="$gpu_driver" GC_GPU_MEMORY="$gpu_memory" \
GC_TORCH="$torch_version" GC_TORCH_CUDA="$torch_cuda" GC_TORCH_DIR="$torch_dir" \
GC_TESTS="$tests" GC_TESTS_LINE="$tests_line" GC_EPISODES="$episodes" GC_TRAIN_RC="$train_rc" \
GC_START="$start" GC_END="$end" \
GC_COMMIT="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet HEAD 2>/dev/null || echo '+changes')" \
python3 - <<'PY'
import csv, json, os
e = os.environ
out = e["GC_OUT"]
summary_path = os.path.join(out, "full-res-cuda", "summary.json")
summary = json.load(open(summary_path)) if e["GC_TRAIN_RC"] == "0" and os.path.exists(summary_path) else None
util, mem = [], []
try:
    for row in csv.reader(open(os.path.join(out, "full-res-cuda-gpu.csv"))):
        if len(row) == 2:
            util.append(float(row[0])); mem.append(float(row[1]))
except (OSError, ValueError):
    pass
run = {
    "config": {"learner.device": "cuda", "model.downsample": 1, "protocol.train_episodes": int(e["GC_EPISODES"]), "mode": "local"},
    "exit_status": int(e["GC_TRAIN_RC"]),
    "wall_seconds": round(float(e["GC_END"]) - float(e["GC_START"]), 1),
    "summary_wall_seconds": summary and summary.get("wall_seconds"),
    "test_success_rate": summary and summary.get("test_success_rate"),
    "test_mean_return": summary and summary.get("test_mean_return"),
    "learner_updates": summary and summary.get("learner_updates"),
    "peak_rss_mb": summary and summary.get("peak_rss_mb"),
    "gpu_utilization_mean_pct": round(sum(util) / len(util), 1) if util else None,
    "gpu_memory_peak_mib": max(mem) if mem else None,
}
report = {
    "commit": e["GC_COMMIT"],
    "gpu": {"name": e["GC_GPU"], "driver": e["GC_DRIVER"], "memory": e["GC_GPU_MEMORY"]},
    "torch": {"version": e["GC_TORCH"], "cuda": e["GC_TORCH_CUDA"], "path": e["GC_TORCH_DIR"]},
    "cuda_tests": {"result": e["GC_TESTS"], "line": e["GC_TESTS_LINE"], "log": os.path.join(out, "cuda-tests.log")},
    "full_res_cuda": run,
}
with open(os.path.join(out, "gpu-check.json"), "w") as f:
    json.dump(report, f, indent=2)
    f.write("\n")

def fmt(v, spec):
    return "-" if v is None else format(v, spec)
if summary:
    train = f"{run['wall_seconds']:.0f} s wall ({fmt(run['summary_wall_seconds'], '.0f')} s in summary.json), test success {run['test_success_rate'] * 100:.1f}%"
else:
    train = f"FAILED (exit {run['exit_status']}, see {os.path.join(out, 'full-res-cuda.log')})"
rows = [
    ("GPU", f"{e['GC_GPU']} ({e['GC_GPU_MEMORY']}, driver {e['GC_DRIVER']})"),
    ("torch", f"{e['GC_TORCH']} (CUDA {e['GC_TORCH_CUDA']})"),
    ("commit", e["GC_COMMIT"]),
    ("CUDA tests", f"{e['GC_TESTS']}: {e['GC_TESTS_LINE'] or 'no test result line'}"),
    (f"train, {e['GC_EPISODES']} episodes, 256x691, cuda", train),
    ("GPU use during it", f"mean utilisation {fmt(run['gpu_utilization_mean_pct'], '.0f')}%, peak memory {fmt(run['gpu_memory_peak_mib'], '.0f')} MiB"),
]
width = max(len(k) for k, _ in rows)
print()
print(f"== summary (also {os.path.join(out, 'gpu-check.json')})")
for k, v in rows:
    print(f"  {k:<{width}}  {v}")
PY

[[ "$tests" == passed && "$train_rc" == 0 ]] || { echo "$prog: some steps failed (see above)" >&2; exit 1; }
