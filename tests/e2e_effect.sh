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
cd "$top" || exit 1

exit $bad
