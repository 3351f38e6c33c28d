#!/bin/sh
# e2e_console_truth.sh - issue 15: what the operator types is what the rig
# gets, and the screen tells the truth.  The real console under tmux, on a
# separate `mountlab rig --trace` on a pty, so what was sent is read on the
# rig side (its trace: one line per command it decoded), not on the screen.
#
# Scenarios, each a defect of issue 15 reproduced before it was fixed:
#   - typing `1.5` Enter into Bias sends exactly SET_BIAS 1.5 (the `1` used to
#     switch pages and be eaten: `set bias .5` went out);
#   - every printable key typed into every field sends nothing but the typed
#     value (no page switch, no sweep, no quit, no other command);
#   - during a multi-run sweep the Controls panel's in-force column shows the
#     running step's set-points (run r/m, the run's bias, the step's
#     frequency) and the scope legend the same frequency;
#   - at 80 Hz the phase point sits on the model curve on screen;
#   - review reaches every run of a session (`]` steps through them);
#   - the diagnosis' candidate selection changes the plot;
#   - an active limit listed on the scope with its peak; a trip raises the
#     ALARM banner and is in the session's events;
#   - below 80x24 a "terminal too small" screen, restored when resized back;
#   - the rig killed under the console: a LINK DOWN banner, rate `--`, and a
#     set-point refused with the reason.
# Every wait polls the screen or the trace with a generous bound (the
# machine may be loaded); nothing asserts a duration.
set -u
bin=${MOUNTLAB_BIN:-./mountlab}
sock=mountlab-truth-$$
tmp=$(mktemp -d)
rigpid=
cleanup() {
    tmux_kill
    [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null
    rm -rf "$tmp"
}
trap cleanup EXIT INT TERM
. "$(cd "$(dirname "$0")" && pwd)/helpers/tmux.sh"
tmux_require

# wait_trace REGEX SECONDS: poll the rig's trace until a line matches.
wait_trace() {
    i=0; lim=$(($2 * 10))
    while [ $i -lt $lim ]; do
        grep -q -- "$1" "$tmp/trace" 2>/dev/null && return 0
        sleep 0.1; i=$((i + 1))
    done
    cp "$tmp/trace" "$tmp/last" 2>/dev/null
    return 1
}
# The rig's set-point commands from line $1 of the trace on (streams and
# safe-state commands are the engine's own bookkeeping, not set-points).
sets_since() { tail -n +"$1" "$tmp/trace" | grep '^SET_' | grep -v '^SET_SOS'; }

# ---- the rig on a pty, with a hidden effect for the diagnosis --------------
"$bin" rig --trace "$tmp/trace" --seed 5 --effect eddy_lag:tau_e=0.0015 >"$tmp/rig.out" 2>&1 &
rigpid=$!
i=0
while [ $i -lt 150 ] && ! grep -q '^port ' "$tmp/rig.out"; do sleep 0.1; i=$((i + 1)); done
port=$(sed -n 's/^port //p' "$tmp/rig.out")
if [ -z "$port" ]; then echo "not ok 1 - mountlab rig printed no port"; cat "$tmp/rig.out"; exit 1; fi

cat >"$tmp/con.sh" <<EOF
LANG=C.UTF-8 LC_ALL=C.UTF-8 USER=e2e-op "$bin" --db "$tmp/s.db" --port "$port" 2>"$tmp/con.err"
echo \$? >"$tmp/con.rc"
sleep 30
EOF
T new-session -d -s con -x 120 -y 40 "sh $tmp/con.sh"
check "the console starts on the pty rig" 'wait_for con "LINK UP" 30 && wait_trace "^SET_BIAS 0 ok" 20'

# ---- defect 1: digits go to the field ----------------------------------------
start=$(($(wc -l <"$tmp/trace") + 1))
lit con "1.5"
check "the typed value is visible in the field before it is sent" 'wait_for con "Bias *1\.5_" 10'
keys con Enter
check "typing 1.5 Enter into Bias sends exactly SET_BIAS 1.5 (rig side)" \
    'wait_trace "^SET_BIAS 1.5 ok" 20 && [ "$(sets_since $start)" = "SET_BIAS 1.5 ok" ]'
check "after the ack the field shows the acknowledged bias" 'wait_for con "Bias *1\.500 *1\.500" 10'

# Every printable key that is not part of a number, typed into every field
# between the characters of its value: only the value may reach the rig.
junk=' !"#$%&'"'"'()*,/:;<=>?@ABCDFGHIJKLMNOPQRSTUVWXYZ[\]^_`abcdfghijklmnopqrstuvwxyz{|}~'
typefield() { # typefield VALUE: open the selected field, type VALUE with junk between, Enter
    keys con Enter
    v=$1
    while [ -n "$v" ]; do
        c=$(printf '%s' "$v" | cut -c1); v=$(printf '%s' "$v" | cut -c2-)
        lit con "$c"; lit con "$junk"
    done
    keys con Enter
}
start=$(($(wc -l <"$tmp/trace") + 1))
keys con Down; typefield 0.3   # Osc amp
keys con Down; typefield 0.25  # Shaker amp
keys con Down; typefield 12.5  # Frequency
keys con Down; typefield 7     # Sweep from (planned only)
keys con Down; typefield 30    # Sweep to
keys con Down; typefield 4     # Points
wait_trace "^SET_FREQ 12.5 ok" 20 >/dev/null
sleep 1
check "every printable key into every field: the rig received only the typed values" \
    '[ "$(sets_since $start | tr "\n" ";")" = "SET_OSC 0.3 ok;SET_SHAKER 0.25 ok;SET_FREQ 12.5 ok;" ]'
check "... the plan fields hold the typed values, the page did not change, nothing runs" \
    'cap con | grep -q "from *7\.00" && cap con | grep -q "to *30\.00" && cap con | grep -q "Points *4" &&
     cap con | grep -q "Controls" && cap con | grep -q "s start sweep"'

# ---- defect 2: the panel shows the running step -----------------------------
cmdline con "set freq 0"
cmdline con "sweep actuator 5 20 4 log biases 0.8,1.6"
check "during run 2 of 2 the panel shows the run's bias and the test in force" \
    'wait_for con "run 2/2" 90 && wait_for con "Bias .* 1\.600 *A" 10 && cap con | grep -q "Test .* actuator"'
check "... and the scope legend's frequency is the panel's in-force frequency" \
    'f=$(cap con | sed -n "s/.*Freq[^0-9]*[0-9.]* *\([0-9.]*\) *Hz.*/\1/p" | head -1);
     [ -n "$f" ] && cap con | grep -q "Scope.* $f Hz"'
wait_for con "sweep done" 90 >/dev/null

# ---- defect 3: the 80 Hz phase point and curve agree on screen ---------------
cmdline con "sweep actuator at 60,80"
wait_for con "sweep done" 60 >/dev/null
cap con >"$tmp/phase.txt"
check "the 80 Hz phase point sits on the model curve (same rows on screen)" \
    'python3 - "$tmp/phase.txt" <<"PY"
import sys
rows = open(sys.argv[1], encoding="utf-8").read().split("\n")
# the phase chart: the rows below the one labelled "phase deg"
top = [i for i, r in enumerate(rows) if "phase deg" in r]
if not top: sys.exit("no phase chart")
chart = rows[top[0]:]
pts = [(i, r.rfind("\u25cf")) for i, r in enumerate(chart) if "\u25cf" in r]
if not pts: sys.exit("no phase point")
i, c = max(pts, key=lambda p: p[1])        # the rightmost point: 80 Hz
def curve(j, k):
    return 0 <= j < len(chart) and 0 <= k < len(chart[j]) and 0x2800 < ord(chart[j][k]) <= 0x28ff
near = any(curve(j, k) for j in range(i - 2, i + 3) for k in (c - 2, c - 1, c + 1))
sys.exit(0 if near else "80 Hz point at row %d col %d has no curve within 2 rows" % (i, c))
PY'

# ---- defect 5: review reaches every run ----------------------------------------
keys con Tab
check "Tab goes to review, which lists the session with its operator (\$USER)" \
    'wait_for con "Sessions (1)" 10 && cap con | grep -q "e2e-op"'
cmdline con "operator Ada Lovelace"
check ":operator NAME is stored with the session (through the shell) and shown in review" \
    'wait_for con "operator of session 1 stored" 20 && wait_for con "Ada Lovel" 10'
keys con Enter
check "the opened session shows run 1 of 3 with its test and bias" \
    'wait_for con "run 1/3 actuator bias 0\.8" 20'
keys con "]"
check "] steps to run 2 (bias 1.6)" 'wait_for con "run 2/3 actuator bias 1\.6" 20'
keys con "]"
check "] steps to run 3 (the 60, 80 Hz run)" 'wait_for con "run 3/3 actuator" 20'
keys con "}"
check "the Bode cursor reads frequency, measured, model and the normalised residual" \
    'wait_for con "cursor 60 Hz  measured .* deg  model .* deg  residual [0-9.]* se" 10'
keys con v
check "v shows the step table with the residual and THD columns, the cursor's step in it" \
    'wait_for con "Steps actuator" 10 && cap con | grep -q "resid *THD" && cap con | grep -q "^ *3 *1 *60 "'
keys con v
keys con Escape

# ---- defect 4: the diagnosis' candidate changes the plot ---------------------
keys con Tab
keys con Enter
check "the diagnosis reports on the session" 'wait_for con "verdict: \|diagnosis failed" 120 && cap con | grep -q "verdict: "'
cap con | sed -n '/candidate/,$p' >"$tmp/cand0"
keys con Down
sleep 0.5
cap con | sed -n '/candidate/,$p' >"$tmp/cand1"
check "moving the candidate selection changes the overlaid curve" '! cmp -s "$tmp/cand0" "$tmp/cand1"'
check "the candidate curve is drawn with its own glyph and named in the legend" \
    'cap con | grep -q "+ candidate [a-z_]" && cap con | grep -q "~ proposed"'

# ---- limits visible ------------------------------------------------------------
keys con Tab   # diagnosis -> live
cmdline con "set freq 10"
cmdline con "set limit disp 0.1 stop"
check "an active limit is listed on the scope with the live peak beside it" \
    'wait_for con "limits .*x 0\.1 mm peak" 20'
cmdline con "stream 3"
check "a limit trip raises the ALARM banner" 'wait_for con "ALARM: " 30'
check "... and the trip is in the session's event log (sessions --search finds it)" \
    't=$(cap con | sed -n "s/.*ALARM: \(.\{1,16\}\).*/\1/p" | head -1);
     [ -n "$t" ] && "$bin" --db "$tmp/s.db" sessions --search "$t" 2>/dev/null | grep -q "actuator"'

# ---- small terminals --------------------------------------------------------
T resize-window -t con -x 40 -y 12 2>/dev/null || T resize-pane -t con -x 40 -y 12
check "at 40x12 the console says the terminal is too small and what it needs" \
    'wait_for con "terminal too small (need 80x24)" 10'
T resize-window -t con -x 120 -y 40 2>/dev/null || T resize-pane -t con -x 120 -y 40
check "resized back, the screen returns" 'wait_for con "LINK UP" 10 && ! cap con | grep -q "too small"'

# ---- link down ----------------------------------------------------------------
keys con BTab; keys con BTab
kill "$rigpid"; rigpid=
check "the rig killed: a LINK DOWN banner and no sample rate" \
    'wait_for con "LINK DOWN" 30 && wait_for con "link down" 10 && cap con | grep -q "| -- S/s"'
cmdline con "set bias 1.0"
check "a set-point with the link down is refused with the reason" 'wait_for con "refused: .*link" 10'

keys con q
keys con y
check "the console quits with status 0" 'i=0; while [ $i -lt 100 ] && [ ! -s "$tmp/con.rc" ]; do sleep 0.1; i=$((i+1)); done; [ "$(cat "$tmp/con.rc" 2>/dev/null)" = 0 ]'

[ $fails -eq 0 ]
