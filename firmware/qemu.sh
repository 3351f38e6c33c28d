#!/bin/sh
# qemu.sh [--effect NAME[:P=V,...]]... [--seed N] [--no-noise] - boot the
# emulated firmware (build/firmware/qemu/mountlab-qemu.elf, `make firmware`)
# in qemu-system-arm's netduinoplus2 machine (an STM32F405) with its USART2
# on a new pseudo-terminal.  Prints `port PATH` as its first line, like
# `mountlab rig`, then serves until killed (SIGTERM/SIGINT: exit 0).
# Options reach the firmware on QEMU's semihosting command line; a bad one
# is refused by the firmware itself (the message on stderr, exit 2).
#   MOUNTLAB_FW_ELF   another image (default: this checkout's build)
#   MOUNTLAB_QEMU_ARGS extra QEMU options (firmware/bench.sh adds -icount)
here=$(cd "$(dirname "$0")" && pwd)
elf=${MOUNTLAB_FW_ELF:-$here/../build/firmware/qemu/mountlab-qemu.elf}
usage() { echo "usage: firmware/qemu.sh [--effect NAME:P=V]... [--seed N] [--no-noise]${1:+ ($1)}" >&2; exit 2; }
semi="arg=mountlab-qemu"
while [ $# -gt 0 ]; do
    case $1 in
    --effect|--seed|--bench)
        [ $# -ge 2 ] || usage "$1 needs a value"
        case $2 in *" "*) usage "$1: no spaces in '$2'" ;; esac
        semi="$semi,arg=$1,arg=$(printf '%s' "$2" | sed 's/,/,,/g')"; shift 2 ;;
    --no-noise) semi="$semi,arg=$1"; shift ;;
    *) usage "unknown option '$1'" ;;
    esac
done
[ -f "$elf" ] || { echo "qemu.sh: no firmware image $elf (run make firmware)" >&2; exit 1; }
command -v qemu-system-arm >/dev/null || { echo "qemu.sh: qemu-system-arm not found (scripts/deps.sh firmware)" >&2; exit 1; }
err=$(mktemp)
pid=""
finish() { [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null; rm -f "$err"; exit "${1:-0}"; }
trap 'finish 0' TERM INT HUP
# USART1 is QEMU's first serial port: the firmware talks on USART2, the second
# shellcheck disable=SC2086
qemu-system-arm -M netduinoplus2 -display none -monitor none -serial null -serial pty \
    -semihosting-config enable=on,target=native,$semi $MOUNTLAB_QEMU_ARGS -kernel "$elf" >"$err" 2>&1 &
pid=$!
# the port once the firmware has accepted its options (it says so on the
# semihosting console), so a refused option never shows a port
port=""
i=0
while [ $i -lt 200 ] && [ -z "$port" ]; do
    grep -q 'mountlab-qemu: options accepted' "$err" &&
        port=$(sed -n 's/.*char device redirected to \(\/dev\/pts\/[0-9]*\) (label serial1).*/\1/p' "$err")
    if [ -z "$port" ]; then
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.05
    fi
    i=$((i + 1))
done
if [ -z "$port" ]; then
    wait "$pid" 2>/dev/null; rc=$?
    pid=""
    grep -v -e 'char device redirected' "$err" >&2
    [ $rc -eq 0 ] && rc=1
    grep -q 'mountlab-qemu:' "$err" && rc=2
    finish $rc
fi
echo "port $port"
# from here on, QEMU's own messages go to our stderr as they come
tail -n +1 -f "$err" 2>/dev/null | grep --line-buffered -v -e 'char device redirected' -e 'options accepted' >&2 &
tailpid=$!
wait "$pid"; rc=$?
pid=""
kill "$tailpid" 2>/dev/null
finish $rc
