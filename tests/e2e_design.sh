#!/bin/sh
# e2e_design.sh - the next experiment end to end (issue 23), through the
# binary, the virtual rig (`mountlab rig --effect ... --seed N` on its own
# pty) and a real store:
#  - a short actuator sweep (4 steps, 5 to 12 Hz) with sensor_delay hidden,
#    and another with eddy_lag hidden: `diagnose` says `ambiguous`, lists both
#    with their parameters and what would separate them, refuses --adopt
#    (exit 2); `design` proposes steps within the budget that `run --check`
#    accepts; `run --append` runs them on the same rig into the session; the
#    diagnosis of the grown session names the hidden effect, alone;
#  - a stiffness sweep with eddy_lag hidden (it cannot show there): `none`;
#    `design --for eddy_lag --budget 30` expects its limit to fall below the
#    hidden value; after `run --append` eddy_lag is named within 25%;
#  - a written effect (examples/effects/cubic_rubber.eff) is a hypothesis:
#    named from a simulated session, design pins its k3 further;
#  - refusals, exit 2 and nothing stored: an unknown session, a budget too
#    small for one step, --for an unknown effect or interference, bad
#    arguments.
# The rig's sessions are not bit-identical from run to run (a busy machine
# moves when commands land), so the checks are on verdicts and on margins
# far outside the noise, not on digits.
set -u
M=${MOUNTLAB_BIN:-./mountlab}
T=$(mktemp -d)
rigpid=""
cleanup() {
    [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null
    rm -rf "$T"
}
trap cleanup EXIT
n=0; bad=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "${2:-}" ] && printf '%s\n' "$2" | sed 's/^/#   /'; }
check() { if eval "$2"; then ok "$1"; else nok "$1" "${3:-}"; fi; }
skip() { n=$((n + 1)); echo "ok $n - $1 # SKIP under the sanitizers (the default build runs it)"; }
# Under the sanitizers (make asan: a build that checks memory, 3-10 times
# slower) the long appended runs are left out: on an overloaded machine the
# sanitized shell's loop once stalled past the rig's 0.3 s watchdog during a
# 2 s window (the rig then stops, as it must); the default build runs them
full=1
case "$M" in *asan*) full=0 ;; esac

verdict() { echo "$1" | sed -n 's/.*"verdict": "\([a-z]*\)".*/\1/p' | head -1; }
# names in "effects" (entries with params) of the verdict, before "alternatives"
named() {
    echo "$1" | sed 's/"candidates".*//' | grep -o '"name": "[a-z_]*", "params"' |
        sed 's/"name": "\([a-z_]*\)".*/\1/' | tr '\n' ' ' | sed 's/ $//'
}
param() { echo "$1" | sed 's/"candidates".*//' | sed -n "s/.*\"params\": {\"$2\": \([-0-9.e+]*\).*/\1/p" | head -1; }
within() { awk -v v="$1" -v t="$2" -v r="$3" 'BEGIN { exit !(v != "" && (v - t) / t <= r && (t - v) / t <= r) }'; }
lt() { awk -v a="$1" -v b="$2" 'BEGIN { exit !(a != "" && a + 0 < b + 0) }'; }
reports() { sqlite3 "$1" "SELECT count(*) FROM reports" 2>&1; }

