#!/bin/sh
# e2e_console_design.sh - issue 23, the console part: the diagnosis page
# proposes the next experiment beside the diagnosis, `n` runs it on the rig
# appended to the diagnosed session, and when it ends the page shows the
# diagnosis before and after it.
#
# The session is tests/e2e_design.sh's: a short actuator sweep (4 steps, 5
# to 12 Hz) on a virtual rig hiding sensor_delay (`mountlab rig --effect
# sensor_delay:tau_d=0.0005 --seed 41` on its own pty), which cannot tell
# a delay in the sensors from a lag in the coil.  The real console, under
# a private tmux server, on that store and that rig:
#   - the session's diagnosis page says `ambiguous` and proposes to
#     separate the two (goal, steps, rig time within the default 60 s, the
#     two hypotheses in the expected gain), with `n` named beside it; the
#     help lists the key and the command line's `design` and `next`;
#   - `n` while another program runs is refused on the bottom line with the
#     shell's reason (shell_run_appended), the session unchanged, and that
#     program's end does not start a diagnosis;
#   - `n` runs it: the page says it runs, appended to session 1, with its
#     progress; once it ends (about 8 s of rig time) the grown session is
#     diagnosed again and the page shows ambiguous before, effect
#     sensor_delay after, with what was expected and what came;
#   - the session grew by the proposal's runs, marked appended (sqlite3 and
#     `mountlab sessions --json`), and both diagnoses are stored on it;
#     `mountlab diagnose` agrees with the page; the console quits with 0.
# Every wait polls the screen with a generous wall-clock bound (a loaded
# machine only makes it slower); nothing asserts a duration.
set -u
bin=${MOUNTLAB_BIN:-./mountlab}
case $bin in /*) ;; *) bin=$PWD/$bin ;; esac # the console runs from the top of the tree
here=$(cd "$(dirname "$0")" && pwd)
sock=mountlab-design-$$
tmp=$(mktemp -d)
rigpid=""
cleanup() {
    tmux -L "$sock" kill-server 2>/dev/null
    [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null
    rm -rf "$tmp"
}
trap cleanup EXIT INT TERM
. "$here/helpers/tmux.sh"
tmux_require
if ! command -v sqlite3 >/dev/null 2>&1; then
    echo "not ok 1 - sqlite3 is not installed"; exit 1
fi
# wait_gone SESSION REGEX SECONDS: poll the screen until REGEX is gone.
wait_gone() {
    _i=0; _lim=$(($3 * 10))
    while [ $_i -lt $_lim ]; do
        cap "$1" | grep -q -- "$2" || return 0
        sleep 0.1; _i=$((_i + 1))
    done
    return 1
}
runs() { sqlite3 "$tmp/s.db" "SELECT count(*) FROM runs WHERE session_id = 1 AND appended = $1" 2>&1; }
le() { awk -v a="$1" -v b="$2" 'BEGIN { exit !(a != "" && a + 0 > 0 && a + 0 <= b + 0) }'; }

# ---- the session: a short actuator sweep that leaves it ambiguous ----------
"$bin" rig --effect sensor_delay:tau_d=0.0005 --seed 41 >"$tmp/rig.out" 2>"$tmp/rig.err" &
rigpid=$!
i=0; port=""
while [ $i -lt 100 ] && [ -z "$port" ]; do
    port=$(awk '$1 == "port" { print $2; exit }' "$tmp/rig.out" 2>/dev/null)
    [ -z "$port" ] && sleep 0.1
    i=$((i + 1))
done
check "a virtual rig hiding sensor_delay serves a pty" '[ -n "$port" ]'
printf 'set bias 1\nset osc 0.2\nsweep actuator 5 12 4\n' >"$tmp/short.txt"
"$bin" --db "$tmp/s.db" --port "$port" run "$tmp/short.txt" >/dev/null 2>"$tmp/run.err"
check "the short actuator sweep is recorded as session 1 (one run)" '[ $? -eq 0 ] && [ "$(runs 0)" = 1 ]'

cat >"$tmp/con.sh" <<EOF
cd "$here/.." && LANG=C.UTF-8 LC_ALL=C.UTF-8 "$bin" --db "$tmp/s.db" --port "$port" 2>"$tmp/con.err"
echo \$? >"$tmp/con.rc"
sleep 30
EOF
T new-session -d -s con -x 120 -y 40 "sh $tmp/con.sh"
check "the console starts on the session's rig" 'wait_for con "LINK UP" 30'

# ---- the diagnosis and the proposal beside it -------------------------------
cmdline con "open 1"
check ":open 1 opens the session in review" 'wait_for con "session 1" 20'
keys con Tab
keys con Enter
check "the session's diagnosis says ambiguous" 'wait_for con "verdict: ambiguous" 120'
check "... and proposes the next experiment to separate them, with its key" \
    'wait_for con "Next experiment (n: run it, appended to session 1): separate, [0-9]* steps, [0-9.]* s of rig time" 10'
steps=$(sed -n 's/.*): separate, \([0-9]*\) steps, .*/\1/p' "$tmp/last" | head -1)
secs=$(sed -n 's/.*): separate, [0-9]* steps, \([0-9.]*\) s of rig time.*/\1/p' "$tmp/last" | head -1)
check "its $steps steps take $secs s of rig time, within the default budget of 60 s" \
    '[ "${steps:-0}" -ge 1 ] && le "$secs" 60'
