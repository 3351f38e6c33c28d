#!/bin/sh
# deps.sh - make sure the Debian packages a make target needs are installed.
#
#   scripts/deps.sh build|test|bench|fuzz|firmware
#
# Checks each package with dpkg-query and installs only what is missing, with
# apt-get (through sudo when not root).  Says what it is doing and why, and
# fails with a clear message when it cannot install.  Idempotent and quiet
# when everything is present, so every make target can call it.
set -eu

build="gcc make pkg-config libc6-dev libgsl-dev libserialport-dev libsqlite3-dev libncurses-dev"
# firmware/: the ARM toolchain, its C library and the emulator (issue 18)
firmware="gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
test="$build libcmocka-dev tmux sqlite3 clang libclang-rt-14-dev clang-format groff-base man-db python3 git procps $firmware"
bench="$build python3 python3-numpy python3-scipy tmux"
fuzz="$build clang libclang-rt-14-dev"

case "${1:-build}" in
build) want=$build ;;
test) want=$test ;;
bench) want=$bench ;;
fuzz) want=$fuzz ;;
firmware) want=$firmware ;;
*) echo "deps.sh: unknown set '$1' (build, test, bench, fuzz, firmware)" >&2; exit 2 ;;
esac

missing=""
for p in $want; do
    st=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    case "$st" in
    *"install ok installed"*) ;;
    *) missing="$missing $p" ;;
    esac
done
[ -z "$missing" ] && exit 0

echo "mountlab: installing missing Debian packages:$missing" >&2
if ! command -v apt-get >/dev/null 2>&1; then
    echo "mountlab: apt-get not found; install these packages by hand:$missing" >&2
    exit 1
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then sudo="sudo"; else
        echo "mountlab: not root and no sudo; install by hand:$missing" >&2
        exit 1
    fi
fi
export DEBIAN_FRONTEND=noninteractive
# A fresh machine has empty package lists: update once, then install.
stamp=/var/lib/apt/periodic/update-success-stamp
if [ ! -d /var/lib/apt/lists ] || [ -z "$(ls /var/lib/apt/lists 2>/dev/null | grep -v -e lock -e partial)" ] ||
   ! $sudo apt-get install -y -qq --no-install-recommends $missing >/dev/null 2>&1; then
    $sudo apt-get update -qq || { echo "mountlab: apt-get update failed" >&2; exit 1; }
    $sudo apt-get install -y -qq --no-install-recommends $missing ||
        { echo "mountlab: apt-get install failed for:$missing" >&2; exit 1; }
fi
: "$stamp"
echo "mountlab: packages installed." >&2
