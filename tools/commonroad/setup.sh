#!/usr/bin/env bash
# Creates tools/commonroad/.venv with the official CommonRoad solution checker
# (commonroad-drivability-checker 2025.4.0 with commonroad-io 2024.3, every package pinned in
# requirements.txt) from PyPI. tools/commonroad/check.py runs in it.
#
#   bash tools/commonroad/setup.sh      # prints the venv's python last
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv"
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
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt"
# The checker must import with this commonroad-io (it does not with 2026.1).
"$venv/bin/python" -c 'from importlib.metadata import version; import commonroad_dc.feasibility.solution_checker; print("commonroad-io", version("commonroad-io"), "and commonroad-drivability-checker", version("commonroad-drivability-checker"), "import")' >&2
echo "$venv/bin/python"
