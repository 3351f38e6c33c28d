#!/bin/sh
# e2e_firmware.sh - the STM32F405 firmware (issue 18) end to end: `make
# firmware` builds both boards warning-free within flash and RAM; the
# emulated board boots in qemu-system-arm (firmware/qemu.sh) and the
# console, probe, run and diagnose work against it as against the virtual
# rig; tests/fw_console.py checks the rig-side rules (power-on, watchdog,
# interlocks, SET_FREQ 0, a hostile console); the transmissibility test and
# the adaptive cancellation run on it (issue 24).  Prints TAP-like lines.
#
# The emulated board runs in real time on a shared host: a sweep that the
# host starved of CPU (the firmware reports OVERRUN, a command times out) is
# run again, at most twice, and the test says so; nothing here asserts a duration.
M=${MOUNTLAB_BIN:-./mountlab}
tmp=$(mktemp -d)
qpid=""
cleanup() { [ -n "$qpid" ] && kill "$qpid" 2>/dev/null && wait "$qpid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT INT TERM
n=0; fail=0; failed=""
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); fail=1; failed="$failed
not ok $n - $1"; echo "not ok $n - $1"; [ -n "$2" ] && printf '%s\n' "$2" | sed 's/^/#   /'; }
check() { if eval "$2"; then ok "$1"; else nok "$1" "$3"; fi; }

# 1. both boards build, warning-free (-Werror), within the budget
out=$(make --no-print-directory firmware 2>&1); rc=$?
sizes=$(echo "$out" | grep '^firmware: ')
echo "$sizes" | sed 's/^/# /'
check "make firmware builds both boards (-Wall -Wextra -Werror)" '[ $rc -eq 0 ] && [ "$(echo "$sizes" | grep -c " ok$")" -eq 2 ]' "$out"
check "and drivers/proto.c compiled freestanding for the target" '[ -f build/firmware/qemu/proto.o ] && [ -f build/firmware/f405/proto.o ]'

