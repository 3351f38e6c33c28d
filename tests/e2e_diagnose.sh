#!/bin/sh
# e2e_diagnose.sh - the discrepancy workflow end to end through the CLI:
# `simulate --csv` (effects hidden) -> `import` -> `diagnose --json` on a
# real store, and the example sweeps of an independent simulator (tests/data).
# Each hidden effect must be named (and only it) with its true value inside
# the reported 95% interval and the gap brought from well above the noise to
# near it; nothing hidden gives `none`; an off-nominal C1 gives `refit`
# naming C1; two effects together are both named; a sweep that cannot
# reveal an effect does not name it; --adopt stores a model that then
# explains the data; refusals exit 2.  The effect values here are a second
# draw beside tests/test_diagnose.c's.  Issue 17: the three new effects
# (simulate and the virtual rig: `rig --effect`, a script run over its pty),
# plain misfits give `refit` naming the parameter, a mechanism outside the
# catalogue (written by test_diagnose) gives `unexplained` and --adopt is
# refused with exit 2, a too-noisy session gives `none` with its detection
# limits.
set -u
M=${MOUNTLAB_BIN:-./mountlab}
D=${MOUNTLAB_TESTDATA:-$(cd "$(dirname "$0")" && pwd)/data}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
DB="$T/s.db"
n=0; bad=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; }
check() { if eval "$2"; then ok "$1"; else nok "$1"; fi; }
# Under the sanitizers (build-asan, 3-10 times slower) a subset of the
# synthetic sessions of each kind runs (four catalogue effects, two lines,
# one misfit): that build checks memory on every path of the workflow, the
# default build checks the numbers over all of them.
case "$M" in *asan*) full=0 ;; *) full=1 ;; esac
skipped=""
want() { [ $full -eq 1 ] || case " $2 " in *" $1 "*) true ;; *) skipped="$skipped $1"; false ;; esac; }

