#!/bin/sh
# e2e_anc.sh - adaptive cancellation at one frequency on the virtual rig
# (issue 24, stage 3): the rig's narrowband filtered-x LMS (core/anc.h),
# started and stopped by script lines, its secondary path F_T/I from the
# model with the engine mass on the mount (eq. 4.30).
#
# Against a `mountlab rig --trace` in its own process, through the pty:
#   - 10 N of engine force at 20 Hz: the optimum (0.097 A) is inside the
#     limits; F_T at the frequency falls by >= 30 dB within 2 s of `adapt on`
#     (the window 2.0-2.5 s after it, against the passive window before);
#   - the frequency steps by 5% (20 -> 21 Hz): the cancellation follows, F_T
#     again >= 30 dB below the passive level within 2 s;
#   - with the secondary path's phase 60 degrees wrong it still converges
#     (more slowly) or stops itself and says why; 120 degrees wrong it stops
#     itself, and the event says why;
#   - 150 N, where the optimum (1.45 A) is beyond the 0.98 A the interlocks
#     leave: it saturates and says so, and keeps what the coil may give;
#   - with the shaker imposing x_e, the session's own actuator step is the
#     secondary path (measured): F_T >= 30 dB down within 2 s again;
#   - the rig's trace and the recorded current prove no interlock crossed:
#     |W| never above its limit, the coil current between 0 and 2.0 A.
# Every wait is bounded by the script's own durations; no timing assertion
# other than what the recorded samples' clock says.
M=${MOUNTLAB_BIN:-./mountlab}
n=0; bad=0
tmp=$(mktemp -d)
rigpid=""
cleanup() { [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "$2" ] && printf '%s\n' "$2" | sed 's/^/#   /'; }
rows() { awk '$1 ~ /^[0-9.]+$/ && NF == 8' "$1"; }

