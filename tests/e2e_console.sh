#!/bin/sh
# e2e_console.sh - the real console under tmux, driven by keys, read as text.
#
# Scenarios: it starts on the virtual rig; the bias changes through the
# command line; an interlock violation is shown and refused (the set-point
# stays); a short sweep puts measured points beside the model's curve in the
# Bode view; help opens; the layout follows a resize to 80x24 and back; q
# asks first while a sweep runs; q quits with status 0 and the terminal
# restored (stty settings identical before and after); SIGTERM also restores
# it; --ascii draws no byte outside ASCII.  Screens at fixed sizes are
# compared with tests/screens/*.txt after masking what noise and time change
# (see mask below); tests/regen_screens.sh rewrites them (REGEN=1).
#
# Needs $MOUNTLAB_BIN (scripts/runtests.sh sets it) and tmux.  Every tmux
# server it starts is private (-L mountlab-test-PID) and killed on exit.
set -u
bin=${MOUNTLAB_BIN:-./mountlab}
here=$(cd "$(dirname "$0")" && pwd)
screens=$here/screens
sock=mountlab-test-$$
tmp=$(mktemp -d)
cleanup() { tmux_kill; rm -rf "$tmp"; }
trap cleanup EXIT INT TERM
. "$here/helpers/tmux.sh"
tmux_require

# The masked form of a screen: what stays put from run to run.  Braille
# cells, point markers and digits change with noise, autoscale and time, and
# tick labels shift the charts sideways, so: braille and markers -> blank,
# numbers -> '#', tick glyphs -> the line, then every run of one character
# squeezed to one and trailing blanks dropped.
# Bytes, in the C locale: braille is E2 A0..A3 xx, the markers E2 97 8F/86,
# box drawing E2 94 xx.
mask() {
    LC_ALL=C sed -E -e 's/\xe2[\xa0-\xa3][\x80-\xbf]/ /g' -e 's/\xe2\x97[\x86\x8f]/ /g' \
        -e 's/\xe2\x94[\x80-\xbf]//g' -e 's/[-+]?[0-9][0-9.e+-]*//g' \
        -e 's/[|+]//g' -e 's/(.)\1+/\1/g' -e 's/ +$//' -e 's/^ //'
}
braille=$(printf '\342[\240-\243]')
# screen NAME SESSION: compare (or with REGEN=1 write) a committed screen.
screen() {
    cap "$2" >"$tmp/$1.raw"
    if [ "${REGEN:-0}" = 1 ]; then
        mkdir -p "$screens"; cp "$tmp/$1.raw" "$screens/$1.txt"; ok "screen $1 regenerated"; return
    fi
    if [ ! -f "$screens/$1.txt" ]; then notok "screen $1: no tests/screens/$1.txt (run tests/regen_screens.sh)"; return; fi
    mask <"$screens/$1.txt" >"$tmp/$1.want"; mask <"$tmp/$1.raw" >"$tmp/$1.got"
    if diff -u "$tmp/$1.want" "$tmp/$1.got" >"$tmp/$1.diff"; then
        ok "screen $1 matches tests/screens/$1.txt (masked)"
    else
        cp "$tmp/$1.diff" "$tmp/last"; notok "screen $1 differs from tests/screens/$1.txt (masked)"
    fi
}

# start NAME W H ARGS: the console in a private tmux session, wrapped so we
# learn its exit status and the terminal settings before and after it; its
# store is $condb (default $tmp/s.db); the operator is pinned (USER), the
# committed review screen shows it.
start() {
    name=$1; w=$2; h=$3; shift 3
    cat >"$tmp/$name.sh" <<EOF
stty -a >"$tmp/$name.before" 2>&1
LANG=C.UTF-8 LC_ALL=C.UTF-8 USER=e2e-op "$bin" --db "${condb:-$tmp/s.db}" $* 2>"$tmp/$name.err"
echo \$? >"$tmp/$name.rc"
stty -a >"$tmp/$name.after" 2>&1
sleep 30
EOF
    T new-session -d -s "$name" -x "$w" -y "$h" "sh $tmp/$name.sh"
}
restored() { cmp -s "$tmp/$1.before" "$tmp/$1.after"; }

# ---- the main session: 100x30 -----------------------------------------------
start main 100 30
check "console starts on the virtual rig (link up, live page)" \
    'wait_for main "LINK UP" 15 && cap main | grep -q "Controls" && cap main | grep -q "Scope"'
cmdline main "set amp 0.5"
cmdline main "set freq 10"
check "continuous excitation shows on the scope (braille traces at 10 Hz)" \
    'wait_for main "Shaker *0.500 *0.500 *mm" 5 && wait_for main "10.00 Hz" 5 && cap main | LC_ALL=C grep -q "$braille"'

cmdline main "set bias 1.2"
check "the bias changes through the command line" 'wait_for main "Bias *1.200 *1.200 *A" 5'

cmdline main "set osc 1.5"
check "an oscillation above the bias is refused and shown, not sent" \
    'wait_for main "refused" 5 && cap main | grep -q "Osc amp *0.000 *0.000 *A"'

cmdline main "sweep stiffness 10 40 3 log"
check "a short sweep runs and finishes" 'wait_for main "sweep done" 60'
check "the Bode view shows measured points beside the model curve" \
    '[ "$(cap main | grep -o "●" | wc -l)" -ge 4 ] && cap main | grep -q "run 1" && cap main | grep -q "model"'
screen live_100x30 main

keys main Tab
check "review lists the recorded session" 'wait_for main "Sessions (1)" 5 && cap main | grep -q "stiffness"'
keys main Enter
check "Enter opens its curves (points against the model in force)" \
    'wait_for main "Bode stiffness  session 1" 5 && [ "$(cap main | grep -o "●" | wc -l)" -ge 4 ]'
