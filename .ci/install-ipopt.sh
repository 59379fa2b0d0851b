#!/bin/sh
# Installs what `cargo build -p iaplan-optim --features ipopt` needs on Debian 12 (or a
# Debian-derived image): IPOPT itself, and the tools ipopt-sys's build script uses to compile
# its C++ shim (cmake, g++) and generate bindings (libclang for bindgen; libssl-dev and
# zlib1g-dev for its curl build dependency). Idempotent and quiet: does nothing when every
# package is already installed. Linking is set up in the repository (.cargo/config.toml and
# build-support/pkgconfig/ipopt.pc), nothing else on the system is changed.
set -eu

packages="coinor-libipopt-dev pkg-config cmake make g++ libclang-dev libssl-dev zlib1g-dev"

missing=""
for p in $packages; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep "install ok installed" >/dev/null; then
        missing="$missing $p"
    fi
done
[ -z "$missing" ] && exit 0

sudo=""
if [ "$(id -u)" -ne 0 ]; then
    sudo="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq >/dev/null
# shellcheck disable=SC2086 # word splitting of the package list is intended
$sudo apt-get install -y -qq --no-install-recommends $missing >/dev/null
