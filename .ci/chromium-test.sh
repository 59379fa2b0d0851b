#!/bin/sh
# The replay page's end-to-end test in headless Chromium (crates/iaplan/tests/replay.rs):
# installs Debian's chromium when it is missing (CI runs as root on Debian; sudo otherwise),
# then runs the replay tests with the ignored browser test included and IAPLAN_CHROMIUM set.
set -eu
cd "$(dirname "$0")/.."

if ! command -v chromium >/dev/null 2>&1; then
    sudo=""
    if [ "$(id -u)" -ne 0 ]; then
        sudo="sudo"
    fi
    export DEBIAN_FRONTEND=noninteractive
    $sudo apt-get update -qq >/dev/null
    $sudo apt-get install -y -qq chromium >/dev/null
fi
bin="$(command -v chromium)" || { echo "chromium is not installed" >&2; exit 1; }
echo "== replay tests with $("$bin" --version 2>/dev/null | sed -n 1p)"
IAPLAN_CHROMIUM="$bin" cargo test --release -p iaplan --test replay -- --include-ignored
