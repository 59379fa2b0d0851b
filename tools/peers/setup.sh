#!/usr/bin/env sh
# Creates tools/peers/.venv with the pinned peer planners (fiss-planner 1.0.0: FISS+, FISS,
# FOP) for `iaplan compare --planners ...,external:CMD`. Needs python3 (3.10-3.13) with venv
# and access to PyPI. Idempotent: an existing venv with the pinned versions is kept.
set -eu
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
    "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt"
"$venv/bin/python" -c 'import fiss_planner as fp; print("fiss-planner", fp.__version__, "in", __import__("sys").prefix)'
