#!/bin/sh
# e2e_console_effect.sh - issue 21, the console part: from a diagnosis,
# `:effect FILE` loads an effect a person wrote and re-runs the diagnosis
# with it as a candidate beside the catalogue; the view shows the gap
# without the file (the catalogue alone) and with it, and the predictor of
# each candidate; adopting the verdict stores the file's text with the new
# model version, which the shell then predicts with.
#
# The session hides a hardening rubber (cubic_rubber, k3 = 6 N/mm^3) that
# the catalogue cannot explain, simulated small (one stiffness plan) so a
# diagnosis takes seconds.  Scenarios:
#   - diagnosis of the session from the review page: the catalogue alone;
#   - `:effect examples/effects/cubic_rubber.eff` re-runs it: the screen
#     names cubic_rubber, its predictor ("time domain"), and both gaps: the
#     catalogue alone far above 1.3, with the file at most 1.3;
#   - a bad file (a syntax error), a file that is not there and a name
#     that clashes with the catalogue are refused in the status line (the
#     bad one with its FILE:LINE:COL), the report shown stays, and the
#     console stays usable (`:effect` lists the one file in use);
#   - `a` `y` adopts: the stored model version carries the file's text
#     (model_effects), and `mountlab diagnose` against it finds nothing left
#     to explain (verdict none, gap about 1);
#   - `:effect -` forgets the file; the console quits with status 0.
# Every wait polls the screen with a generous wall-clock bound (a diagnosis
# takes 5-30 s on a loaded machine); nothing asserts a duration.
set -u
bin=${MOUNTLAB_BIN:-./mountlab}
case $bin in /*) ;; *) bin=$PWD/$bin ;; esac # the console runs from the top of the tree
here=$(cd "$(dirname "$0")" && pwd)
eff=$here/../examples/effects/cubic_rubber.eff
sock=mountlab-effect-$$
tmp=$(mktemp -d)
n=0
fails=0
T() { tmux -L "$sock" "$@"; }
cleanup() { tmux -L "$sock" kill-server 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT INT TERM
ok() { n=$((n + 1)); echo "ok $n - $1"; }
notok() {
    n=$((n + 1)); fails=$((fails + 1)); echo "not ok $n - $1"
    [ -f "$tmp/last" ] && sed 's/^/#   /' "$tmp/last"
}
check() { if eval "$2"; then ok "$1"; else notok "$1"; fi; }

if ! command -v tmux >/dev/null 2>&1; then
    echo "not ok 1 - tmux is not installed"; exit 1
fi
if ! command -v sqlite3 >/dev/null 2>&1; then
    echo "not ok 1 - sqlite3 is not installed"; exit 1
fi

cap() { T capture-pane -p -t "$1" >"$tmp/last" 2>/dev/null; cat "$tmp/last"; }
# wait_for SESSION REGEX SECONDS: poll the screen until REGEX shows up.
wait_for() {
    i=0; lim=$(($3 * 10))
    while [ $i -lt $lim ]; do
        cap "$1" | grep -q -- "$2" && return 0
        sleep 0.1; i=$((i + 1))
    done
    return 1
}
# wait_gone SESSION REGEX SECONDS: poll the screen until REGEX is gone.
wait_gone() {
    i=0; lim=$(($3 * 10))
    while [ $i -lt $lim ]; do
        cap "$1" | grep -q -- "$2" || return 0
        sleep 0.1; i=$((i + 1))
    done
    return 1
}
keys() { T send-keys -t "$1" "$2"; sleep 0.3; }
cmdline() { T send-keys -t "$1" ":"; T send-keys -t "$1" -l "$2"; T send-keys -t "$1" Enter; sleep 0.5; }
# The number after "$1 " on the screen's line matching $2 (from the last capture).
num_after() { grep -- "$2" "$tmp/last" | head -1 | sed -n "s/.*$1 \([-+0-9.e]*\).*/\1/p"; }

# ---- the session: a hardening rubber the catalogue does not have ----------
"$bin" simulate --plan stiffness --effect-file "$eff" --effect cubic_rubber:k3=6 --seed 5 \
    --csv "$tmp/s.csv" >"$tmp/sim.out" 2>&1 &&
    "$bin" --db "$tmp/s.db" import "$tmp/s.csv" >"$tmp/imp.out" 2>&1
check "a simulated session hiding cubic_rubber is imported as session 1" 'grep -q "as session 1" "$tmp/imp.out"'

printf 'effect bad_rubber\nparam k3 N/mm^3 range 0.01 1000 start 1 log\nrubber += k3*x_e^^3\n' >"$tmp/bad.eff"
printf 'effect eddy_lag\nparam k N/mm range 0.01 1000 start 1 log\nrubber += k*x_e\n' >"$tmp/clash.eff"

cat >"$tmp/con.sh" <<EOF
cd "$here/.." && LANG=C.UTF-8 LC_ALL=C.UTF-8 "$bin" --db "$tmp/s.db" --port sim 2>"$tmp/con.err"
echo \$? >"$tmp/con.rc"
sleep 30
EOF
T new-session -d -s con -x 120 -y 40 "sh $tmp/con.sh"
check "the console starts" 'wait_for con "LINK UP" 30'