start_rig() {
    rm -f "$tmp/rig.out"
    : >"$tmp/rig.out"
    "$M" rig --seed 3 --trace "$tmp/trace.txt" >"$tmp/rig.out" 2>"$tmp/rig.err" &
    rigpid=$!
    i=0; rigport=""
    while [ $i -lt 50 ] && [ -z "$rigport" ]; do
        [ "$(tail -c 1 "$tmp/rig.out" 2>/dev/null | od -An -tx1 | tr -d ' ')" = 0a ] &&
            rigport=$(awk '$1 == "port" { print $2; exit }' "$tmp/rig.out" 2>/dev/null)
        [ -z "$rigport" ] && sleep 0.1
        i=$((i + 1))
    done
}
stop_rig() { [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null && wait "$rigpid" 2>/dev/null; rigpid=""; }

# the script's checker knows the line
printf 'adapt on\n' | "$M" run - --check >"$tmp/c1" 2>&1
rc1=$?
printf 'set test transmissibility\nset bias 1\nset force 10\nset freq 20\nadapt on 0.2 60\nadapt off\nadapt sideways\n' |
    "$M" run - --check >"$tmp/c2" 2>&1
rc2=$?
if [ $rc1 -eq 2 ] && grep -q "needs an excitation to cancel" "$tmp/c1" && [ $rc2 -eq 2 ] &&
    grep -q ":7: expected 'adapt on \[TAU \[SKEW_DEG\]\] | adapt off', not 'adapt sideways'" "$tmp/c2" &&
    ! grep -q ':5:\|:6:' "$tmp/c2"; then
    ok "the checker knows 'adapt on [TAU [SKEW]]' and 'adapt off' (exit 2 naming the line)"
else
    nok "the checker knows 'adapt on|off'" "$(cat "$tmp/c1" "$tmp/c2")"
fi

# ---- cancellation, then a 5% frequency step ------------------------------
start_rig
cat >"$tmp/a.txt" <<'EOF'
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
set freq 21
stream 2
stream 0.5
adapt off
EOF
"$M" --db "$tmp/a.db" --port "$rigport" run "$tmp/a.txt" >"$tmp/a.out" 2>"$tmp/a.err"
rc=$?
stop_rig
mags=$(rows "$tmp/a.out" | awk '{ printf "%s ", $2 }')
set -- $mags
if [ $rc -eq 0 ] && [ $# -eq 5 ] && awk -v p="$1" -v a="$3" 'BEGIN { exit !(20 * log(a / p) / log(10) <= -30) }'; then
    ok "F_T at 20 Hz falls >= 30 dB within 2 s ($(awk -v p="$1" -v a="$3" 'BEGIN { printf "%.1f", 20 * log(a / p) / log(10) }') dB; the optimum 0.097 A fits)"
else
    nok "F_T at 20 Hz falls >= 30 dB within 2 s" "rc=$rc T_r $mags $(tail -5 "$tmp/a.err")"
fi
if [ $# -eq 5 ] && awk -v p="$1" -v a="$5" 'BEGIN { exit !(20 * log(a / p) / log(10) <= -30) }'; then
    ok "a 5% frequency step (20 -> 21 Hz) is followed: $(awk -v p="$1" -v a="$5" 'BEGIN { printf "%.1f", 20 * log(a / p) / log(10) }') dB within 2 s of it"
else
    nok "a 5% frequency step is followed" "T_r $mags"
fi
if grep -q 'adaptive cancellation converged at 20 Hz: |F_T| .* N (-[3-9][0-9].[0-9] dB), |I| .* A of 0.98 A; the model.s optimum 0.0967 A' "$tmp/a.err"; then
    ok "the run says the cancellation converged, with F_T in dB, the current against its limit and the model's optimum"
else
    nok "the run says the cancellation converged" "$(grep -i adapt "$tmp/a.err" | head -5)"
fi
# the trace: every line's |W| within its limit and the current within (0, 2.0) A
# ("ANC STATE WHY |W| w A limit L A |F_T| f N current LO..HI A"; the first line of an
#  adaptation has seen no sample yet: inf..-inf)
tr=$(awk '$1 == "ANC" { w = $5; lim = $8; split($14, r, "\\.\\."); k++; if (w > lim + 1e-12) bad++
                         if (r[1] != "inf") { c++; if (r[1] + 0 <= 0 || r[2] + 0 >= 2.0) bad++ } }
          END { printf "%d %d %d", k, bad, c }' "$tmp/trace.txt")
set -- $tr
"$M" --db "$tmp/a.db" export 1 --csv "$tmp/a.csv" >/dev/null 2>&1
cur=$(awk -F, '!/^#/ && $1 ~ /^[0-9]/ { if (mn == "" || $9 < mn) mn = $9; if ($9 > mx) mx = $9 } END { print mn, mx }' "$tmp/a.csv")
if [ "$1" -ge 2 ] && [ "$2" = 0 ] && [ "$3" -ge 1 ] && echo "$cur" | awk '{ exit !($1 > 0 && $2 < 2.0) }' &&
    grep -q '^SET_ANC - ok$' "$tmp/trace.txt"; then
    ok "no interlock crossed: the rig's trace ($1 ANC lines, |W| within its limit, the current within 0..2 A) and the recorded current ($cur A)"
else
    nok "no interlock crossed" "trace '$tr' current '$cur' $(grep ANC "$tmp/trace.txt" | head -5)"
fi

# ---- the secondary path wrong -------------------------------------------
start_rig
cat >"$tmp/w.txt" <<'EOF'
set test transmissibility
set bias 1
set force 10
set freq 20
wait 3
adapt on 0.2 60
wait 4
adapt off
wait 1
adapt on 0.2 120
wait 4
EOF
"$M" --db "$tmp/w.db" --port "$rigport" run "$tmp/w.txt" >"$tmp/w.out" 2>"$tmp/w.err"
rc=$?
stop_rig
if [ $rc -eq 0 ] && grep -q 'adaptive cancellation converged at 20 Hz' "$tmp/w.err"; then
    ok "the secondary path 60 degrees wrong: it still converges"
elif [ $rc -eq 0 ] && grep -q 'adaptive cancellation diverged, stopped itself' "$tmp/w.err"; then
    ok "the secondary path 60 degrees wrong: it stops itself and says why"
else
    nok "the secondary path 60 degrees wrong: converges or stops itself" "rc=$rc $(grep -i adapt "$tmp/w.err" | head)"
fi
if awk '/adapt off|off at/ { seen = 1 } seen && /adaptive cancellation diverged, stopped itself: (F_T grew|held at the limit, F_T not falling)/ { f = 1 } END { exit !f }' "$tmp/w.err"; then
    ok "120 degrees wrong: it stops itself, and the event says why"
else
    nok "120 degrees wrong: it stops itself, and the event says why" "$(grep -i adapt "$tmp/w.err" | head)"
fi

# ---- the optimum beyond the limits --------------------------------------
start_rig
cat >"$tmp/s.txt" <<'EOF'
set test transmissibility
set bias 1
set force 150
set freq 20
wait 3
adapt on 0.2
wait 3
EOF
"$M" --db "$tmp/s.db" --port "$rigport" run "$tmp/s.txt" >"$tmp/s.out" 2>"$tmp/s.err"
rc=$?
stop_rig
tr=$(awk '$1 == "ANC" { w = $5; lim = $8; if (w > lim + 1e-12) bad++; k++ } END { printf "%d %d", k, bad }' "$tmp/trace.txt")
if [ $rc -eq 0 ] && grep -q 'adaptive cancellation saturated at 20 Hz: .* of 0.98 A; the model.s optimum 1.45 A (beyond the limit)' "$tmp/s.err" &&
    [ "${tr#* }" = 0 ]; then
    ok "150 N: the optimum 1.45 A is beyond the limit; it saturates at 0.98 A and says so"
else
    nok "150 N: it saturates and says so" "rc=$rc trace '$tr' $(grep -i 'adapt\|fault' "$tmp/s.err" | head)"
fi

# ---- the secondary path measured: the shaker imposes x_e, so an actuator
#      step of the session measures F_T/I (eq. 4.24) itself ---------------
cat >"$tmp/m.txt" <<'EOF'
set bias 1
set osc 0.2
set dwell 0.5 6cycles
sweep actuator at 20
set test stiffness
set amp 0.02
set freq 20
wait 2
set settle 0
stream 0.5
adapt on 0.2
stream 2
stream 0.5
EOF
"$M" --db "$tmp/m.db" --port sim run "$tmp/m.txt" >"$tmp/m.out" 2>"$tmp/m.err"
rc=$?
mags=$(rows "$tmp/m.out" | awk '{ printf "%s ", $2 }')
set -- $mags
if [ $rc -eq 0 ] && [ $# -eq 4 ] && awk -v p="$2" -v a="$4" 'BEGIN { exit !(20 * log(a / p) / log(10) <= -30) }' &&
    grep -q 'adaptive cancellation converged at 20 Hz: .*secondary path measured (actuator step)' "$tmp/m.err"; then
    ok "with the session's actuator step as the secondary path (stiffness test, 0.02 mm): $(awk -v p="$2" -v a="$4" 'BEGIN { printf "%.1f", 20 * log(a / p) / log(10) }') dB within 2 s"
else
    nok "with the session's actuator step as the secondary path" "rc=$rc |K| $mags $(grep -i adapt "$tmp/m.err" | head -3)"
fi

echo "# e2e_anc: $n checks"
exit $bad