# start firmware/qemu.sh [ARGS]; sets $port and $qpid
boot() {
    stop
    : >"$tmp/q.out"
    firmware/qemu.sh "$@" >"$tmp/q.out" 2>"$tmp/q.err" &
    qpid=$!
    port=""; i=0
    while [ $i -lt 100 ] && [ -z "$port" ]; do
        [ "$(head -n 1 "$tmp/q.out" | wc -l)" -eq 1 ] && port=$(sed -n '1s/^port //p' "$tmp/q.out")
        [ -z "$port" ] && sleep 0.1
        i=$((i + 1))
    done
}
stop() { [ -n "$qpid" ] && kill "$qpid" 2>/dev/null && wait "$qpid" 2>/dev/null; qpid=""; }
console() { # SCENARIO: tests/fw_console.py's lines become ours
    python3 tests/fw_console.py "$port" "$@" >"$tmp/c.out" 2>&1; crc=$?
    while IFS= read -r line; do
        case $line in
        "ok "*) ok "$1: ${line#ok * - }" ;;
        "not ok "*) nok "$1: ${line#not ok * - }" ;;
        *) echo "# $line" ;;
        esac
    done <"$tmp/c.out"
    [ $crc -eq 0 ] || [ -s "$tmp/c.out" ] || nok "$1: fw_console.py failed to run (exit $crc)"
    # a scenario that crashed part-way printed its 'ok' lines and a traceback: that is a failure
    ! grep -q '^Traceback' "$tmp/c.out" || nok "$1: fw_console.py crashed (exit $crc)"
}
rows() { awk '$1 ~ /^[0-9.]+$/ && NF == 8' "$1"; }
resid_stats() { rows "$1" | awk '{ r = $8 < 0 ? -$8 : $8; if (r > m) m = r; if (r < 3) k++; n++ }
                              END { printf "%d %d %g\n", n, k, m }'; }
# run SCRIPT DB: mountlab run against the firmware; up to twice more if the
# host starved QEMU (the firmware said OVERRUN, or a command timed out)
run() {
    tries=0
    while :; do
        "$M" --db "$2" --port "$port" run "$1" >"$tmp/out" 2>"$tmp/err"; rrc=$?
        [ $rrc -ne 0 ] && [ $tries -lt 2 ] && grep -q -e 'timed out' -e 'overrun' "$tmp/err" || break
        tries=$((tries + 1))
        echo "# the host starved QEMU (overrun or timeout): running $(basename "$1") once more"
        grep -e 'overrun' -e 'timed out' "$tmp/err" | head -3 | sed 's/^/#   /'
    done
}

# 2. boot: `port PATH` first, a tty; power-on safety on the fresh boot
boot --seed 5
check "qemu.sh prints 'port PATH' first, and PATH is a tty" '[ -n "$port" ] && [ -c "$port" ]' "$(cat "$tmp/q.out" "$tmp/q.err")"
[ -n "$port" ] || { echo "# no emulator: the rest cannot run"; exit 1; }
console poweron

# 3. probe: zero loss at the advertised rate, measured on the host's clock too
"$M" --port "$port" probe --seconds 2 --json >"$tmp/probe.json" 2>"$tmp/probe.err"; rc=$?
for _ in 1 2; do
    grep -q '"samples_lost": 0,' "$tmp/probe.json" && break
    echo "# the host starved QEMU (samples skipped: OVERRUN): probing once more"
    echo "#   $(cat "$tmp/probe.json")"
    "$M" --port "$port" probe --seconds 2 --json >"$tmp/probe.json" 2>"$tmp/probe.err"; rc=$?
done
echo "# $(cat "$tmp/probe.json")"
adv=$(sed -n 's/.*"rig": {.*"rate_hz": \([0-9.]*\), "channels".*/\1/p' "$tmp/probe.json")
check "probe exits 0 against the firmware" '[ $rc -eq 0 ]' "$(cat "$tmp/probe.err")"
check "probe: the firmware names itself and advertises ${adv:-?} Hz (at least 5000)" \
    'grep -q "\"firmware\": \"mountlab-qemu 1\"" "$tmp/probe.json" && [ "${adv%.*}" -ge 5000 ]'
check "probe: no CRC errors, nothing dropped, no sample lost" \
    'grep -q "\"crc_errors\": 0," "$tmp/probe.json" && grep -q "\"dropped\": 0," "$tmp/probe.json" && grep -q "\"samples_lost\": 0," "$tmp/probe.json"'

# 4. a scripted stiffness and actuator sweep agrees with the model within its standard errors
cat >"$tmp/nominal.txt" <<'EOF'
set settle 0.2
set dwell 0.2 4cycles
set bias 1
set amp 0.25
sweep stiffness 8 80 4 log
set osc 0.2
sweep actuator 8 80 3
EOF
run "$tmp/nominal.txt" "$tmp/a.db"
read -r steps within maxr <<EOF2
$(resid_stats "$tmp/out")
EOF2
check "stiffness + actuator sweep: $steps steps, $within within 3 standard errors of eqs. 4.23/4.24 (max $maxr)" \
    '[ $rrc -eq 0 ] && [ "$steps" -eq 7 ] && [ "$within" -ge 6 ] && awk -v m="$maxr" "BEGIN { exit !(m < 4.5) }"' "$(cat "$tmp/out" "$tmp/err")"

# 5. a tuning sweep with an uploaded controller (second-order sections) matches
#    eq. 4.18 with the controller as the rig runs it: sampled at the rig's rate,
#    its output held for a period (`mountlab model tuning --fs`, core/tf.h).
#    A strong controller, so that it visibly moves the stiffness.
H="2*(s+90)^2/(s*(s+240))"
cat >"$tmp/tuning.txt" <<EOF
set settle 0.2
set dwell 0.2 4cycles
set bias 1
set amp 0.1
set controller "$H"
sweep tuning 5 60 4
EOF
run "$tmp/tuning.txt" "$tmp/a.db"
fs=${adv%.*}
rows "$tmp/out" | while read -r f mag mse ph pse _; do
    "$M" model tuning --freq "$f" --controller "$H" --fs "${fs:-5000}" --csv |
        awk -F, -v m="$mag" -v ms="$mse" -v p="$ph" -v ps="$pse" 'NR == 2 {
            dm = (m - $4) / ms; dp = (p - $5) / ps; if (dm < 0) dm = -dm; if (dp < 0) dp = -dp
            printf "%s %g %g %g\n", $1, m, $4, (dm > dp ? dm : dp) }'
