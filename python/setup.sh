#!/usr/bin/env bash
# Creates python/.venv with the pinned tools of requirements.txt (maturin, pytest, highway-env,
# Ray) and builds and installs the iaplan package into it (release build of the Rust crate,
# sharing the repository's target/). Needs CPython >= 3.9 (PYTHON=... to choose one) and a
# Rust toolchain. Rerun it after changing Rust code; then `python/.venv/bin/pytest python/tests`.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
py="${PYTHON:-python3}"
"$py" -c 'import sys; assert sys.version_info >= (3, 9), "Python >= 3.9 needed, not " + sys.version'
venv="$here/.venv"
if [ ! -x "$venv/bin/python" ]; then
    echo "== creating $venv"
    "$py" -m venv "$venv"
fi
echo "== installing the pinned Python packages (requirements.txt)"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt"
echo "== building and installing the iaplan package (maturin, release)"
PATH="$venv/bin:$PATH" CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}" \
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    --no-build-isolation --no-deps --force-reinstall "$here"
"$venv/bin/python" -I -c 'import iaplan; print("iaplan", iaplan.__version__, "installed in", __import__("sys").prefix)'
