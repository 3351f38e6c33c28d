#!/bin/sh
# e2e_run.sh - `mountlab run` end to end against the virtual rig over real
# pseudo-terminals: the built-in one (--port sim) and `mountlab rig` as a
# separate process (--port PATH), with and without a hidden effect; every
# kind of refused script (exit 2, the line named, the store unchanged); a
# limit tripped mid-sweep (exit 1, the event recorded, the coil zeroed).
# Sweeps are short (few points, 0.2 s windows) so the whole file takes ~20 s.
M=${MOUNTLAB_BIN:-./mountlab}
n=0; bad=0
tmp=$(mktemp -d)
rigpid=""
cleanup() { [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "$2" ] && printf '%s\n' "$2" | sed 's/^/#   /'; }

# rows of the result tables: "freq mag mag_se phase phase_se model_mag model_deg resid"
rows() { awk '$1 ~ /^[0-9.]+$/ && NF == 8' "$1"; }
# the largest |resid| and how many rows are below 3
resid_stats() { rows "$1" | awk '{ r = $8 < 0 ? -$8 : $8; if (r > m) m = r; if (r < 3) k++; n++ }
                              END { printf "%d %d %g\n", n, k, m }'; }
sessions() { sqlite3 "$1" 'SELECT count(*) FROM sessions' 2>/dev/null || echo 0; }

# start `mountlab rig [ARGS]` in the background; sets $rigport and $rigpid
start_rig() {
    rm -f "$tmp/rig.out"   # never read the previous rig's port
    : >"$tmp/rig.out"
    "$M" rig "$@" >"$tmp/rig.out" 2>"$tmp/rig.err" &
    rigpid=$!
    i=0; rigport=""
    while [ $i -lt 50 ] && [ -z "$rigport" ]; do
        # only a complete line: a read can land between the bytes of the write
        [ "$(tail -c 1 "$tmp/rig.out" 2>/dev/null | od -An -tx1 | tr -d ' ')" = 0a ] &&
            rigport=$(awk '$1 == "port" { print $2; exit }' "$tmp/rig.out" 2>/dev/null)
        [ -z "$rigport" ] && sleep 0.1
        i=$((i + 1))
    done
}
# wait (up to 15 s) until FILE holds PATTERN: no timed assertions, only a bound
wait_for() { i=0; while [ $i -lt 150 ] && ! grep -q "$1" "$2" 2>/dev/null; do sleep 0.1; i=$((i + 1)); done; }
stop_rig() { [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null; wait "$rigpid" 2>/dev/null; rigpid=""; }

cat >"$tmp/nominal.txt" <<'EOF'
# a short plan: stiffness (eq. 4.23) then actuator (eq. 4.24)
set settle 0.2
set dwell 0.2 4cycles
set bias 1
set amp 0.25
sweep stiffness 8 80 4 log
set osc 0.2
sweep actuator 8 80 3
note nominal check
EOF

# --- the built-in rig: measured equals the model within its standard errors
db="$tmp/a.db"
"$M" --db "$db" --port sim run "$tmp/nominal.txt" >"$tmp/out" 2>"$tmp/err"; rc=$?
set -- $(resid_stats "$tmp/out")
if [ $rc -eq 0 ] && [ "$1" -eq 7 ] && [ "$2" -ge 6 ] && awk -v m="$3" 'BEGIN { exit !(m < 4.5) }'; then
    ok "sim: 7 steps, $2 of 7 within 3 standard errors of eqs. 4.23/4.24 (max $3)"
else nok "sim: measured vs model (rc $rc, rows $1, within-3 $2, max $3)" "$(cat "$tmp/out" "$tmp/err")"; fi

grep -q 'run 2 step 3 (7/7)' "$tmp/err" && ok "progress on stderr, one line per step" \
    || nok "progress on stderr" "$(cat "$tmp/err")"

# the model column is mountlab model's own number (eq. 4.23 at 8 Hz, 1 A bias)
mm=$("$M" model stiffness --freq 8 --csv | awk -F, 'NR == 2 { print $4 }')
rm8=$(rows "$tmp/out" | awk 'NR == 1 { print $6 }')
if awk -v a="$mm" -v b="$rm8" 'BEGIN { d = a - b; if (d < 0) d = -d; exit !(d < 1e-3 * a) }'; then
    ok "model column equals 'mountlab model stiffness' ($rm8 vs $mm N/mm)"
else nok "model column vs mountlab model ($rm8 vs $mm)"; fi

q=$(sqlite3 "$db" "SELECT (SELECT count(*) FROM sessions), (SELECT count(*) FROM runs),
                          (SELECT count(*) FROM steps), (SELECT count(*) FROM results),
                          (SELECT count(*) FROM samples) > 0,
                          (SELECT count(*) FROM events WHERE kind = 'note' AND text LIKE '%nominal check%')" 2>&1)
[ "$q" = "1|2|7|7|1|1" ] && ok "one session: 2 runs, 7 steps with results and samples, the note" \
    || nok "store contents (sessions|runs|steps|results|samples|note)" "$q"

# --json, from stdin
"$M" --db "$db" --port sim run - --json --quiet <"$tmp/nominal.txt" >"$tmp/json" 2>"$tmp/err"; rc=$?
if [ $rc -eq 0 ] && grep -q '"session": 2, "exit": 0' "$tmp/json" && [ "$(grep -o '"resid"' "$tmp/json" | wc -l)" -eq 7 ]
then ok "--json from stdin: session 2, 7 steps"
else nok "--json from stdin (rc $rc)" "$(head -c 600 "$tmp/json"; cat "$tmp/err")"; fi

# --- a separate rig process on its own pty, nominal
cat >"$tmp/short.txt" <<'EOF'
set settle 0.2
set dwell 0.2 4cycles
set bias 1
set osc 0.2
sweep actuator 10 80 4
EOF
start_rig --seed 7
if [ -n "$rigport" ]; then
    "$M" --db "$tmp/b.db" --port "$rigport" run "$tmp/short.txt" >"$tmp/out" 2>"$tmp/err"; rc=$?
    set -- $(resid_stats "$tmp/out")
    if [ $rc -eq 0 ] && [ "$1" -eq 4 ] && [ "$2" -ge 3 ]; then ok "mountlab rig on $rigport: actuator within noise (max $3)"
    else nok "separate rig, nominal (rc $rc, rows $1, within-3 $2)" "$(cat "$tmp/out" "$tmp/err")"; fi
else nok "mountlab rig printed no port" "$(cat "$tmp/rig.out" "$tmp/rig.err")"; fi
stop_rig

# --- a hidden effect shows: the force lags 2 ms, 29 degrees at 40 Hz
start_rig --seed 7 --effect sensor_delay:tau_d=0.002
if [ -n "$rigport" ]; then
    "$M" --db "$tmp/b.db" --port "$rigport" run "$tmp/short.txt" >"$tmp/out" 2>"$tmp/err"; rc=$?
    set -- $(resid_stats "$tmp/out")
    if [ $rc -eq 0 ] && [ "$1" -eq 4 ] && [ "$2" -eq 0 ] && awk -v m="$3" 'BEGIN { exit !(m > 50) }'; then
        ok "hidden sensor_delay: no point within 3 standard errors (max resid $3)"
    else nok "hidden effect should show (rc $rc, rows $1, within-3 $2, max $3)" "$(cat "$tmp/out" "$tmp/err")"; fi
else nok "mountlab rig --effect printed no port" "$(cat "$tmp/rig.err")"; fi
stop_rig

# --- refusals: exit 2, the line named, nothing moved, the store unchanged
before=$(sessions "$db")
refuse() { # NAME LINE EXPECT TEXT...
    name=$1 line=$2 expect=$3; shift 3
    printf '%s\n' "$@" >"$tmp/$name.txt"
    "$M" --db "$db" --port /nonexistent/rig run "$tmp/$name.txt" >"$tmp/out" 2>"$tmp/err"; rc=$?
    if [ $rc -eq 2 ] && grep -q "$name.txt:$line: .*$expect" "$tmp/err"; then ok "refused: $name (line $line: $expect)"
    else nok "refused: $name (rc $rc)" "$(cat "$tmp/err")"; fi
}
refuse unknown 2 "unknown command 'sweeep'" "set bias 1" "sweeep stiffness 5 80 4"
refuse badnum 1 "not a number" "set bias 1,0"
refuse argc 2 "expected 'wait SECONDS'" "set bias 1" "wait"
refuse badtest 3 "unknown test 'stifness'" "set bias 1" "set amp 0.1" "sweep stifness 5 80 4"
refuse osc_bias 2 "not below the bias" "set bias 0.5" "set osc 0.5"
refuse gap 3 "gap-closing" "set bias 1.8" "# comment" "set osc 0.3"
refuse rating 1 "rating" "set bias 2.7"
refuse axis 3 "bias 0.5 A, osc 0.6 A" "set bias 1" "set osc 0.2" "sweep actuator 5 80 4 biases 0.5,1 oscs 0.2,0.6"
refuse stroke 2 "stroke" "set bias 1" "sweep stiffness 5 80 4 amps 0.1,3"
# every bad line, not only the first
printf 'set bias x\nset bias 1\nfoo\nset osc 2\n' >"$tmp/many.txt"
"$M" --db "$db" run "$tmp/many.txt" 2>"$tmp/err"; rc=$?
[ $rc -eq 2 ] && [ "$(grep -c 'many.txt:[134]: ' "$tmp/err")" -eq 3 ] && ok "every bad line reported (1, 3, 4)" \
    || nok "every bad line reported (rc $rc)" "$(cat "$tmp/err")"
after=$(sessions "$db")
[ "$before" = "$after" ] && [ ! -e "$tmp/never.db" ] && ok "refusals left the store unchanged ($after sessions)" \
    || nok "store changed by refusals ($before -> $after)"
"$M" --db "$tmp/never.db" run "$tmp/gap.txt" 2>/dev/null
[ ! -e "$tmp/never.db" ] && ok "a refused script does not even create the store" || nok "store created by a refusal"

# --- a limit trips mid-sweep: stop, coil zeroed, event recorded, exit 1
cat >"$tmp/limit.txt" <<'EOF'
set settle 0.2
set dwell 0.2 4cycles
set bias 1
set amp 0.1
set limit force 40 zero   # 0.1 mm x 190 N/mm = 19 N: fine; 0.5 mm trips
sweep stiffness 10 80 3 amps 0.1,0.5
EOF
"$M" --db "$tmp/c.db" --port sim run "$tmp/limit.txt" >"$tmp/out" 2>"$tmp/err"; rc=$?
ev=$(sqlite3 "$tmp/c.db" "SELECT group_concat(kind || ':' || text, ' | ') FROM events" 2>&1)
nrows=$(rows "$tmp/out" | wc -l)
if [ $rc -eq 1 ] && [ "$nrows" -ge 3 ] && [ "$nrows" -lt 6 ] && printf '%s' "$ev" | grep -q "limit:limit: force" &&
   printf '%s' "$ev" | grep -q "coil zeroed" && grep -q "failed: limit: force" "$tmp/err"; then
    ok "force limit tripped in run 2: exit 1, $nrows steps kept, limit event, coil zeroed"
else nok "limit trip (rc $rc, rows $nrows)" "$(cat "$tmp/err"; echo "$ev")"; fi

# --- the rig goes away mid-sweep: exit 1, the loss recorded
cat >"$tmp/long.txt" <<'EOF2'
set settle 0.2
set dwell 0.5
set bias 1
set osc 0.2
sweep actuator 10 80 12
EOF2
start_rig --seed 3
if [ -n "$rigport" ]; then
    # empty the log first: wait_for must not find the previous test's lines
    # (it did, and killed the rig before this run had opened it)
    : >"$tmp/err"
    "$M" --db "$tmp/d.db" --port "$rigport" run "$tmp/long.txt" >"$tmp/out" 2>"$tmp/err" &
    runpid=$!
    wait_for 'run 1 step 1 ' "$tmp/err"; stop_rig
    wait $runpid; rc=$?
    ev=$(sqlite3 "$tmp/d.db" "SELECT count(*) FROM events WHERE kind = 'link'" 2>&1)
    if [ $rc -eq 1 ] && grep -q "failed: .*link lost" "$tmp/err" && [ "$ev" -ge 1 ]; then
        ok "rig killed mid-sweep: exit 1, link loss recorded"
    else nok "rig killed mid-sweep (rc $rc, link events $ev)" "$(tail -5 "$tmp/err"; echo "rig said:"; cat "$tmp/rig.err")"; fi
else nok "mountlab rig printed no port (link loss test)"; fi

# --- SIGINT stops the program: exit 1, the rig put at rest
: >"$tmp/err" # as above: SIGINT must reach this run, after its handler is in place
"$M" --db "$tmp/e.db" --port sim run "$tmp/long.txt" >"$tmp/out" 2>"$tmp/err" &
runpid=$!
wait_for 'run 1 step 1 ' "$tmp/err"; kill -INT $runpid
wait $runpid; rc=$?
[ $rc -eq 1 ] && grep -q "interrupted" "$tmp/err" && grep -q "stopped by the operator" "$tmp/err" \
    && ok "SIGINT: program stopped, exit 1" || nok "SIGINT (rc $rc)" "$(tail -5 "$tmp/err")"

# --check: the plan, nothing opened
out=$("$M" --db "$tmp/chk.db" --port /nonexistent/rig run "$tmp/nominal.txt" --check); rc=$?
if [ $rc -eq 0 ] && printf '%s' "$out" | grep -q "nominal.txt: ok: 7 steps" && [ ! -e "$tmp/chk.db" ]; then
    ok "--check prints the plan (7 steps) and opens nothing"
else nok "--check (rc $rc)" "$out"; fi

# the GM requirement check (thesis Figure 2-15) follows a stiffness run's table
cat >"$tmp/gm.txt" <<'GM'
set bias 1
set amp 0.05
sweep stiffness 2 60 5 log
GM
out=$("$M" --db "$tmp/gm.db" --port sim run "$tmp/gm.txt" 2>"$tmp/gm.err"); rc=$?
if [ $rc -eq 0 ] && printf '%s' "$out" | grep -q "^# GM requirement 3 .*: pass: |K| .* limit 3" &&
    printf '%s' "$out" | grep -q "^# GM requirement 4 .*: pass"; then
    ok "stiffness run reports GM requirements 3 and 4 (high/low |K| ratio under 3): pass"
else nok "GM requirement check (rc $rc)" "$out$(echo; tail -5 "$tmp/gm.err")"; fi

# issue 22: with no $USER (a service, a container, env -i) the operator was
# blank; it is the password database's name for the effective user
who=$(id -un 2>/dev/null || echo unknown)
env -i "$M" --db "$tmp/who.db" --port sim run "$tmp/gm.txt" >/dev/null 2>"$tmp/who.err"; rc=$?
op=$(sqlite3 "$tmp/who.db" 'SELECT operator FROM sessions' 2>&1)
[ $rc -eq 0 ] && [ -n "$who" ] && [ "$op" = "$who" ] && ok "env -i run: the session's operator is the login name ($op)" ||
    nok "env -i run: operator '$op', want '$who' (rc $rc)" "$(tail -3 "$tmp/who.err")"

# usage
"$M" run 2>/dev/null; [ $? -eq 2 ] && ok "run without a script: exit 2" || nok "run without a script"
"$M" run "$tmp/none.txt" 2>/dev/null; [ $? -eq 2 ] && ok "missing script file: exit 2" || nok "missing script file"

echo "1..$n"
exit $bad
