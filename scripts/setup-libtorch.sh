#!/usr/bin/env bash
# Fetches a CPU libtorch 2.11.0 (the version tch 0.24.0 binds) from PyPI's torch wheel into
# .libtorch/, because tch's own download host is not reachable from package-registry-only
# machines. Idempotent: a complete .libtorch/ is left alone.
#
# Override: export LIBTORCH=/path/to/libtorch (or LIBTORCH_USE_PYTORCH=1) before calling the
# launch or test scripts and this script does nothing.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="${LIBTORCH_DIR:-$root/.libtorch}"
stamp="$dest/.complete-2.11.0"
want_libs=(libc10.so libtorch_cpu.so libtorch.so libgomp.so.1 libtorch_global_deps.so libshm.so)
cuda_libs=(libcudart.so.13 libcupti.so.13)

fail() { echo "setup-libtorch: error: $*" >&2; exit 1; }

if [[ -n "${LIBTORCH:-}" && "${LIBTORCH}" != "$dest" ]] || [[ -n "${LIBTORCH_USE_PYTORCH:-}" ]]; then
  exit 0
fi
if [[ -f "$stamp" ]]; then
  exit 0
fi

command -v python3 >/dev/null || fail "python3 is needed to download the torch wheel from PyPI"
dl="$root/.libtorch-download"
mkdir -p "$dl"
echo "setup-libtorch: downloading torch==2.11.0 and CUDA runtime wheels from PyPI into $dl (about 530 MB, once)" >&2
if ! ls "$dl"/torch-2.11.0-*.whl >/dev/null 2>&1; then
  python3 -m pip download --quiet --no-deps --only-binary=:all: --dest "$dl" torch==2.11.0 \
    || fail "pip could not download torch==2.11.0 (is PyPI reachable?)"
fi
if ! ls "$dl"/nvidia_cuda_runtime*.whl >/dev/null 2>&1 || ! ls "$dl"/nvidia_cuda_cupti*.whl >/dev/null 2>&1; then
  python3 -m pip download --quiet --no-deps --only-binary=:all: --dest "$dl" \
    "nvidia-cuda-runtime==13.0.*" "nvidia-cuda-cupti==13.0.*" \
    || fail "pip could not download nvidia-cuda-runtime / nvidia-cuda-cupti 13.0"
fi

tmp="$dest.partial"
rm -rf "$tmp"
mkdir -p "$tmp/lib" "$tmp/include"
torch_whl="$(ls "$dl"/torch-2.11.0-*.whl | head -n1)"
echo "setup-libtorch: extracting $torch_whl" >&2
python3 - "$torch_whl" "$tmp" "${want_libs[@]}" <<'PY' || fail "extraction of the torch wheel failed"
import sys, zipfile, os, shutil
whl, out, libs = sys.argv[1], sys.argv[2], set(sys.argv[3:])
with zipfile.ZipFile(whl) as z:
    for info in z.infolist():
        n = info.filename
        if n.startswith("torch/include/") and not n.endswith("/"):
            target = os.path.join(out, "include", n[len("torch/include/"):])
        elif n.startswith("torch/lib/") and os.path.basename(n) in libs:
            target = os.path.join(out, "lib", os.path.basename(n))
        else:
            continue
        os.makedirs(os.path.dirname(target), exist_ok=True)
        with z.open(info) as src, open(target, "wb") as dst:
            shutil.copyfileobj(src, dst)
PY
for w in "$dl"/nvidia_cuda_runtime*.whl "$dl"/nvidia_cuda_cupti*.whl; do
  python3 - "$w" "$tmp/lib" "${cuda_libs[@]}" <<'PY' || fail "extraction of $w failed"
import sys, zipfile, os, shutil
whl, out, libs = sys.argv[1], sys.argv[2], set(sys.argv[3:])
with zipfile.ZipFile(whl) as z:
    for info in z.infolist():
        if os.path.basename(info.filename) in libs:
            with z.open(info) as src, open(os.path.join(out, os.path.basename(info.filename)), "wb") as dst:
                shutil.copyfileobj(src, dst)
PY
done

for l in "${want_libs[@]}" "${cuda_libs[@]}"; do
  [[ -s "$tmp/lib/$l" ]] || fail "extracted libtorch is missing lib/$l"
done
[[ -f "$tmp/include/torch/csrc/api/include/torch/torch.h" ]] || fail "extracted libtorch is missing include/torch/csrc/api/include/torch/torch.h"
echo "2.11.0" > "$tmp/build-version"
rm -rf "$dest"
mv "$tmp" "$dest"
touch "$stamp"
rm -rf "$dl"
echo "setup-libtorch: libtorch ready in $dest ($(du -sh "$dest" | cut -f1))" >&2
