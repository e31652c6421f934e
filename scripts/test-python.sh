#!/usr/bin/env bash
# Builds the Python package (navworld) into its own virtual environment and runs its tests.
# Works on a fresh clone: the environment is created under .venv-python (ignored by git) and
# pip fetches maturin, gymnasium, numpy and pytest. Exits non-zero when anything fails.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv="${NAVWORLD_VENV:-$root/.venv-python}"
python="${PYTHON:-python3}"
if [[ ! -x "$venv/bin/python" ]]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -m pip install -q "maturin>=1.5,<2" "gymnasium>=1,<2" numpy pytest
# The package itself, built from python/ (its Rust crate depends on world/ by path); its
# dependencies (gymnasium, numpy) are the ones installed above.
"$venv/bin/python" -m pip install -q --force-reinstall --no-deps ./python
# The trace example the byte-equality tests compare against is built by the tests (cargo -p world).
"$venv/bin/python" -m pytest -q python/tests "$@"
