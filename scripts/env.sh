# Sourced by launch.sh and test.sh: libtorch set-up (once) and the environment cargo needs.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup-libtorch.sh" || exit 1
if [[ -z "${LIBTORCH:-}" && -z "${LIBTORCH_USE_PYTORCH:-}" ]]; then
  export LIBTORCH="$root/.libtorch"
fi
command -v cargo >/dev/null || { echo "error: cargo (Rust toolchain) is not installed" >&2; exit 1; }
