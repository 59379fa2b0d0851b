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
  if ! "$python" -m venv "$venv"; then
    # Debian's python3 needs python3-venv for `-m venv`.
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
      apt-get update -qq && apt-get install -y -qq python3-venv
      rm -rf "$venv"
      "$python" -m venv "$venv"
    else
      echo "error: cannot create a virtual environment; install python3-venv" >&2
      exit 1
    fi
  fi
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "eclipse-sumo==$version"
# The wheel puts the binaries under the package's data directory; locate them.
home="$("$venv/bin/python" -c 'import sumo, os; print(os.path.dirname(sumo.__file__))')"
bin="$home/bin/sumo"
if [ ! -x "$bin" ]; then
  echo "error: the eclipse-sumo wheel installed but $bin is missing" >&2
  exit 1
fi
"$bin" --version 2>&1 | sed -n 1p >&2
echo "$bin"