check "its shape and the expected gain name both hypotheses" \
    'grep -q "actuator step" "$tmp/last" && grep -q "expected: \(sensor_delay vs eddy_lag\|eddy_lag vs sensor_delay\): chi-square difference" "$tmp/last"'
# down N: scroll the help N rows.
down() { T send-keys -t con $(yes Down | head -"$1" | tr '\n' ' '); sleep 0.5; }
keys con "?"
down 12
check "the help lists n on the diagnosis page" 'wait_for con "n .*diagnosis .*run the next experiment proposed" 10'
down 60
check "... and the command line's design and next" \
    'wait_for con "design \[BUDGET\]" 10 && grep -q "next .*run the proposal" "$tmp/last"'
keys con Escape

# ---- refused while another program runs: nothing moves ----------------------
cmdline con "wait 60"
keys con n
check "n while a program runs is refused on the bottom line with the shell's reason" \
    'wait_for con "next experiment refused: a program is running" 10'
check "... the session is unchanged and the proposal stays" \
    '[ "$(runs 1)" = 0 ] && grep -q "Next experiment (n: run it" "$tmp/last"'
cmdline con "stop"
sleep 1
check "... and that program's end starts no diagnosis" \
    '! cap con | grep -q "diagnosing session" && grep -q "verdict: ambiguous" "$tmp/last"'

# ---- n: the experiment, appended, then before and after ---------------------
keys con n
check "n runs it on the rig, appended to session 1" \
    'wait_for con "Next experiment running on the rig, appended to session 1: separate" 15'
check "once it ends the grown session's before and after are shown" \
    'wait_for con "Next experiment, appended to session 1: before and after" 180'
check "verdict: ambiguous before, effect after" 'grep -q "verdict  *ambiguous  *effect" "$tmp/last"'
check "named: both undecided before, sensor_delay with tau_d after" \
    'grep -q "named  *sensor_delay | eddy_lag (undecided)  *sensor_delay tau_d=" "$tmp/last"'
check "what the proposal expected and what came, side by side" \
    'grep -q "expected .*a BIC difference of about" "$tmp/last" && grep -q "came .*sensor_delay lower; verdict effect" "$tmp/last"'
check "the page's verdict is effect sensor_delay" 'grep -q "verdict: effect  sensor_delay" "$tmp/last"'

# ---- the store: the session grew, both diagnoses on it ----------------------
grown=$(runs 1)
check "session 1 grew by the proposal's runs, marked appended ($grown)" '[ "${grown:-0}" -ge 1 ] && [ "$(runs 0)" = 1 ]'
"$bin" --db "$tmp/s.db" sessions --json >"$tmp/sessions.json" 2>&1
cp "$tmp/sessions.json" "$tmp/last"
check "sessions --json counts its $((grown + 1)) runs" \
    'grep -q "\"session\": 1, .*\"runs\": $((grown + 1))," "$tmp/sessions.json"'
nrep=$(sqlite3 "$tmp/s.db" "SELECT count(*) FROM reports WHERE session_id = 1 AND kind = 'diagnose'")
check "both diagnoses are stored on the session ($nrep)" '[ "${nrep:-0}" -ge 2 ]'
"$bin" --db "$tmp/s.db" diagnose 1 --json >"$tmp/diag.json" 2>&1
cp "$tmp/diag.json" "$tmp/last"
check "mountlab diagnose agrees: effect, sensor_delay" \
    'grep -q "\"verdict\": \"effect\"" "$tmp/diag.json" && grep -q "\"name\": \"sensor_delay\", \"params\"" "$tmp/diag.json"'

keys con q
wait_exit "$tmp/con.rc" 10
cp "$tmp/con.err" "$tmp/last" 2>/dev/null
check "the console quits with status 0" '[ "$(cat "$tmp/con.rc" 2>/dev/null)" = 0 ]'

echo "1..$n"
[ $fails -eq 0 ]
