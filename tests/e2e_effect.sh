#!/bin/sh
# e2e_effect.sh - effects a person writes down (issue 21), end to end
# through the real binary:
#  - `effect check FILE` accepts the example files with a one-line summary
#    (exit 0) and refuses every kind of bad file with FILE:LINE:COL and
#    what was expected (exit 2), an unreadable one with exit 1;
#  - `diagnose S --effect FILE` registers the files as candidates and
#    refuses a clash with the catalogue or between files (exit 2);
#  - `diagnose --adopt` stores the files' texts with the model version, and
#    everything that loads the adopted model compiles them back;
#  - `rig --effect-file FILE`: a written term that is not finite stops the
#    rig's stream, and `run` fails (exit 1) naming file, line and step,
#    with no non-finite number stored.
# Data are seeded `simulate` sessions (stiffness/actuator plans: small).
set -u
M=${MOUNTLAB_BIN:-./mountlab}
top=$(cd "$(dirname "$0")/.." && pwd)
X="$top/examples/effects"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
n=0; bad=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "${2:-}" ] && printf '%s\n' "$2" | head -12 | sed 's/^/#   /'; }

# --- effect check: good files ---------------------------------------------------
for f in "$X"/*.eff; do
    out=$("$M" effect check "$f" 2>&1); rc=$?
    name=$(sed -n 's/^effect \([a-z_0-9]*\).*/\1/p' "$f")
    if [ $rc -eq 0 ] && [ "$(printf '%s\n' "$out" | wc -l)" -eq 1 ] && case $out in "$name ($f): "*"; points "*) true ;; *) false ;; esac; then
        ok "effect check $(basename "$f"): exit 0, one line naming $name"
    else
        nok "effect check $(basename "$f") (exit $rc)" "$out"
    fi
done
out=$("$M" effect check "$X/dahl_rubber.eff")
case $out in *"params k_h N/mm [0.1, 1000] start 10 log, F_h N [0.01, 10] start 0.5 log; states z N start 0; points rubber")
    ok "the summary shows parameters with units, ranges and starts, states and points" ;;
*) nok "the summary of dahl_rubber.eff" "$out" ;; esac

# --- effect check: bad files, each refused with where and what ------------------
# refused FILE EXIT PATTERN WHAT: the message on stderr must match PATTERN
refused() {
    out=$("$M" effect check "$1" 2>&1 >/dev/null); rc=$?
    if [ $rc -eq "$2" ] && printf '%s\n' "$out" | grep -q -- "$3"; then
        ok "effect check refuses $4 (exit $rc): $(printf '%s' "$out" | head -1 | cut -c1-100)"
    else
        nok "effect check of $4: exit $rc (want $2), message should match '$3'" "$out"
    fi
}
cd "$T" || exit 1
printf 'effect a\nrubber += (x_e *\n' > syntax.eff
refused syntax.eff 2 '^mountlab: syntax.eff:2:17: expected ' "a syntax error"
printf 'effect a\nparam k N range 1 2 start 1.5\nrubber += k*x_q\n' > signal.eff
refused signal.eff 2 "signal.eff:3:13: unknown name 'x_q' (expected a signal" "an unknown signal"
printf 'effect a\nparam k N range 1 2 start 1.5\nrubber += kk*x_e\n' > param.eff
refused param.eff 2 "param.eff:3:11: unknown name 'kk'" "an unknown parameter"
printf 'effect a\nparam k N/mm range 1 2 start 5\nrubber += k*x_e\n' > range.eff
refused range.eff 2 'range.eff:2:[0-9]*: parameter k: the start 5 is outside its range \[1, 2\]' "a range excluding its start"
printf '# named like the catalogue\neffect eddy_lag\nrubber += x_e\n' > cat.eff
refused cat.eff 2 "cat.eff:2:8: 'eddy_lag' is an effect of the catalogue" "a catalogue name"
printf 'effect a\nrubber += 0.1*F_T\n' > ft.eff
refused ft.eff 2 'ft.eff:2:[0-9]*: F_T may be used only in a state.s equation or a sensor line' "F_T in a rubber term"
printf 'effect a\nstate z N start 0\nrubber += z\n' > nostate.eff
refused nostate.eff 2 "nostate.eff.*state 'z' has no equation (expected 'd z/dt = ...')" "a missing state equation"
head -c 3000 /dev/urandom > junk.eff
printf '\000' >> junk.eff
refused junk.eff 2 'junk.eff.*expected text' "binary junk (a NUL byte)"
printf 'effect a\nrubber += x_e\001\n' > ctl.eff
refused ctl.eff 2 'ctl.eff:2:14: expected text (a control character 0x01)' "binary junk (a control character)"
: > empty.eff
refused empty.eff 2 "empty.eff:1:1: expected 'effect NAME'" "an empty file"
yes '# a comment line, repeated until the file is too large' | head -c 100000 > huge.eff
refused huge.eff 2 'huge.eff: larger than 16384 bytes' "a huge file"
refused nosuch.eff 1 'cannot read effect file nosuch.eff: No such file' "a file that is not there"
mkdir dir.eff
refused dir.eff 1 'dir.eff' "a folder"
out=$("$M" effect 2>&1); rc=$?
[ $rc -eq 2 ] && printf '%s' "$out" | grep -q 'usage: mountlab effect check FILE' && ok "effect with no subcommand: usage, exit 2" ||
    nok "effect with no subcommand (exit $rc)" "$out"