screen review_100x30 main
# issue 22: a reviewed session showed no THD (the store kept none); the
# step table (v) gives it per step from the stored results
keys main v
check "review's step table (v) shows each recorded step's THD" \
    'wait_for main "THD %" 5 && [ "$(cap main | awk "/THD %/ { on = 1; next } on && \$1 == 1 && NF >= 9 && \$NF ~ /^[0-9]+\\.[0-9][0-9]\$/" | wc -l)" -ge 3 ]'
keys main v
keys main n
T send-keys -t main -l "e2e note"; T send-keys -t main Enter; sleep 0.5
check "n adds a note to the selected session" 'wait_for main "e2e note" 5'
keys main Tab
keys main Enter
check "the diagnosis runs on the session without blocking, and reports" \
    'wait_for main "diagnosing session\|verdict\|diagnosis failed" 5 && wait_for main "verdict: \|diagnosis failed" 60'
keys main Tab

keys main "?"
check "? opens the help with every key" 'wait_for main "Keys (Esc" 5 && cap main | grep -q "quit (asks first"'
screen help_100x30 main
keys main Escape

T resize-window -t main -x 80 -y 24 2>/dev/null || T resize-pane -t main -x 80 -y 24
sleep 0.8
check "after a resize to 80x24 the layout fits (no line wider than 80, status kept)" \
    'wait_for main "LINK UP" 5 && [ "$(cap main | LC_ALL=C.UTF-8 wc -L)" -le 80 ] && [ "$(cap main | wc -l)" -le 24 ]'
screen live_80x24 main
T resize-window -t main -x 100 -y 30 2>/dev/null || T resize-pane -t main -x 100 -y 30
sleep 0.8
check "back at 100x30 the wide layout returns" 'wait_for main "LINK UP" 5 && cap main | grep -q "Spacing"'

cmdline main "sweep stiffness 5 20 6 log"
sleep 0.5
keys main q
check "q while a sweep runs asks first" 'wait_for main "stop it and quit" 5'
keys main n
check "answering n keeps the console running" '! wait_exit "$tmp/main.rc" 1 && cap main | grep -q "LINK UP"'
keys main q
keys main y
check "q then y quits with exit status 0" 'wait_exit "$tmp/main.rc" 10 && [ "$(cat "$tmp/main.rc")" = 0 ]'
check "the terminal is restored after q (stty identical)" 'restored main'
check "the console wrote nothing on stderr (no sanitizer report, no stray output)" '[ ! -s "$tmp/main.err" ]'

# ---- the diagnosis page of an unexplained session (issue 22) ----------------
# The page wrapped the summary twice (drawn twice, cut after three rows) and
# said "gap before X after X" where the report gives the best gap reached.
# outside_cubic_rubber is outside the catalogue: `unexplained` (tests/data).
data=${MOUNTLAB_TESTDATA:-$here/data}
"$bin" --db "$tmp/u.db" import "$data/outside_cubic_rubber.csv.gz" >/dev/null 2>&1
cp "$tmp/u.db" "$tmp/u_cli.db"
"$bin" --db "$tmp/u_cli.db" diagnose 1 --json >"$tmp/u.json" 2>/dev/null
condb=$tmp/u.db start diag 100 30
wait_for diag "LINK UP" 15 >/dev/null
keys diag Tab
wait_for diag "Sessions (1)" 10 >/dev/null
keys diag Enter
keys diag Tab
keys diag Enter
check "the diagnosis page reports the unexplained verdict" 'wait_for diag "verdict: unexplained" 120'
# the rows between the title and the verdict, joined: the summary, once and whole
cap diag | awk '/Diagnosis of session 1/ { on = 1; next } /^verdict: / { on = 0 } on' >"$tmp/u.rows"
check "... its summary is drawn once and whole (the rows above the verdict are the report's summary)" \
    'python3 -c "import json,sys
want = \" \".join(json.load(open(sys.argv[1]))[\"summary\"].split())
got = \" \".join(open(sys.argv[2]).read().split())
sys.exit(got != want)" "$tmp/u.json" "$tmp/u.rows"'
gapline=$(python3 -c 'import json,sys; d = json.load(open(sys.argv[1]))
print("gap before %.4g  best reached %.4g" % (d["gap_before"], d["gap_after"]))' "$tmp/u.json")
check "... its gap line gives the best gap reached, as the report does ($gapline)" \
    'cap diag | grep -qF "$gapline"'
keys diag q
wait_exit "$tmp/diag.rc" 10 >/dev/null

# ---- SIGTERM restores the terminal ------------------------------------------
start term 100 30
wait_for term "LINK UP" 15 >/dev/null
pane=$(T display-message -p -t term '#{pane_pid}')   # the wrapper sh; its child is the console
pid=$(pgrep -P "$pane" | head -1)
check "SIGTERM ends the console and restores the terminal" \
    '[ -n "$pid" ] && kill -TERM "$pid" && wait_exit "$tmp/term.rc" 10 && restored term'

# ---- ASCII mode ---------------------------------------------------------------
start ascii 80 24 --ascii
check "--ascii draws the live page in plain ASCII" \
    'wait_for ascii "LINK UP" 15 && sleep 0.5 && ! cap ascii | LC_ALL=C grep -q "[^ -~]"'
screen ascii_80x24 ascii
keys ascii q
check "--ascii console quits cleanly" 'wait_exit "$tmp/ascii.rc" 10 && [ "$(cat "$tmp/ascii.rc")" = 0 ] && restored ascii'

[ $fails -eq 0 ]
