#!/bin/sh
# e2e_hostile.sh - issue 14: a fake rig that speaks the protocol but
# misbehaves (tests/hostile_rig.py, on a real pty) against `mountlab probe`
# and `mountlab run`: absurd descriptors, frames that contradict them, wild
# sample and ACK indices, stalls at every stage of a sweep, hangups, reboots,
# floods, bit flips, duplicates, fault storms.  Per scenario: no hang (a
# bound), no crash, the documented exit status, a message naming the cause,
# strict JSON, and for runs a sound store (integrity, finite data, every
# session closed, an event saying why).  About a minute.
M=${MOUNTLAB_BIN:-./mountlab}
if ! command -v python3 >/dev/null 2>&1; then
    echo "not ok 1 - python3 is needed for tests/hostile_rig.py (scripts/deps.sh test installs it)"
    exit 1
fi
exec python3 "$(dirname "$0")/hostile_rig.py" "$M"