# session number of an import of FILE
import() { "$M" --db "$DB" import "$1" --json | sed -n 's/.*"session": \([0-9]*\).*/\1/p'; }
verdict() { echo "$1" | sed -n 's/.*"verdict": "\([a-z]*\)".*/\1/p'; }
# names in "effects" (entries with params, unlike candidates)
named() { echo "$1" | grep -o '"name": "[a-z_]*", "params"' | sed 's/"name": "\([a-z_]*\)".*/\1/' | tr '\n' ' ' | sed 's/ $//'; }
num() { echo "$1" | sed -n "s/.*\"$2\": \([-0-9.e+]*\).*/\1/p"; }
ci() { echo "$1" | sed -n "s/.*\"ci95\": {[^}]*\"$2\": \[\([^],]*\), \([^]]*\)\].*/\1 \2/p"; }
inside() { # JSON PARAM TRUE
    set -- "$3" $(ci "$1" "$2")
    [ $# -eq 3 ] && awk -v v="$1" -v lo="$2" -v hi="$3" 'BEGIN { exit !(v >= lo && v <= hi) }'
}
# near JSON PARAM TRUE K: TRUE within K half-widths of the 95% interval's
# centre.  For sessions that are not bit-identical from run to run (the
# virtual rig over a pty: a busy machine moves when commands land, retakes
# steps), where a 95% interval misses the truth one run in twenty (issue 22:
# rate 0.002 against [0.0020009, 0.002013] under load).  K = 3 is about 5.9
# standard errors: a miss once in 10^8 runs for a Gaussian estimate.  The
# deterministic sessions (tests/data, `simulate --seed`) keep `inside`.
near() {
    set -- "$3" "$4" $(ci "$1" "$2")
    [ $# -eq 4 ] && awk -v v="$1" -v k="$2" -v lo="$3" -v hi="$4" \
        'BEGIN { m = (lo + hi) / 2; h = (hi - lo) / 2; d = v - m; if (d < 0) d = -d; exit !(h >= 0 && d <= k * h) }'
}
lt() { awk -v a="$1" -v b="$2" 'BEGIN { exit !(a != "" && a + 0 < b + 0) }'; }
diag() { # FILE -> JSON of its diagnosis
    sid=$(import "$1")
    [ -n "$sid" ] && "$M" --db "$DB" diagnose "$sid" --json
}

# --- tests/data (an independent simulator) -------------------------------
j=$(diag "$D/nominal.csv.gz"); echo "# nominal: $j"
check "nominal.csv.gz (independent simulator): verdict none" '[ "$(verdict "$j")" = none ]'
j=$(diag "$D/eddy_lag.csv.gz"); echo "# eddy_lag: $j"
check "eddy_lag.csv.gz (independent simulator): eddy_lag named, alone" '[ "$(named "$j")" = eddy_lag ]'
check "eddy_lag.csv.gz (independent simulator): tau_e = 0.0015 inside its 95% interval ($(ci "$j" tau_e))" 'inside "$j" tau_e 0.0015'
check "eddy_lag.csv.gz (independent simulator): gap from $(num "$j" gap_before) to $(num "$j" gap_after)" \
    'lt 100 "$(num "$j" gap_before)" && lt "$(num "$j" gap_after)" 1.6'
# the steps' predictions on any number of threads: the same answer
sid=$(import "$D/eddy_lag.csv.gz")
j1=$(MOUNTLAB_THREADS=1 "$M" --db "$DB" diagnose "$sid" --json)
j3=$(MOUNTLAB_THREADS=3 "$M" --db "$DB" diagnose "$sid" --json)
check "MOUNTLAB_THREADS=1 and 3: the same report, byte for byte" '[ -n "$j1" ] && [ "$j1" = "$j3" ]'
for v in 0 65 2x; do # (not $bad: that is the script's verdict)
    out=$(MOUNTLAB_THREADS=$v "$M" --db "$DB" diagnose "$sid" --json 2>&1); rc=$?
    check "MOUNTLAB_THREADS=$v refused with exit 2, naming it ($out)" \
        '[ $rc -eq 2 ] && echo "$out" | grep -q "MOUNTLAB_THREADS=$v: expected a whole number"'
done
j=$(diag "$D/turbulent_track.csv.gz"); echo "# turbulent_track: $j"
check "turbulent_track.csv.gz (independent simulator): turbulent_track named, alone" '[ "$(named "$j")" = turbulent_track ]'
check "turbulent_track.csv.gz (independent simulator): R_q = 1e-12 inside its 95% interval ($(ci "$j" R_q))" 'inside "$j" R_q 1e-12'
check "turbulent_track.csv.gz (independent simulator): gap from $(num "$j" gap_before) to $(num "$j" gap_after)" \
    'lt 100 "$(num "$j" gap_before)" && lt "$(num "$j" gap_after)" 1.6'

# --- synthetic sessions through simulate -> import -> diagnose --------------
"$M" simulate --csv "$T/none.csv" --seed 31
j=$(diag "$T/none.csv")
check "nothing hidden (seed 31): verdict none, gap $(num "$j" gap_before)" '[ "$(verdict "$j")" = none ]'
"$M" simulate --csv "$T/none2.csv" --seed 32
j=$(diag "$T/none2.csv")
check "nothing hidden (seed 32): verdict none, gap $(num "$j" gap_before)" '[ "$(verdict "$j")" = none ]'

seed=40
for spec in square_law:kappa=2.6 core_saturation:i_sat=0.45 magnetic_stiffness:k_mag=0.8 \
    eddy_lag:tau_e=0.0006 bottom_out:x_gap=0.22 turbulent_track:R_q=5e-13 \
    rubber_viscoelastic:k_m=15,tau_m=0.004 fixture_compliance:k_f=4000 sensor_delay:tau_d=0.0007 \
    coulomb_friction:F_c=0.025 stiffness_drift:rate=-0.0012 interference:amp=0.05,f_i=60.5,phase=2; do
    seed=$((seed + 1))
    name=${spec%%:*}
    want "$name" "square_law eddy_lag coulomb_friction interference" || continue
    "$M" simulate --csv "$T/$name.csv" --effect "$spec" --seed $seed
    j=$(diag "$T/$name.csv"); echo "# $spec: $j"
    check "$spec hidden: $name named, alone (got '$(named "$j")')" '[ "$(named "$j")" = "$name" ]'
    for pv in $(echo "${spec#*:}" | tr ',' ' '); do
        p=${pv%%=*}; v=${pv#*=}
        check "$spec hidden: $p = $v inside its 95% interval ($(ci "$j" "$p"))" 'inside "$j" "$p" "$v"'
    done
    if [ "$name" = interference ]; then # in the samples: the phasors see it only near a harmonic
        check "$spec hidden: the line found in the residuals, gap from $(num "$j" gap_with_line) to $(num "$j" gap_after)" \
            'echo "$j" | grep -q "\"named\": true" && lt "$(num "$j" gap_after)" 1.6'
    else
        check "$spec hidden: gap from $(num "$j" gap_before) to $(num "$j" gap_after)" \
            'lt 3 "$(num "$j" gap_before)" && lt "$(num "$j" gap_after)" 1.6'
    fi
done

# --- a line anywhere in the band (issue 22) --------------------------------------
# From 1 Hz to half the sample rate: below the lowest drive (5 Hz), on a
# harmonic of some steps (10 = 2 x 5, 25 = 5 x 5, 30.08 ~ 5 x 6.015, 45.95 a
# drive and 3 x 15.16), between them, near Nyquist; weak and strong.  It used
# to be `unexplained` on the harmonics (the line shared with them badly, the
# steps then disagreed with it) and unseen outside 2 Hz .. Nyquist - 2 Hz.
# Deterministic (simulate --seed): named, amp and f_i within 3 half-widths of
# their 95% intervals (a stated bound over 16 draws), the gap to the noise.
for line in 1.2:0.3:0.5 3.3:0.05:-2 10:3:2 25:0.5:1 30.08:3:0 45.95:1:-1 333:0.2:2.5 499.5:0.5:0.3; do
    f=${line%%:*}; rest=${line#*:}; amp=${rest%%:*}; ph=${rest#*:}
    for s in 81 82; do
        want "line:$f:$s" "line:25:81 line:499.5:81" || continue
        spec="interference:amp=$amp,f_i=$f,phase=$ph"
        "$M" simulate --csv "$T/line.csv" --effect "$spec" --seed $s
        j=$(diag "$T/line.csv"); echo "# $spec seed $s: $(echo "$j" | grep -o '"interference": {[^}]*}')"
        check "a line at $f Hz, $amp N (seed $s): interference named alone ('$(named "$j")'), gap to $(num "$j" gap_after)" \
            '[ "$(named "$j")" = interference ] && lt "$(num "$j" gap_after)" 1.6'
        check "... amp $amp and f_i $f within 3 half-widths of their 95% intervals ($(ci "$j" amp); $(ci "$j" f_i))" \
            'near "$j" amp "$amp" 3 && near "$j" f_i "$f" 3'
    done
done
# beside other effects: both named
"$M" simulate --csv "$T/line2.csv" --effect interference:amp=0.5,f_i=2.2,phase=-1 --effect coulomb_friction:F_c=0.03 --seed 83
j=$(diag "$T/line2.csv"); echo "# line 2.2 Hz + coulomb_friction: $j"
check "a line at 2.2 Hz beside coulomb_friction: both named ('$(named "$j")')" \
    '[ "$(named "$j")" = "interference coulomb_friction" ] && near "$j" f_i 2.2 3'
"$M" simulate --csv "$T/line3.csv" --effect interference:amp=0.3,f_i=26.1,phase=0.4 --effect eddy_lag:tau_e=0.0008 --seed 84
j=$(diag "$T/line3.csv"); echo "# line 26.1 Hz + eddy_lag: $j"
check "a line at 26.1 Hz (near the 5 Hz steps' 5th harmonic) beside eddy_lag: both named ('$(named "$j")')" \
    '[ "$(named "$j")" = "interference eddy_lag" ] && near "$j" f_i 26.1 3 && near "$j" tau_e 0.0008 3'

# --- plain misfits: refit naming the parameter, never an effect --------------
for pv in "K_r = 200" "G_s = 5.2" "k_s = 7.3"; do
    p=${pv%% *}; v=${pv##* }
    seed=$((seed + 1))
    want "misfit:$p" "misfit:K_r" || continue
    echo "$pv" > "$T/mis.txt"
    "$M" simulate --csv "$T/mis_$p.csv" --params "$T/mis.txt" --seed $seed
    j=$(diag "$T/mis_$p.csv"); echo "# $pv: $j"
    refit=$(echo "$j" | sed -n 's/.*"refit": {\([^}]*\)}.*/\1/p')
    got=$(num "$refit" "$p")
    check "$pv (nothing else): verdict refit, no effect named" '[ "$(verdict "$j")" = refit ] && [ -z "$(named "$j")" ]'
    check "$pv: the refit names $p = $got (within 3%)" \
        'lt "$(awk -v v=$v "BEGIN{print v*0.97}")" "$got" && lt "$got" "$(awk -v v=$v "BEGIN{print v*1.03}")"'
done

if want misfit:C1 ""; then
    echo "C1 = 2.9e5" > "$T/c1.txt"
    "$M" simulate --csv "$T/c1.csv" --params "$T/c1.txt" --seed 60
    j=$(diag "$T/c1.csv"); echo "# C1 off: $j"
    check "C1 off by 21%: verdict refit" '[ "$(verdict "$j")" = refit ]'
    refit=$(echo "$j" | sed -n 's/.*"refit": {\([^}]*\)}.*/\1/p')
    c1=$(num "$refit" C1)
    check "C1 off by 21%: the refit names C1 = $c1 (truth 2.9e5, within 2%)" 'lt 2.842e5 "$c1" && lt "$c1" 2.958e5'
fi

"$M" simulate --csv "$T/two.csv" --effect sensor_delay:tau_d=0.0003 --effect core_saturation:i_sat=0.5 --seed 61
j=$(diag "$T/two.csv"); echo "# two: $j"
check "sensor_delay and core_saturation hidden together: both named ('$(named "$j")')" \
    '[ "$(named "$j")" = "core_saturation sensor_delay" ]'
check "both true values inside their intervals" 'inside "$j" tau_d 0.0003 && inside "$j" i_sat 0.5'

"$M" simulate --csv "$T/stiff.csv" --plan stiffness --effect square_law:kappa=5 --seed 62
j=$(diag "$T/stiff.csv"); echo "# stiffness only: $j"
check "square_law hidden but only stiffness runs: not named (verdict $(verdict "$j"))" \
    '[ "$(verdict "$j")" != effect ] && [ -z "$(named "$j")" ]'

# --- outside the catalogue: unexplained, --adopt refused ----------------------
TD="$(dirname "$M")/tests/test_diagnose"
[ -x "$TD" ] || TD="$(dirname "$M")/build/tests/test_diagnose"
if "$TD" --write-outside "$T/outside.csv" 5; then
    sid=$(import "$T/outside.csv")
    # one diagnosis: --adopt --json prints the report, then refuses (the model in force stays)
    j=$("$M" --db "$DB" diagnose "$sid" --json --adopt 2>"$T/adopt.err"); rc=$?
    echo "# outside the catalogue: $j"
    check "quadratic plunger damping (not in the catalogue): verdict unexplained, nothing named" \
        '[ "$(verdict "$j")" = unexplained ] && [ -z "$(named "$j")" ] && echo "$j" | grep -q "\"refit\": {}"'
    check "unexplained: the best gap reached and by what, the residual described" \
        'echo "$j" | grep -q "\"best\": {\"effects\"" && echo "$j" | grep -q "harmonic" && echo "$j" | grep -q "What remains"'
    check "diagnose --adopt of an unexplained verdict exits 2 and says why ($(cat "$T/adopt.err"))" \
        '[ $rc -eq 2 ] && grep -q "refused.*unexplained" "$T/adopt.err" && ! grep -q "adopted as model version" "$T/adopt.err"'
else
    nok "test_diagnose --write-outside wrote the out-of-catalogue session"
fi

# --- too noisy to show a small effect: none, with the detection limits --------
"$M" simulate --csv "$T/noisy.csv" --noise 30 --effect eddy_lag:tau_e=0.00001 --seed 70
j=$(diag "$T/noisy.csv"); echo "# noisy: $j"
lim=$(echo "$j" | sed -n 's/.*"eddy_lag": {"tau_e": \([-0-9.e+]*\)}.*/\1/p')
check "thirty times the noise, eddy_lag 1e-5 s hidden: verdict none" '[ "$(verdict "$j")" = none ]'
check "none says the smallest eddy_lag this session could show ($lim s, above the hidden 1e-5)" 'lt 0.00001 "$lim"'
check "none gives the gap's expected scatter" 'echo "$j" | grep -q "\"gap_expected\": {\"mean\": 1, \"sd\": "'

# --- the virtual rig: effects hidden in `rig --effect`, a script over its pty ----
cat > "$T/rig.txt" <<'SCRIPT'
set bias 1
set settle 0.2
set dwell 0.4 6 cycles
sweep stiffness 5 80 8 amps 0.05,0.5
sweep actuator 5 80 8 biases 0.5,1.5 oscs 0.2,0.4
SCRIPT
rigrun() { # NAME SEED EFFECT... : record the script on a rig with the effects hidden, into $T/NAME.db
    name=$1 rs=$2; shift 2
    args=""
    for x in "$@"; do args="$args --effect $x"; done
    "$M" rig --seed "$rs" $args >"$T/$name.rig" 2>&1 &
    rp=$!
    port=""
    for _ in $(seq 1 50); do
        [ "$(head -n 1 "$T/$name.rig" | wc -l)" -eq 1 ] && port=$(sed -n '1s/^port //p' "$T/$name.rig")
        [ -n "$port" ] && break
        sleep 0.1
    done
    "$M" --db "$T/$name.db" --port "$port" run "$T/rig.txt" >/dev/null 2>"$T/$name.err"
    echo $? >"$T/$name.rc"
    kill "$rp" 2>/dev/null; wait "$rp" 2>/dev/null
}
# one at a time: two rigs and two runs at once on a loaded machine can miss
# the rig's 0.3 s host watchdog
rigrun rigA 3 coulomb_friction:F_c=0.02
rigrun rigB 4 stiffness_drift:rate=0.002 interference:amp=0.05,f_i=55,phase=0.7
check "rig session with coulomb_friction recorded (exit $(cat "$T/rigA.rc"); $(tail -1 "$T/rigA.err"))" '[ "$(cat "$T/rigA.rc")" = 0 ]'
j=$("$M" --db "$T/rigA.db" diagnose 1 --json); echo "# rig coulomb_friction: $j"
check "virtual rig, coulomb_friction hidden: named alone ('$(named "$j")')" '[ "$(named "$j")" = coulomb_friction ]'
check "virtual rig: F_c = 0.02 within 3 half-widths of its 95% interval ($(ci "$j" F_c))" 'near "$j" F_c 0.02 3'
check "rig session with stiffness_drift and interference recorded (exit $(cat "$T/rigB.rc"); $(tail -1 "$T/rigB.err"))" '[ "$(cat "$T/rigB.rc")" = 0 ]'
j=$("$M" --db "$T/rigB.db" diagnose 1 --json); echo "# rig drift + interference: $j"
check "virtual rig, stiffness_drift and interference hidden: both named ('$(named "$j")')" \
    '[ "$(named "$j")" = "interference stiffness_drift" ]'
check "virtual rig: rate 0.002 and f_i 55 within 3 half-widths of their 95% intervals ($(ci "$j" rate); $(ci "$j" f_i))" \
    'near "$j" rate 0.002 3 && near "$j" f_i 55 3'
check "virtual rig: the line's gap shrinks once it is taken out" \
    'lt "$(num "$j" gap_after)" "$(num "$j" gap_with_line)"'

# --- adopt, then the adopted model explains the data -------------------------
sid=$(import "$T/eddy_lag.csv")
out=$("$M" --db "$DB" diagnose "$sid" --adopt); rc=$?
check "diagnose --adopt (text report) exits 0 and says what it adopted" \
    '[ $rc -eq 0 ] && echo "$out" | grep -q "adopted as model version"'
check "the text report shows before and after side by side" 'echo "$out" | grep -q "before.*after"'
j=$("$M" --db "$DB" diagnose "$sid" --json)
check "against the adopted model the same session is explained: verdict none" '[ "$(verdict "$j")" = none ]'

# --- refusals ---------------------------------------------------------------
"$M" --db "$DB" diagnose 999 --json > /dev/null 2>&1; rc=$?
check "an unknown session is refused with exit 2" '[ $rc -eq 2 ]'
"$M" --db "$DB" diagnose > /dev/null 2>&1; rc=$?
check "no session number: exit 2" '[ $rc -eq 2 ]'
"$M" simulate --csv "$T/x.csv" --effect eddy_lag:tau_e=5 > /dev/null 2>&1; rc=$?
check "simulate refuses a value outside the effect's range with exit 2" '[ $rc -eq 2 ] && [ ! -s "$T/x.csv" ]'
"$M" simulate --csv "$T/x.csv" --plan tuning > /dev/null 2>&1; rc=$?
check "simulate refuses an unknown plan with exit 2" '[ $rc -eq 2 ]'
[ -n "$skipped" ] && ok "# SKIP under the sanitizers (the default build checks them):$skipped"
exit $bad
