#!/bin/sh
# busy.sh CMD... - run CMD on a busy machine: two CPU-bound processes run
# beside it for its whole length, and are killed when it ends (or when
# busy.sh is interrupted).  Exits with CMD's status.
#
#   scripts/busy.sh make test
#   BUSY_HOGS=4 scripts/busy.sh sh tests/e2e_diagnose.sh
#
# A real lab PC runs other work while the console records: every test must
# pass like this (issue 22: a 95% interval checked on a virtual-rig session
# failed once another CPU-bound job ran beside `make test`).  BUSY_HOGS sets
# how many processes (default 2, one per core of the 2-core reference box).
set -u
if [ $# -eq 0 ]; then
    echo "usage: scripts/busy.sh CMD... (runs CMD with BUSY_HOGS CPU-bound processes beside it)" >&2
    exit 2
fi
nhogs=${BUSY_HOGS:-2}
case "$nhogs" in '' | *[!0-9]*) echo "busy.sh: BUSY_HOGS must be a count, not '$nhogs'" >&2; exit 2 ;; esac
hogs=""
stop() { [ -n "$hogs" ] && kill $hogs 2>/dev/null; wait $hogs 2>/dev/null; hogs=""; }
trap 'stop' EXIT
trap 'stop; exit 130' INT
trap 'stop; exit 143' TERM HUP
k=0
while [ $k -lt "$nhogs" ]; do
    sh -c 'while :; do :; done' </dev/null >/dev/null 2>&1 &
    hogs="$hogs $!"
    k=$((k + 1))
done
echo "busy.sh: $nhogs CPU-bound processes beside: $*" >&2
"$@"
rc=$?
stop
exit $rc