done >"$tmp/tuning.cmp"
sed 's/^/# freq, measured |K|, eq. 4.18 sampled, worst deviation in standard errors: /' "$tmp/tuning.cmp"
read -r steps within maxr <<EOF2
$(awk '{ if ($4 > m) m = $4; if ($4 < 3) k++; n++ } END { printf "%d %d %g", n, k, m }' "$tmp/tuning.cmp")
EOF2
check "tuning sweep with the controller uploaded: $steps steps, $within within 3 standard errors of eq. 4.18 with the sampled controller (max $maxr)" \
    '[ $rrc -eq 0 ] && [ "$steps" -eq 4 ] && [ "$within" -ge 3 ] && awk -v m="$maxr" "BEGIN { exit !(m < 4.5) }"' "$(cat "$tmp/out" "$tmp/err")"
# and the controller did act: at 5 Hz it stiffens the mount by about 12% over eq. 4.23
k5=$(rows "$tmp/out" | awk 'NR == 1 { print $2 }')
s5=$("$M" model stiffness --freq 5 --csv | awk -F, 'NR == 2 { print $4 }')
check "the uploaded controller ran: |K| at 5 Hz is $k5 N/mm against $s5 without it" \
    'awk -v k="$k5" -v s="$s5" "BEGIN { exit !(k != \"\" && k > 1.08 * s) }"'

# 5b. issue 24: the transmissibility test through the firmware.  A passive
#     sweep agrees with eq. 4.30 (a settle of 8 s: the engine mass's mode
#     rings down in about a second); then the adaptive cancellation at 20 Hz
#     (core/anc.c in float on the board): F_T at the frequency >= 30 dB
#     down within 2 s of adapt on, the current within the interlocks.
cat >"$tmp/trans.txt" <<'EOF'
set bias 1
set settle 8
set dwell 0.5 6cycles
sweep transmissibility at 4,12,25 forces 10
EOF
run "$tmp/trans.txt" "$tmp/t.db"
read -r steps within maxr <<EOF2
$(resid_stats "$tmp/out")
EOF2
gap=$(rows "$tmp/out" | awk '{ s += $8 * $8; k++ } END { printf "%.3g", k ? sqrt(s / k) : 99 }')
check "transmissibility sweep through the firmware: $steps steps agree with eq. 4.30 (max |resid| $maxr, gap $gap)" \
    '[ $rrc -eq 0 ] && [ "$steps" -eq 3 ] && awk -v m="$maxr" -v g="$gap" "BEGIN { exit !(m < 4 && g < 2) }"' "$(cat "$tmp/out" "$tmp/err")"
cat >"$tmp/anc.txt" <<'EOF'
set test transmissibility
set bias 1
set force 10
set freq 20
wait 4
set settle 0
stream 0.5
adapt on 0.2
stream 2
stream 0.5
adapt off
EOF
run "$tmp/anc.txt" "$tmp/n.db"
db=$(rows "$tmp/out" | awk '{ m[++k] = $2 } END { if (k == 3 && m[1] > 0 && m[3] > 0) printf "%.1f", 20 * log(m[3] / m[1]) / log(10); else print "none" }')
cur=$("$M" --db "$tmp/n.db" export 1 --csv - 2>/dev/null |
      awk -F, '!/^#/ && $1 ~ /^[0-9]/ { if (mn == "" || $9 < mn) mn = $9; if ($9 > mx) mx = $9 } END { print mn, mx }')
anc_ok() {
    [ $rrc -eq 0 ] && [ "$db" != none ] && awk -v d="$db" 'BEGIN { exit !(d <= -30) }' &&
        echo "$cur" | awk '{ exit !($1 > 0 && $2 < 2.0) }' && grep -q 'adaptive cancellation converged at 20 Hz' "$tmp/err"
}
check "adaptive cancellation on the firmware: F_T at 20 Hz $db dB within 2 s (>= 30 dB down), current $cur A within 0..2 A" \
    'anc_ok' "$(cat "$tmp/out" "$tmp/err" | tail -12)"

# 6. the rig-side rules through a console written from the protocol document
console watchdog
console interlocks
console hostile 18
"$M" --port "$port" probe --seconds 0.5 --json >"$tmp/p2.json" 2>&1; rc=$?
check "after the hostile console, probe still passes" '[ $rc -eq 0 ]' "$(cat "$tmp/p2.json")"
# issue 22: QEMU has no cycle counter: the measured figure is absent, not 0
check "under QEMU the firmware reports no measured cycles (fw_cycles_per_sample null)" \
    'grep -q "\"fw_cycles_per_sample\": null" "$tmp/p2.json"' "$(cat "$tmp/p2.json")"