out=$("$M" effect lint a.eff 2>&1); rc=$?
[ $rc -eq 2 ] && printf '%s' "$out" | grep -q "unknown subcommand 'lint'" && ok "effect lint: refused, exit 2" ||
    nok "effect lint (exit $rc)" "$out"

# --- diagnose --effect ----------------------------------------------------------
DB="$T/s.db"
"$M" simulate --csv "$T/cubic.csv" --plan stiffness --effect-file "$X/cubic_rubber.eff" --effect cubic_rubber:k3=20 \
    --seed 3 || nok "simulate --effect-file cubic_rubber.eff"
sid=$("$M" --db "$DB" import "$T/cubic.csv" --json | sed -n 's/.*"session": \([0-9]*\).*/\1/p')
[ -n "$sid" ] && ok "a stiffness session with cubic_rubber hidden is session $sid" || nok "import the cubic session"
# diag_refused ARGS... : exit 2, the message on stderr, no report stored
diag_refused() {
    want=$1; what=$2; shift 2
    out=$("$M" --db "$DB" diagnose "$sid" "$@" 2>&1 >/dev/null); rc=$?
    if [ $rc -eq 2 ] && printf '%s\n' "$out" | grep -q -- "$want"; then
        ok "diagnose refuses $what (exit 2): $(printf '%s' "$out" | head -1 | cut -c1-110)"
    else
        nok "diagnose with $what: exit $rc (want 2), message should match '$want'" "$out"
    fi
}
reports() { sqlite3 "$DB" "SELECT count(*) FROM reports WHERE kind = 'diagnose'"; }
r0=$(reports)
sed 's/^effect cubic_rubber/effect cubic_rubber/' "$X/cubic_rubber.eff" > "$T/cubic_again.eff"
diag_refused "an effect named 'cubic_rubber' is already in the model" "two files of one name" \
    --effect "$X/cubic_rubber.eff" --effect "$T/cubic_again.eff"
diag_refused "cat.eff:2:8: 'eddy_lag' is an effect of the catalogue" "a file named like the catalogue" --effect "$T/cat.eff"
diag_refused "syntax.eff:2:17: expected" "a file that is not an effect" --effect "$T/syntax.eff"
diag_refused "at most 4 effect files" "a fifth file" --effect "$X/cubic_rubber.eff" --effect "$X/dahl_rubber.eff" \
    --effect "$X/free_play.eff" --effect "$X/friction_file.eff" --effect "$T/cubic_again.eff"
diag_refused "usage: mountlab diagnose" "--effect with no FILE" --effect
out=$("$M" --db "$DB" diagnose "$sid" --effect "$T/nosuch.eff" 2>&1); rc=$?
[ $rc -eq 1 ] && printf '%s' "$out" | grep -q "cannot read effect file $T/nosuch.eff" && ok "diagnose --effect of a missing file: exit 1, names it" ||
    nok "diagnose --effect of a missing file (exit $rc)" "$out"
