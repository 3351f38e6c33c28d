#!/bin/sh
# e2e_rig.sh - `mountlab rig`, `probe` and `ports` as a user runs them:
# the rig as its own process on a pty, probed over that pty and killed
# mid-stream.  Prints TAP-like lines; exits non-zero on any failure.
bin=${MOUNTLAB_BIN:-./mountlab}
tmp=$(mktemp -d)
rigpid=""
cleanup() { [ -n "$rigpid" ] && kill -9 "$rigpid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT INT TERM
n=0; fail=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
notok() { n=$((n + 1)); echo "not ok $n - $1"; fail=1; }
check() { if eval "$2"; then ok "$1"; else notok "$1"; fi; }

start_rig() { # args: extra options; sets rigpid and port
    "$bin" rig "$@" >"$tmp/rig.out" 2>"$tmp/rig.err" &
    rigpid=$!
    port=""
    for _ in $(seq 1 50); do
        # only a complete line: a read can land between the bytes of the write
        [ "$(head -n 1 "$tmp/rig.out" | wc -l)" -eq 1 ] && port=$(sed -n '1s/^port //p' "$tmp/rig.out")
        [ -n "$port" ] && break
        sleep 0.1
    done
}

# 1. the rig announces its pty on the first stdout line
start_rig --seed 5 --effect eddy_lag:tau_e=0.001
check "rig prints 'port PATH' first, and PATH is a tty" '[ -n "$port" ] && [ -c "$port" ]'

# 2. probe over that pty: handshake, 1 s at full rate, no loss
"$bin" --port "$port" probe --seconds 1 --json >"$tmp/probe.json" 2>"$tmp/probe.err"
rc=$?
check "probe over the rig's pty exits 0" '[ $rc -eq 0 ]'
check "probe reports protocol 1, no CRC errors, nothing dropped" \
    'grep -q "\"protocol\": 1," "$tmp/probe.json" && grep -q "\"crc_errors\": 0," "$tmp/probe.json" && grep -q "\"dropped\": 0," "$tmp/probe.json" && grep -q "\"samples_lost\": 0," "$tmp/probe.json"'
samples=$(sed -n 's/.*"samples": \([0-9]*\),.*/\1/p' "$tmp/probe.json")
check "probe streamed thousands of samples ($samples)" '[ "${samples:-0}" -gt 5000 ]'
check "probe's descriptor names the firmware and the coil limit" \
    'grep -q "\"firmware\": \"mountlab-vrig 1\"" "$tmp/probe.json" && grep -q "\"coil_limit_a\": 2.6" "$tmp/probe.json"'

# 3. the rig killed with SIGKILL mid-stream: probe fails at run time (exit 1), naming the loss
"$bin" --port "$port" probe --seconds 20 >"$tmp/p2.out" 2>"$tmp/p2.err" &
ppid=$!
sleep 1
kill -9 "$rigpid"; wait "$rigpid" 2>/dev/null; rigpid=""
wait "$ppid"; rc=$?
check "probe exits 1 when the rig dies mid-stream" '[ $rc -eq 1 ]'
check "and says the link was lost" 'grep -q "lost" "$tmp/p2.err"'

# 4. refusals: an unknown effect, a bad rate (exit 2, message names it)
"$bin" rig --effect no_such_effect >/dev/null 2>"$tmp/e1"; rc=$?
check "rig refuses an unknown effect with exit 2" '[ $rc -eq 2 ] && grep -q "no_such_effect" "$tmp/e1"'
"$bin" rig --rate 10 >/dev/null 2>"$tmp/e2"; rc=$?
check "rig refuses a 10 Hz rate with exit 2" '[ $rc -eq 2 ] && grep -q "rate" "$tmp/e2"'

printf 'K_r = 200\n# a stiffer rubber\n' >"$tmp/good.params"
printf 'K_r = lots\n' >"$tmp/bad.params"
start_rig --params "$tmp/good.params" --rate 5000 --seed 1
check "rig takes --params FILE and --rate 5000" '[ -n "$port" ]'
"$bin" --port "$port" probe --seconds 0.5 --json >"$tmp/p5.json" 2>&1
check "and advertises 5000 Hz" 'grep -q "\"rate_hz\": 5000," "$tmp/p5.json"'
kill "$rigpid"; wait "$rigpid" 2>/dev/null; rc=$?; rigpid=""
check "rig exits 0 on SIGTERM" '[ $rc -eq 0 ]'
"$bin" rig --params "$tmp/bad.params" >/dev/null 2>"$tmp/e4"; rc=$?
check "rig refuses a bad parameter file with exit 2, naming file and line" '[ $rc -eq 2 ] && grep -q "bad.params:1" "$tmp/e4"'

# 5. the default port is the built-in rig; ports lists without failing
"$bin" probe --seconds 0.5 >"$tmp/p3.out" 2>&1; rc=$?
check "probe on the default port (sim) exits 0" '[ $rc -eq 0 ] && grep -q "0 CRC errors" "$tmp/p3.out"'
"$bin" ports >"$tmp/ports.out" 2>&1; rc=$?
check "ports exits 0" '[ $rc -eq 0 ]'
"$bin" --port /dev/does-not-exist probe >/dev/null 2>"$tmp/e3"; rc=$?
check "probe on a missing port is refused, naming it" '[ $rc -ne 0 ] && grep -q "does-not-exist" "$tmp/e3"'

# 6. drivers/proto.c is firmware code: it compiles freestanding and needs
#    nothing from a C library but memcpy/memset (no malloc, no stdio, no libm)
if cc -std=c11 -ffreestanding -Wall -Wextra -Werror -I. -c drivers/proto.c -o "$tmp/proto.o" 2>"$tmp/cc.err"; then
    undef=$(nm -u "$tmp/proto.o" | awk '{print $2}' | grep -v -E '^(memcpy|memset)$' | tr '\n' ' ')
    check "proto.c compiles freestanding and uses only memcpy/memset${undef:+ (also: $undef)}" '[ -z "$undef" ]'
else
    notok "proto.c compiles freestanding ($(head -1 "$tmp/cc.err"))"
fi

exit $fail