start_rig() {
    : >"$T/rig.out"
    "$M" rig "$@" >"$T/rig.out" 2>"$T/rig.err" &
    rigpid=$!
    i=0; port=""
    while [ $i -lt 100 ] && [ -z "$port" ]; do
        port=$(awk '$1 == "port" { print $2; exit }' "$T/rig.out" 2>/dev/null)
        [ -z "$port" ] && sleep 0.1
        i=$((i + 1))
    done
}
stop_rig() { [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null; wait "$rigpid" 2>/dev/null; rigpid=""; }

cat >"$T/short.txt" <<'EOF'
# a short actuator sweep: it cannot tell a lag in the coil from a delay in the sensors
set bias 1
set osc 0.2
sweep actuator 5 12 4
EOF

# --- ambiguous, then told apart -------------------------------------------
for case in "sensor_delay tau_d 0.0005 41" "eddy_lag tau_e 0.0005 42"; do
    set -- $case
    eff=$1; par=$2; val=$3; seed=$4
    other=eddy_lag; [ "$eff" = eddy_lag ] && other=sensor_delay
    db="$T/$eff.db"
    start_rig --effect "$eff:$par=$val" --seed "$seed"
    "$M" --db "$db" --port "$port" run "$T/short.txt" >/dev/null 2>"$T/run.err"
    check "$eff hidden: the short sweep recorded" '[ $? -eq 0 ]' "$(cat "$T/run.err")"
    j=$("$M" --db "$db" diagnose 1 --json)
    echo "# $eff: $j" | cut -c1-600
    check "$eff hidden, short sweep: verdict ambiguous (got $(verdict "$j"))" '[ "$(verdict "$j")" = ambiguous ]'
    alts=$(echo "$j" | sed -n 's/.*"alternatives": \(.*\), "separate".*/\1/p')
    check "$eff hidden: the alternatives name both $eff and $other, with parameters" \
        'echo "$alts" | grep -q "\"name\": \"$eff\", \"params\"" && echo "$alts" | grep -q "\"name\": \"$other\", \"params\""'
    check "$eff hidden: no effect named, what would separate them said" \
        '[ -z "$(named "$j")" ] && echo "$j" | grep -q "\"separate\": \"[^\"]*would separate them"'
    "$M" --db "$db" diagnose 1 --adopt >/dev/null 2>"$T/adopt.err"
    check "$eff hidden: --adopt of ambiguous refused with exit 2, saying why" \
        '[ $? -eq 2 ] && grep -q "ambiguous" "$T/adopt.err"' "$(cat "$T/adopt.err")"
    dj=$("$M" --db "$db" design 1 --json)
    check "$eff hidden: design's goal is to separate them" 'echo "$dj" | grep -q "\"goal\": \"separate\""' "$dj"
    "$M" --db "$db" design 1 -o "$T/next.txt" >"$T/design.out" 2>&1
    check "$eff hidden: design -o writes the proposal as a script" '[ $? -eq 0 ] && grep -q "^sweep actuator at\|^sweep stiffness at" "$T/next.txt"' \
        "$(cat "$T/design.out")"
    "$M" run --check "$T/next.txt" >"$T/check.out" 2>&1
    check "$eff hidden: the proposal passes run --check (every interlock)" '[ $? -eq 0 ]' "$(cat "$T/check.out")"
    secs=$(echo "$dj" | sed -n 's/.*"seconds": \([0-9.e+]*\), "steps".*/\1/p')
    check "$eff hidden: its rig time ${secs} s is within the default budget of 60 s" 'lt "$secs" 60.000001'
    "$M" --db "$db" --port "$port" run --append 1 "$T/next.txt" >/dev/null 2>"$T/append.err"
    check "$eff hidden: run --append ran the proposal into session 1" '[ $? -eq 0 ]' "$(tail -5 "$T/append.err")"
    stop_rig
    j2=$("$M" --db "$db" diagnose 1 --json)
    echo "# $eff after: $j2" | cut -c1-400
    check "$eff hidden: after the experiment the diagnosis names $eff alone (got '$(named "$j2")', $(verdict "$j2"))" \
        '[ "$(verdict "$j2")" = effect ] && [ "$(named "$j2")" = "$eff" ]'
    check "$eff hidden: $par = $(param "$j2" "$par") within 10% of $val" 'within "$(param "$j2" "$par")" "$val" 0.1'
done

# --- none, then found ------------------------------------------------------
cat >"$T/stiff.txt" <<'EOF'
set bias 1
set amp 0.25
sweep stiffness 5 80 8
EOF
db="$T/none.db"
start_rig --effect eddy_lag:tau_e=0.0004 --seed 43
"$M" --db "$db" --port "$port" run "$T/stiff.txt" >/dev/null 2>"$T/run.err"
check "stiffness sweep with eddy_lag hidden recorded" '[ $? -eq 0 ]' "$(cat "$T/run.err")"
j=$("$M" --db "$db" diagnose 1 --json)
check "a stiffness sweep cannot show eddy_lag: verdict none (got $(verdict "$j"))" '[ "$(verdict "$j")" = none ]'
dj=$("$M" --db "$db" design 1 --for eddy_lag --budget 30 --json)
echo "# design --for eddy_lag: $dj" | cut -c1-600
after=$(echo "$dj" | sed -n 's/.*"eddy_lag": {"param": "tau_e", "before": [a-z0-9.e+-]*, "after": \([0-9.e+-]*\).*/\1/p')
check "design --for eddy_lag: the limit is expected to fall below the hidden 0.0004 s (to $after)" 'lt "$after" 0.0004'
secs=$(echo "$dj" | sed -n 's/.*"seconds": \([0-9.e+]*\), "steps".*/\1/p')
check "design --for eddy_lag: rig time $secs s within the budget of 30 s" 'lt "$secs" 30.000001'
if [ $full -eq 1 ]; then
    "$M" --db "$db" design 1 --for eddy_lag --budget 30 -o "$T/next.txt" >/dev/null 2>&1
    "$M" --db "$db" --port "$port" run --append 1 "$T/next.txt" >/dev/null 2>"$T/append.err"
    check "the proposal ran into the session" '[ $? -eq 0 ]' "$(tail -5 "$T/append.err")"
    stop_rig
    j2=$("$M" --db "$db" diagnose 1 --json)
    echo "# after: $j2" | cut -c1-400
    check "after it eddy_lag is named (got '$(named "$j2")', $(verdict "$j2"))" '[ "$(named "$j2")" = eddy_lag ]'
    check "tau_e = $(param "$j2" tau_e) within 25% of 0.0004" 'within "$(param "$j2" tau_e)" 0.0004 0.25'
else
    stop_rig
    skip "the proposal for eddy_lag run into the session, then eddy_lag named within 25%"
fi

# --- the interval expected and the one reported, five seeds ---------------
cat >"$T/pin.txt" <<'EOF2'
set bias 1
set osc 0.2
sweep actuator 5 60 8
EOF2
ci() { echo "$1" | sed -n "s/.*\"ci95\": {\"$2\": \[\([^],]*\), \([^]]*\)\].*/\1 \2/p" | head -1; }
width() { set -- $1; awk -v a="${1:-}" -v b="${2:-}" 'BEGIN { if (a == "" || b == "") print ""; else print b - a }'; }
agree=0
seeds="51 52 53 54 55"
[ $full -eq 1 ] || seeds=""
nseeds=$(echo $seeds | wc -w)
for seed in $seeds; do
    db="$T/pin$seed.db"
    start_rig --effect eddy_lag:tau_e=0.0006 --seed "$seed"
    "$M" --db "$db" --port "$port" run "$T/pin.txt" >/dev/null 2>&1
    j=$("$M" --db "$db" diagnose 1 --json)
    dj=$("$M" --db "$db" design 1 --budget 10 --json)
    "$M" --db "$db" design 1 --budget 10 -o "$T/next.txt" >/dev/null 2>&1
    "$M" --db "$db" --port "$port" run --append 1 "$T/next.txt" >/dev/null 2>&1
    stop_rig
    j2=$("$M" --db "$db" diagnose 1 --json)
    wnow=$(width "$(ci "$j" tau_e)")
    wexp=$(width "$(echo "$dj" | sed -n 's/.*"ci95_after": {"tau_e": \[\([^],]*\), \([^]]*\)\].*/\1 \2/p')")
    wafter=$(width "$(ci "$j2" tau_e)")
    echo "# seed $seed: $(named "$j") -> $(named "$j2"); 95% width of tau_e now $wnow, expected $wexp, reported after $wafter"
    if [ "$(named "$j2")" = eddy_lag ] && awk -v e="$wexp" -v a="$wafter" 'BEGIN { exit !(e > 0 && a > 0 && e / a <= 2 && a / e <= 2) }'; then
        agree=$((agree + 1))
    fi
done
if [ $full -eq 1 ]; then
    check "over $nseeds seeds on the rig, the expected 95% interval of tau_e after the proposal agrees with the one the diagnosis then reports within a factor of 2 ($agree of $nseeds)" '[ $agree -eq 5 ]'
else
    skip "over 5 seeds on the rig, the expected 95% interval after the proposal against the one then reported"
fi

# --- a written effect is a hypothesis like the catalogue's ----------------
X="$(cd "$(dirname "$0")/.." && pwd)/examples/effects"
db="$T/written.db"
"$M" simulate --csv "$T/cubic.csv" --plan stiffness --effect-file "$X/cubic_rubber.eff" --effect cubic_rubber:k3=6 \
    --seed 12 >/dev/null 2>&1
"$M" --db "$db" import "$T/cubic.csv" >/dev/null
dj=$("$M" --db "$db" design 1 --effect "$X/cubic_rubber.eff" --budget 20 --json)
echo "# written: $dj" | cut -c1-500
cnow=$(echo "$dj" | sed -n 's/.*"ci95_now": {"k3": \[\([^],]*\), \([^]]*\)\].*/\1 \2/p')
cexp=$(echo "$dj" | sed -n 's/.*"ci95_after": {"k3": \[\([^],]*\), \([^]]*\)\].*/\1 \2/p')
check "design --effect cubic_rubber.eff: the written effect named is pinned further (k3 95% now [$cnow], expected [$cexp])" \
    'echo "$dj" | grep -q "\"goal\": \"pin\"" && awk -v a="$cnow" -v b="$cexp" '"'"'BEGIN { split(a, x, " "); split(b, y, " ");
        exit !(y[1] > x[1] && y[2] < x[2] && y[1] < 6 && y[2] > 6) }'"'"