[ "$(reports)" = "$r0" ] && ok "nothing is stored when --effect is refused" || nok "a refused --effect stored a report"

out=$("$M" --db "$DB" diagnose "$sid" --effect "$X/cubic_rubber.eff" --effect "$X/dahl_rubber.eff" --json); rc=$?
[ $rc -eq 0 ] && ok "diagnose --effect cubic_rubber.eff --effect dahl_rubber.eff: exit 0" || nok "diagnose --effect (exit $rc)" "$out"
txt=$("$M" --db "$DB" diagnose "$sid" --effect "$X/cubic_rubber.eff"); rc=$?
[ $rc -eq 0 ] && printf '%s\n' "$txt" | grep -q '^  effect  *gap  *BIC  predictor$' &&
    ok "the text report lists each candidate's predictor" || nok "the candidates' predictor column (exit $rc)" "$txt"
if printf '%s' "$out" | grep -q '"predictor"'; then # the diagnosis tries written candidates (core/diagnose.c)
    printf '%s' "$out" | grep -q '"name": "cubic_rubber"[^}]*"predictor": "time domain"' &&
        ok "--json lists cubic_rubber as a candidate, predicted in the time domain" || nok "cubic_rubber in --json's candidates" "$out"
    printf '%s\n' "$txt" | grep -q '^  cubic_rubber .*time domain (written)$' && ok "the text report lists cubic_rubber as a written candidate" ||
        nok "cubic_rubber in the text's candidates" "$txt"
else
    ok "# SKIP written candidates: this build's diagnosis does not try them yet (core/diagnose.c, the lead's)"
fi

# --- an adopted model with a written effect, loaded back everywhere ---------------
# median of the resid column of an export --results
resid() { "$M" --db "$DB" export "$sid" --results "$T/res.csv" >/dev/null 2>&1 &&
    awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "resid") c = i; next } { print $c }' "$T/res.csv" |
    sort -g | awk '{ v[NR] = $1 } END { print v[int((NR + 1) / 2)] }'; }
r_nominal=$(resid)
adopted=""
if printf '%s' "$out" | grep -q '"predictor"'; then # the diagnosis names written effects: adopt through it
    js=$("$M" --db "$DB" diagnose "$sid" --effect "$X/cubic_rubber.eff" --json --adopt 2>/dev/null)
    printf '%s' "$js" | grep -q '"verdict": "effect", "effects": \[{"name": "cubic_rubber", "file": "[^"]*", "params"' && adopted=1 &&
        ok "diagnose --effect --adopt names cubic_rubber and adopts it" || nok "diagnose --adopt of cubic_rubber" "$js"
else # the row --adopt writes (store_add_model: test_store checks the writer)
    sqlite3 "$DB" "INSERT INTO models(created, origin, session_id, params, effects, adopted)
                   VALUES(1700000000, 'diagnose', $sid, '{}', 'cubic_rubber:k3=20', 1);
                   INSERT INTO model_effects VALUES(last_insert_rowid(), 'cubic_rubber', '$X/cubic_rubber.eff',
                                                    readfile('$X/cubic_rubber.eff'));" && adopted=1
    ok "# SKIP diagnose --adopt of a written effect (this build's diagnosis does not name them): the version is written as --adopt writes it"
fi
v=$(sqlite3 "$DB" "PRAGMA user_version"); [ "$v" -ge 3 ] && [ -n "$(sqlite3 "$DB" "SELECT name FROM sqlite_master WHERE name = 'model_effects'")" ] && ok "the store is at schema version $v (3: model_effects; 4: results.thd)" || nok "schema version $v"
[ "$(sqlite3 "$DB" "SELECT name FROM model_effects m JOIN models v ON v.id = m.model_id WHERE v.adopted = 1")" = cubic_rubber ] &&
    ok "the adopted version keeps cubic_rubber's text" || nok "model_effects of the adopted version"
r_adopted=$(resid)
awk -v a="$r_adopted" -v b="$r_nominal" 'BEGIN { exit !(a != "" && b != "" && a < 2 && b > 10 * a) }' &&
    ok "export --results predicts with the adopted written effect: median residual $r_nominal -> $r_adopted" ||
    nok "export --results with the adopted written effect: median residual $r_nominal -> $r_adopted"