# ---- the diagnosis of the catalogue alone -----------------------------------
cmdline con "open 1"
check ":open 1 opens the session in review" 'wait_for con "session 1" 20'
keys con Tab
keys con Enter
check "the diagnosis of the catalogue alone reports" 'wait_for con "verdict: " 120'
check "... and names no written effect" '! grep -q "cubic_rubber\|written effects" "$tmp/last"'

# ---- :effect FILE re-runs it with the file as a candidate --------------------
cmdline con "effect examples/effects/cubic_rubber.eff"
check ":effect FILE re-runs the diagnosis with one written effect" \
    'wait_for con "fitting every effect of the catalogue and 1 written one\|written effects (1)" 20'
check "the re-run reports with the file beside the catalogue" 'wait_for con "written effects (1): gap without [0-9]" 120'
check "the verdict names cubic_rubber" 'grep -q "verdict: effect  cubic_rubber" "$tmp/last"'
check "the candidate table marks the file and says its predictor" \
    'grep -q "cubic_rubber (file) .* time domain" "$tmp/last"'
check "the candidate table has a predictor column" 'grep -q "Candidates .* predictor" "$tmp/last"'
without=$(num_after "without" "written effects (1)")
with=$(num_after "with" "written effects (1)")
check "the gap without the file is far above 1.3 ($without)" \
    'awk -v g="$without" "BEGIN { exit !(g + 0 > 5) }"'
check "the gap with the file is near 1 ($with)" \
    'awk -v g="$with" "BEGIN { exit !(g + 0 > 0.5 && g + 0 <= 1.3) }"'

# ---- bad files are refused; nothing else changes -----------------------------
cmdline con "effect $tmp/bad.eff"
check "a bad file is refused with its FILE:LINE:COL" 'wait_for con "effect refused: $tmp/bad.eff:3:[0-9]*: expected" 10'
check "... and the report shown stays whole" \
    'grep -q "verdict: effect  cubic_rubber" "$tmp/last" && grep -q "written effects (1)" "$tmp/last"'
cmdline con "effect $tmp/nowhere.eff"
check "a missing file is refused, naming it" 'wait_for con "effect refused: cannot read effect file $tmp/nowhere.eff" 10'
cmdline con "effect $tmp/clash.eff"
check "a name of the catalogue is refused" 'wait_for con "effect refused: .*eddy_lag.* catalogue" 10'
cmdline con "effect"
check ":effect lists the one file in use (the console is still usable)" \
    'wait_for con "effect files tried: cubic_rubber (examples/effects/cubic_rubber.eff)$" 10'
keys con Down
check "the candidate selection still moves (to the second, a catalogue effect)" \
    'wait_gone con "+ candidate cubic" 10 && grep -q "+ candidate [a-z]" "$tmp/last"'

# ---- adopting a verdict that names the file ---------------------------------
keys con a
check "a asks before adopting" 'wait_for con "Adopt the diagnosed model" 10'
keys con y
check "the adoption is stored" 'wait_for con "model version 1 adopted" 30'
check "the stored version carries the file's text" \
    '[ "$(sqlite3 "$tmp/s.db" "SELECT m.id || \" \" || e.name FROM models m JOIN model_effects e ON e.model_id = m.id WHERE m.adopted = 1")" = "1 cubic_rubber" ] &&
     sqlite3 "$tmp/s.db" "SELECT text FROM model_effects" | grep -q "rubber += k3\*x_e^3"'
check "its effects switch cubic_rubber on" \
    'sqlite3 "$tmp/s.db" "SELECT effects FROM models WHERE adopted = 1" | grep -q "^cubic_rubber:k3=6\.0"'
"$bin" --db "$tmp/s.db" diagnose 1 >"$tmp/diag.out" 2>&1
cp "$tmp/diag.out" "$tmp/last"
g=$(sed -n 's/^gap \([0-9.e+-]*\) over.*/\1/p' "$tmp/diag.out")
check "diagnose against the adopted version: cubic_rubber in force, nothing left (gap $g)" \
    'grep -q "against the adopted model version" "$tmp/diag.out" && grep -q "^verdict: none" "$tmp/diag.out" &&
     awk -v g="$g" "BEGIN { exit !(g + 0 > 0.5 && g + 0 <= 1.3) }"'

# ---- forgetting, quitting ----------------------------------------------------
cmdline con "effect -"
check ":effect - forgets the file" 'wait_for con "effect: 1 file forgotten" 10'
cmdline con "effect"
check "... and none is listed" 'wait_for con "effect: no file loaded" 10'
keys con q
i=0; while [ $i -lt 100 ] && [ ! -s "$tmp/con.rc" ]; do sleep 0.1; i=$((i + 1)); done
cp "$tmp/con.err" "$tmp/last" 2>/dev/null
check "the console quits with status 0" '[ "$(cat "$tmp/con.rc" 2>/dev/null)" = 0 ]'

echo "1..$n"
[ $fails -eq 0 ]
