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
# draw beside tests/test_diagnose.c's.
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
    rubber_viscoelastic:k_m=15,tau_m=0.004 fixture_compliance:k_f=4000 sensor_delay:tau_d=0.0007; do
    seed=$((seed + 1))
    name=${spec%%:*}
    "$M" simulate --csv "$T/$name.csv" --effect "$spec" --seed $seed
    j=$(diag "$T/$name.csv"); echo "# $spec: $j"
    check "$spec hidden: $name named, alone (got '$(named "$j")')" '[ "$(named "$j")" = "$name" ]'
    for pv in $(echo "${spec#*:}" | tr ',' ' '); do
        p=${pv%%=*}; v=${pv#*=}
        check "$spec hidden: $p = $v inside its 95% interval ($(ci "$j" "$p"))" 'inside "$j" "$p" "$v"'
    done
    check "$spec hidden: gap from $(num "$j" gap_before) to $(num "$j" gap_after)" \
        'lt 3 "$(num "$j" gap_before)" && lt "$(num "$j" gap_after)" 1.6'
done

echo "C1 = 2.9e5" > "$T/c1.txt"
"$M" simulate --csv "$T/c1.csv" --params "$T/c1.txt" --seed 60
j=$(diag "$T/c1.csv"); echo "# C1 off: $j"
check "C1 off by 21%: verdict refit" '[ "$(verdict "$j")" = refit ]'
refit=$(echo "$j" | sed -n 's/.*"refit": {\([^}]*\)}.*/\1/p')
c1=$(num "$refit" C1)
check "C1 off by 21%: the refit names C1 = $c1 (truth 2.9e5, within 2%)" 'lt 2.842e5 "$c1" && lt "$c1" 2.958e5'

"$M" simulate --csv "$T/two.csv" --effect sensor_delay:tau_d=0.0003 --effect core_saturation:i_sat=0.5 --seed 61
j=$(diag "$T/two.csv"); echo "# two: $j"
check "sensor_delay and core_saturation hidden together: both named ('$(named "$j")')" \
    '[ "$(named "$j")" = "core_saturation sensor_delay" ]'
check "both true values inside their intervals" 'inside "$j" tau_d 0.0003 && inside "$j" i_sat 0.5'

"$M" simulate --csv "$T/stiff.csv" --plan stiffness --effect square_law:kappa=5 --seed 62
j=$(diag "$T/stiff.csv"); echo "# stiffness only: $j"
check "square_law hidden but only stiffness runs: not named (verdict $(verdict "$j"))" \
    '[ "$(verdict "$j")" != effect ] && [ -z "$(named "$j")" ]'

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
exit $bad