# --- refusals: exit 2, nothing stored --------------------------------------
db="$T/fresh.db"
"$M" simulate --csv "$T/s.csv" --plan stiffness --seed 7 >/dev/null 2>&1
"$M" --db "$db" import "$T/s.csv" >/dev/null
r0=$(reports "$db")
"$M" --db "$db" design 9 2>"$T/e"
check "design of an unknown session: exit 2, naming it" '[ $? -eq 2 ] && grep -q "9" "$T/e"' "$(cat "$T/e")"
"$M" --db "$db" design 1 --budget 0.5 2>"$T/e"
check "a budget too small for one step: exit 2, saying so" '[ $? -eq 2 ] && grep -q "too small for one step" "$T/e"' "$(cat "$T/e")"
"$M" --db "$db" design 1 --for no_such_effect 2>"$T/e"
check "--for an unknown effect: exit 2, naming it" '[ $? -eq 2 ] && grep -q "no_such_effect" "$T/e"' "$(cat "$T/e")"
"$M" --db "$db" design 1 --for interference 2>"$T/e"
check "--for interference: exit 2, saying why" '[ $? -eq 2 ] && grep -q "samples" "$T/e"' "$(cat "$T/e")"
"$M" --db "$db" design 1 --budget abc 2>"$T/e"
check "--budget abc: exit 2" '[ $? -eq 2 ] && grep -q "budget" "$T/e"' "$(cat "$T/e")"
"$M" --db "$db" design 2>"$T/e"
check "no session: exit 2 with the usage" '[ $? -eq 2 ] && grep -q "usage: mountlab design" "$T/e"' "$(cat "$T/e")"
check "nothing stored by the refusals ($(reports "$db") reports, $r0 before)" '[ "$(reports "$db")" = "$r0" ]'
"$M" --db "$db" design 1 >"$T/o" 2>&1
check "a none session: design proposes (exit 0) and stores the diagnosis it stood on" \
    '[ $? -eq 0 ] && grep -q "goal: detect" "$T/o" && [ "$(reports "$db")" = $((r0 + 1)) ]' "$(cat "$T/o")"

echo "1..$n"
exit $bad