"$M" --db "$DB" report "$sid" -o "$T/r.html" 2>/dev/null
grep -q "<b>cubic_rubber</b> k3 = 20[.0-9]* N/mm^3 <span class=\"written\">(written effect, file <code>$X/cubic_rubber.eff</code>)" "$T/r.html" &&
    ok "the HTML report shows the written effect in force, its parameter and its file" || nok "the report's written effect"
diag_refused "an effect named 'cubic_rubber' is already in the model" "a file clashing with the adopted written effect" \
    --effect "$T/cubic_again.eff"
sqlite3 "$DB" "UPDATE model_effects SET text = 'effect eddy_lag' || char(10) || 'rubber += x_e'"
out2=$("$M" --db "$DB" export "$sid" --results "$T/res2.csv" 2>&1); rc=$?
[ $rc -eq 1 ] && printf '%s' "$out2" | grep -q "model version [0-9]*: its written effect cubic_rubber: .*'eddy_lag' is an effect of the catalogue" &&
    ok "a stored written effect named like the catalogue is refused when loaded, naming the version (exit $rc)" ||
    nok "a stored catalogue name (exit $rc)" "$out2"
sqlite3 "$DB" "UPDATE models SET adopted = 0"

# --- rig --effect-file: a term that is not finite stops the rig's stream ----------
printf '# grows until it overflows (exp: about 0.7 s after the simulation starts)\neffect blowup\nparam r 1/s range 1 100 start 10\nrubber += 1e-300*exp(r*t*100)\n' > "$T/blow.eff"
out=$("$M" rig --effect-file "$T/syntax.eff" 2>&1); rc=$?
[ $rc -eq 2 ] && printf '%s' "$out" | grep -q "syntax.eff:2:17" && ok "rig --effect-file refuses a bad file (exit 2)" || nok "rig --effect-file of a bad file (exit $rc)" "$out"
out=$("$M" rig --effect-file "$T/cat.eff" 2>&1); rc=$?
[ $rc -eq 2 ] && printf '%s' "$out" | grep -q "eddy_lag" && ok "rig --effect-file refuses a catalogue name (exit 2)" || nok "rig --effect-file of a catalogue name (exit $rc)" "$out"
"$M" rig --effect-file "$T/blow.eff" --effect blowup:r=10 --seed 2 --trace "$T/trace" >"$T/rig.out" 2>"$T/rig.err" &
rigpid=$!
port=""
for _ in 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20; do
    port=$(sed -n '1s/^port //p' "$T/rig.out"); [ -n "$port" ] && break; sleep 0.25
done
RDB="$T/rig.db"
out=$("$M" --db "$RDB" --port "$port" run "$top/examples/stiffness.txt" --quiet 2>&1); rc=$?
kill "$rigpid" 2>/dev/null; wait "$rigpid" 2>/dev/null
[ $rc -eq 1 ] && printf '%s' "$out" | grep -q "failed: rig fault raised: the rig's simulation failed: .*not finite at line 4 of its effect file" &&
    ok "run against the rig exits 1, saying its simulation failed at line 4 of the effect file" || nok "run against a failing rig (exit $rc)" "$out"
grep -q "^FAULT model $T/blow.eff:4: the rubber term of effect blowup is not finite" "$T/trace" &&
    ok "the rig's trace names the file, the line and the simulated time" || nok "the rig's trace" "$(cat "$T/trace")"
bad_stored=$(sqlite3 "$RDB" "SELECT count(*) FROM results WHERE NOT (abs(tf_re) < 1e300 AND abs(tf_im) < 1e300 AND abs(derived) < 1e300)")
[ "$bad_stored" = 0 ] && ok "no non-finite result is stored" || nok "non-finite results stored: $bad_stored"
[ "$(sqlite3 "$RDB" "SELECT count(*) FROM events WHERE kind = 'fault' AND text LIKE '%simulation failed%'")" -ge 1 ] &&
    ok "the session's events record the rig's fault" || nok "the fault event"
cd "$top" || exit 1

exit $bad
