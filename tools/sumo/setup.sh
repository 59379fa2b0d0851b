#!/usr/bin/env bash
# Installs Eclipse SUMO (the `sumo` and `netgenerate` binaries) from PyPI into a virtual
# environment at tools/sumo/.venv, with the version pinned. `iaplan sumo` finds the binary
# there (or on PATH, or under SUMO_HOME, or given with --sumo PATH).
#
#   bash tools/sumo/setup.sh            # prints the path of the installed sumo binary last
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv"
version="${IAPLAN_SUMO_VERSION:-1.28.0}"
python="${PYTHON:-python3}"
if ! command -v "$python" >/dev/null 2>&1; then
  echo "error: $python not found; install Python 3 (e.g. apt-get install python3 python3-venv)" >&2
  exit 1
fi
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "eclipse-sumo==$version"
# The wheel puts the binaries under the package's data directory; locate them.
home="$("$venv/bin/python" -c 'import sumo, os; print(os.path.dirname(sumo.__file__))')"
bin="$home/bin/sumo"
if [ ! -x "$bin" ]; then
  echo "error: the eclipse-sumo wheel installed but $bin is missing" >&2
  exit 1
fi
"$bin" --version | head -n 1 >&2
echo "$bin"
