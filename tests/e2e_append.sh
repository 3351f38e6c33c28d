#!/bin/sh
# e2e_append.sh - `mountlab run --append SESSION SCRIPT [--force]` end to end
# (issue 23): a session recorded with `run` on the built-in virtual rig grows
# by the runs of a second script, numbered after its last run, each with its
# own start time and rig; `sessions`, `export --csv` -> `import`, `diagnose`
# and `report` see the appended runs.  A rig with another descriptor (`mountlab
# rig --rate 5000` on its own pty) is refused (exit 2, both rigs named,
# nothing stored) and accepted with --force (an event says so).  Every other
# refusal exits 2 with the store unchanged: an unknown session, a session
# still being recorded, a bad script line, an interlock, no store at all.
M=${MOUNTLAB_BIN:-./mountlab}
n=0; bad=0
tmp=$(mktemp -d)
rigpid=""; holdpid=""
cleanup() {
    [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null
    [ -n "$holdpid" ] && kill "$holdpid" 2>/dev/null
    rm -rf "$tmp"
}
trap cleanup EXIT
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "$2" ] && printf '%s\n' "$2" | sed 's/^/#   /'; }
db="$tmp/a.db"
q() { sqlite3 "$db" "$1" 2>&1; }
# everything stored, as one line: a refusal must leave it as it was
snapshot() { q "SELECT (SELECT count(*) FROM sessions), (SELECT count(*) FROM runs), (SELECT count(*) FROM steps),
                       (SELECT count(*) FROM samples), (SELECT count(*) FROM events), (SELECT count(*) FROM rigs),
                       (SELECT coalesce(max(ended), 0) FROM sessions)"; }

start_rig() {
    : >"$tmp/rig.out"
    "$M" rig "$@" >"$tmp/rig.out" 2>"$tmp/rig.err" &
    rigpid=$!
    i=0; rigport=""
    while [ $i -lt 50 ] && [ -z "$rigport" ]; do
        [ "$(tail -c 1 "$tmp/rig.out" 2>/dev/null | od -An -tx1 | tr -d ' ')" = 0a ] &&
            rigport=$(awk '$1 == "port" { print $2; exit }' "$tmp/rig.out" 2>/dev/null)
        [ -z "$rigport" ] && sleep 0.1
        i=$((i + 1))
    done
}
stop_rig() { [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null; wait "$rigpid" 2>/dev/null; rigpid=""; }

cat >"$tmp/first.txt" <<'EOF'
set settle 0.2
set dwell 0.2 4cycles
set bias 1
set amp 0.25
sweep stiffness 8 80 4 log
set osc 0.2
sweep actuator 8 80 3
EOF
cat >"$tmp/more.txt" <<'EOF'
# the next experiment: two more amplitudes
set settle 0.2
set dwell 0.2 4cycles
set bias 1
sweep stiffness 8 80 4 log amps 0.1,0.5
EOF

# --- the session to grow -------------------------------------------------------
"$M" --db "$db" run "$tmp/first.txt" --quiet >/dev/null 2>"$tmp/err"; rc=$?
[ $rc -eq 0 ] && [ "$(q 'SELECT count(*) FROM runs')" = 2 ] && ok "run records session 1 with 2 runs" ||
    nok "the first run (rc $rc)" "$(cat "$tmp/err")"
ended0=$(q 'SELECT ended FROM sessions WHERE id = 1')
"$M" --db "$db" diagnose 1 --json >"$tmp/d0.json" 2>/dev/null
sleep 1 # the appended runs' start is another second than the session's

# --- appended on the same rig --------------------------------------------------
"$M" --db "$db" run --append 1 "$tmp/more.txt" --json >"$tmp/j" 2>"$tmp/err"; rc=$?
if [ $rc -eq 0 ] && grep -q '"session": 1, "appended": true' "$tmp/j" && grep -q '"run": 3' "$tmp/j" &&
    grep -q '"run": 4' "$tmp/j"; then ok "run --append 1: exit 0, the JSON names session 1 and runs 3, 4"
else nok "run --append 1 (rc $rc)" "$(cat "$tmp/err"; head -c 400 "$tmp/j")"; fi
[ "$(q 'SELECT count(*) FROM sessions')" = 1 ] && ok "no new session" || nok "sessions" "$(q 'SELECT * FROM sessions')"
r=$(q "SELECT group_concat(run_no || ':' || appended || ':' || (started IS NOT NULL), ' ') FROM
       (SELECT * FROM runs WHERE session_id = 1 ORDER BY run_no)")
[ "$r" = "1:0:1 2:0:1 3:1:1 4:1:1" ] && ok "runs 1-4: 3 and 4 appended, each with a start time" ||
    nok "run numbers, appended marks, start times" "$r"
r=$(q "SELECT (SELECT min(started) FROM runs WHERE appended = 1) > (SELECT started FROM sessions WHERE id = 1),
              (SELECT min(started) FROM runs WHERE appended = 1) >= $ended0,
              (SELECT ended FROM sessions WHERE id = 1) >= (SELECT max(started) FROM runs),
              (SELECT count(DISTINCT rig_id) FROM runs WHERE appended = 1),
              (SELECT rig_id FROM runs WHERE run_no = 3) = (SELECT rig_id FROM sessions WHERE id = 1)")
[ "$r" = "1|1|1|1|1" ] && ok "appended runs start after the session ended; ended moved to their end; the session's rig" ||
    nok "start times, ended, rig ids" "$r"
[ "$(q "SELECT count(*) FROM steps p JOIN runs r ON p.run_id = r.id WHERE r.appended = 1 AND p.t0 IS NOT NULL")" = 8 ] &&
    ok "8 appended steps with their windows" || nok "appended steps" "$(q 'SELECT count(*) FROM steps')"
"$M" --db "$db" sessions --json >"$tmp/s.json"
grep -q '"runs": 4' "$tmp/s.json" && ok "sessions shows 4 runs" || nok "sessions --json" "$(cat "$tmp/s.json")"

# --- diagnose, report, export -> import ------------------------------------------
"$M" --db "$db" diagnose 1 --json >"$tmp/d1.json" 2>"$tmp/err"
s0=$(grep -o '"terms": [0-9]*' "$tmp/d0.json" | head -1 | tr -dc 0-9)
s1=$(grep -o '"terms": [0-9]*' "$tmp/d1.json" | head -1 | tr -dc 0-9)
if [ -n "$s0" ] && [ -n "$s1" ] && [ $((s1 - s0)) -eq 8 ]; then ok "diagnose uses the appended runs (its residual terms $s0 -> $s1)"
else nok "diagnose's steps before and after ($s0, $s1)" "$(head -c 600 "$tmp/d1.json"; cat "$tmp/err")"; fi
"$M" --db "$db" report 1 -o "$tmp/r.html" 2>"$tmp/err"; rc=$?
iso=$(q "SELECT strftime('%Y-%m-%dT%H:%M:%SZ', started, 'unixepoch') FROM runs WHERE run_no = 3")
if [ $rc -eq 0 ] && grep -q "<h2>Run 3, appended $iso:" "$tmp/r.html" && grep -q '<h2>Run 4, appended' "$tmp/r.html" &&
    grep -q '<h2>Run 1: stiffness' "$tmp/r.html"; then ok "the report lists runs 3 and 4 as appended, with their start"
else nok "report (rc $rc)" "$(grep -o '<h2>Run[^<]*' "$tmp/r.html"; cat "$tmp/err")"; fi
"$M" --db "$db" export 1 --csv "$tmp/x.csv" 2>"$tmp/err"; rc=$?
grep -q "^# appended_runs=3@$iso,4@" "$tmp/x.csv" && ok "export names the appended runs and their start" ||
    nok "export (rc $rc)" "$(head -8 "$tmp/x.csv"; cat "$tmp/err")"
"$M" --db "$tmp/b.db" import "$tmp/x.csv" --json >"$tmp/i.json" 2>"$tmp/err"; rc=$?
grep -q '"runs": 4, "steps": 15' "$tmp/i.json" && ok "import of the export: 4 runs, 15 steps" ||
    nok "import (rc $rc)" "$(cat "$tmp/i.json" "$tmp/err")"
r=$(sqlite3 "$tmp/b.db" "SELECT group_concat(run_no || ':' || appended || ':' || coalesce(started, 0), ' ') FROM runs")
r0=$(q "SELECT group_concat(run_no || ':' || appended || ':' || (CASE WHEN appended THEN started ELSE 0 END), ' ') FROM runs")
[ "$r" = "$r0" ] && ok "the import reproduces the appended runs and their start ($r)" || nok "imported runs" "$r vs $r0"
"$M" --db "$tmp/b.db" export 1 --csv "$tmp/y.csv" && cmp -s "$tmp/x.csv" "$tmp/y.csv" &&
    ok "export -> import -> export is byte-identical" || nok "the second export differs"

# --- refusals: exit 2, the store as it was -------------------------------------
before=$(snapshot)
refused() { # NAME PATTERN ARGS...: exit 2, PATTERN on stderr, nothing stored
    name=$1; pat=$2; shift 2
    "$M" --db "$db" "$@" >"$tmp/out" 2>"$tmp/err"; rc=$?
    after=$(snapshot)
    if [ $rc -eq 2 ] && grep -q "$pat" "$tmp/err" && [ "$after" = "$before" ]; then ok "refused: $name"
    else nok "refusal: $name (rc $rc, store $before -> $after)" "$(cat "$tmp/err")"; fi
}
refused "an unknown session" "no session 9" run --append 9 "$tmp/more.txt"
printf 'set bias 1\nsweep stiffness 8 80 4 log amps 0.1\nfrobnicate 3\n' >"$tmp/bad.txt"
refused "a bad script line" "bad.txt:3" run --append 1 "$tmp/bad.txt"
printf 'set bias 0.5\nset osc 0.6\nsweep actuator 8 80 3\n' >"$tmp/il.txt"
refused "an interlock (osc not below the bias)" "il.txt:2" run --append 1 "$tmp/il.txt"
printf 'set bias 1\nset amp 3\nsweep stiffness 8 80 3\n' >"$tmp/amp.txt"
refused "an interlock (the shaker's stroke)" "amp.txt:2" run --append 1 "$tmp/amp.txt"
refused "--force without --append" "only goes with --append" run --force "$tmp/more.txt"
refused "a session that is not a number" "SESSION must be a session number" run --append one "$tmp/more.txt"
"$M" --db "$tmp/none.db" run --append 1 "$tmp/more.txt" >/dev/null 2>"$tmp/err"; rc=$?
[ $rc -eq 2 ] && [ ! -e "$tmp/none.db" ] && ok "refused: no store (and none created)" ||
    nok "no store (rc $rc)" "$(cat "$tmp/err")"

# a session still being recorded: a long `run` into session 2, appended to meanwhile
printf 'set bias 1\nset amp 0.25\nset freq 20\nset test stiffness\nstream 30\n' >"$tmp/long.txt"
"$M" --db "$db" run "$tmp/long.txt" --quiet >/dev/null 2>&1 &
holdpid=$!
i=0; while [ $i -lt 100 ] && [ "$(q 'SELECT count(*) FROM sessions')" != 2 ]; do sleep 0.1; i=$((i + 1)); done
sleep 0.5
appended() { q "SELECT (SELECT count(*) FROM runs WHERE appended = 1), (SELECT count(*) FROM rigs),
                       (SELECT count(*) FROM events WHERE text LIKE 'appended from%')"; }
before=$(appended)
"$M" --db "$db" run --append 2 "$tmp/more.txt" >/dev/null 2>"$tmp/err"; rc=$?
after=$(appended)
if [ $rc -eq 2 ] && grep -q "session 2 is still being recorded" "$tmp/err" && [ "$before" = "$after" ]; then
    ok "refused: a session still being recorded"
else nok "a live session (rc $rc, $before -> $after)" "$(cat "$tmp/err")"; fi
kill "$holdpid" 2>/dev/null; wait "$holdpid" 2>/dev/null; holdpid=""

# --- another rig: refused, then --force ----------------------------------------
start_rig --rate 5000 --seed 3
if [ -n "$rigport" ]; then
    before=$(snapshot)
    "$M" --db "$db" --port "$rigport" run --append 1 "$tmp/more.txt" >/dev/null 2>"$tmp/err"; rc=$?
    after=$(snapshot)
    if [ $rc -eq 2 ] && grep -q "recorded on rig 'mountlab-vrig 1' (rig 1); this rig 'mountlab-vrig 1' ($rigport)" "$tmp/err" &&
        grep -q "rate_hz 10000 there, 5000 here" "$tmp/err" && [ "$before" = "$after" ]; then
        ok "another rig's descriptor: refused, both rigs named, nothing stored"
    else nok "another rig (rc $rc, $before -> $after)" "$(cat "$tmp/err")"; fi
    "$M" --db "$db" --port "$rigport" run --append 1 "$tmp/more.txt" --force --quiet >/dev/null 2>"$tmp/err"; rc=$?
    r=$(q "SELECT (SELECT group_concat(run_no) FROM runs WHERE session_id = 1 AND rig_id IS NOT NULL
                   AND rig_id != (SELECT rig_id FROM sessions WHERE id = 1)),
                  (SELECT count(*) FROM events WHERE session_id = 1 AND text LIKE 'the rig differs (appended with --force)%rate_hz 10000 there, 5000 here%')")
    [ $rc -eq 0 ] && [ "$r" = "5,6|1" ] && ok "--force: runs 5, 6 on the other rig, an event says the rig differed" ||
        nok "--force (rc $rc, $r)" "$(cat "$tmp/err")"
    stop_rig
else nok "mountlab rig printed no port" "$(cat "$tmp/rig.out" "$tmp/rig.err")"; fi

# --- an imported session has no rig: refused unless --force ------------------------
sid=$("$M" --db "$db" import "$tmp/x.csv" --json | sed -n 's/.*"session": \([0-9]*\).*/\1/p')
"$M" --db "$db" run --append "$sid" "$tmp/more.txt" >/dev/null 2>"$tmp/err"; rc=$?
[ $rc -eq 2 ] && grep -q "session $sid has no recorded rig" "$tmp/err" && ok "an imported session (no rig): refused" ||
    nok "imported session (rc $rc)" "$(cat "$tmp/err")"
"$M" --db "$db" run --append "$sid" "$tmp/more.txt" --force --quiet >/dev/null 2>"$tmp/err"; rc=$?
[ $rc -eq 0 ] && [ "$(q "SELECT max(run_no) FROM runs WHERE session_id = $sid")" = 6 ] &&
    ok "an imported session with --force: runs 5, 6 appended" || nok "imported + --force (rc $rc)" "$(cat "$tmp/err")"

exit $bad