# 7. a hidden effect in the emulated plant is named by diagnose
boot --seed 7 --effect eddy_lag:tau_e=0.002
"$M" --port "$port" probe --seconds 0.5 >/dev/null 2>&1 # QEMU's first second translates code: warm up
cat >"$tmp/diag.txt" <<'EOF'
set settle 0.2
set dwell 0.2 4cycles
set bias 1
set amp 0.25
sweep stiffness 8 80 4 log
set osc 0.2
sweep actuator 8 60 5 log
EOF
run "$tmp/diag.txt" "$tmp/d.db"
sid=$(sqlite3 "$tmp/d.db" 'SELECT max(id) FROM sessions' 2>/dev/null)
j=$("$M" --db "$tmp/d.db" diagnose "${sid:-1}" --json 2>&1)
echo "# $(echo "$j" | head -c 300)"
named=$(echo "$j" | grep -o '"effects": \[[^]]*\]' | grep -o '"name": "[a-z_]*"' | sed 's/"name": "\(.*\)"/\1/' | tr '\n' ' ')
check "hidden eddy_lag (tau_e 2 ms): the sweep runs ($rrc) and diagnose names it, alone ('$named')" \
    '[ $rrc -eq 0 ] && [ "$named" = "eddy_lag " ]' "$(cat "$tmp/err")"
lo=$(echo "$j" | sed -n 's/.*"ci95": {"tau_e": \[\([0-9.e-]*\), \([0-9.e-]*\)\]}.*/\1/p')
hi=$(echo "$j" | sed -n 's/.*"ci95": {"tau_e": \[\([0-9.e-]*\), \([0-9.e-]*\)\]}.*/\2/p')
# the session is not bit-identical from run to run (when commands land on
# the emulated board's clock depends on the host's load), so not "inside the
# 95% interval" (a miss one run in twenty) but within 3 of its half-widths
# of the centre: about 5.9 standard errors (issue 22)
check "and the true tau_e is within 3 half-widths of its 95% interval ($lo .. $hi)" \
    'awk -v a="$lo" -v b="$hi" "BEGIN { m = (a + b) / 2; h = (b - a) / 2; d = 0.002 - m; if (d < 0) d = -d
                                        exit !(a != \"\" && h >= 0 && d <= 3 * h) }"'
stop

# 8. a clocked effect in the emulated plant: stiffness_drift runs on the
#    board's sample clock (sample i at i/rate since power-on), so K_r is
#    above nominal by rate*t and grows from one step to the next
boot --seed 9 --effect stiffness_drift:rate=0.01
cat >"$tmp/drift.txt" <<'EOF'
set settle 0.2
set dwell 0.2 4cycles
set bias 1
set amp 0.25
sweep stiffness 10 20 2
EOF
run "$tmp/drift.txt" "$tmp/r.db"
rows "$tmp/out" | sed 's/^/# stiffness_drift rate 0.01\/s: /'
read -r dsteps dmin r1 r2 <<EOF2
$(rows "$tmp/out" | awk '{ r = $2 / $6; if (n == 0 || $8 < m) m = $8; n++; q[n] = r }
                      END { printf "%d %g %.6f %.6f", n, m, q[1], q[2] }')
EOF2
check "qemu.sh --effect stiffness_drift:rate=0.01 is accepted and stiffens the plant: $dsteps steps, |K| beyond eq. 4.23 by at least $dmin standard errors" \
    '[ $rrc -eq 0 ] && [ "$dsteps" -eq 2 ] && awk -v m="$dmin" "BEGIN { exit !(m > 20) }"' "$(cat "$tmp/out" "$tmp/err" "$tmp/q.err")"
check "and the drift grows with the session clock: |K|/model $r1 then $r2" \
    'awk -v a="$r1" -v b="$r2" "BEGIN { exit !(a > 1.001 && b > a + 0.002) }"'
stop

# 9. a bad option is refused by the firmware itself (exit 2, named)
firmware/qemu.sh --effect no_such_effect >"$tmp/o" 2>"$tmp/e"; rc=$?
check "qemu.sh refuses an unknown effect with exit 2, naming it" '[ $rc -eq 2 ] && grep -q no_such_effect "$tmp/e"' "$(cat "$tmp/o" "$tmp/e")"

# the failures again, last, where a runner that shows only the tail sees them
[ -n "$failed" ] && printf '# failed:%s\n' "$failed"
exit $fail
