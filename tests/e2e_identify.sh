#!/bin/sh
# e2e_identify.sh - `mountlab identify` end to end through the CLI and a real
# store: a stiffness sweep of an off-nominal mount is written as raw CSV here
# (samples from the closed form via `mountlab model`, Gaussian noise from
# awk), imported, identified; the true parameters must lie in the reported
# 95% intervals, A_r must be reported fixed, the result stored as a model
# version; refusals exit 2.
set -u
M=${MOUNTLAB_BIN:-./mountlab}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
n=0; bad=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; }
check() { if eval "$2"; then ok "$1"; else nok "$1"; fi; }

cat > "$T/truth.txt" <<'EOF'
K_r = 200
B_r = 0.25
C1 = 2.8e5
I_i = 3.6e-10
R_i = 2.5e-8
EOF
freqs=$(awk 'BEGIN { for (k = 0; k < 24; k++) printf "%s%.6g", (k ? "," : ""), 5 * 16 ^ (k / 23) }')
"$M" model stiffness --freq "$freqs" --params "$T/truth.txt" --csv > "$T/k.csv"
check "the model command gives the truth's stiffness at 24 frequencies" \
    '[ "$(wc -l < "$T/k.csv")" -eq 25 ]'

# Samples: x = X sin(wt), F = Re K x + Im K x(t + T/4) ... written directly as
# |K| X sin(wt + phase); noise as the data README (0.05 N, 2e-4 mm, 1e-3 A).
awk -F, -v X=0.25 'BEGIN { srand(12345); pi = atan2(0, -1); t = 0; step = 0
        print "# mountlab-raw v1"; print "# sample_rate_hz=1000"
        print "run,test,step,freq_hz,bias_a,osc_a,disp_amp_mm,t_s,current_a,displacement_mm,force_n" }
    function gauss() { return sqrt(-2 * log(1 - rand())) * cos(2 * pi * rand()) }
    NR > 1 { step++; f = $1; mag = $4; ph = $5 * pi / 180; w = 2 * pi * f
        ns = int(6000 / f); if (ns < 400) ns = 400
        for (i = 0; i < ns; i++) {
            t += 0.001
            printf "1,stiffness,%d,%s,1,0,%s,%.6f,%.6f,%.8g,%.8g\n", step, f, X, t,
                1 + 1e-3 * gauss(), X * sin(w * t) + 2e-4 * gauss(),
                mag * X * sin(w * t + ph) + 0.05 * gauss()
        } }' "$T/k.csv" > "$T/sweep.csv"
DB="$T/s.db"
out=$("$M" --db "$DB" import "$T/sweep.csv" --json)
check "import of the generated sweep" 'echo "$out" | grep -q "\"steps\": 24"'

json=$("$M" --db "$DB" identify 1 --json); rc=$?
check "identify exits 0" '[ $rc -eq 0 ]'
echo "# $json"
# ci95 interval [lo, hi] of NAME from the one-line JSON
ci() { echo "$json" | sed -n "s/.*\"ci95\": {[^}]*\"$1\": \[\([^],]*\), \([^]]*\)\].*/\1 \2/p"; }
within() { # NAME TRUE
    set -- "$1" "$2" $(ci "$1")
    [ $# -eq 4 ] && awk -v v="$2" -v lo="$3" -v hi="$4" 'BEGIN { exit !(v >= lo && v <= hi) }'
}
for p in "K_r 200" "B_r 0.25" "C1 2.8e5" "I_i 3.6e-10" "R_i 2.5e-8"; do
    name=${p% *}; val=${p#* }
    check "the 95% interval of $name holds the truth $val ($(ci "$name"))" 'within "$name" "$val"'
done
check "A_r is reported fixed" 'echo "$json" | grep -q "\"fixed\": \[\"A_r\""'
gap=$(echo "$json" | sed -n 's/.*"gap": \([^,]*\),.*/\1/p')
check "the fit explains the data to the noise (gap $gap < 1.5)" \
    'awk -v g="$gap" "BEGIN { exit !(g > 0 && g < 1.5) }"'
check "the result is stored as a model version" 'echo "$json" | grep -q "\"model\": [1-9]"'

json2=$("$M" --db "$DB" identify 1 --json --no-store)
check "--no-store stores nothing" 'echo "$json2" | grep -q "\"model\": 0"'

json3=$("$M" --db "$DB" identify 1 --what all --json --no-store)
# six intervals and the "fixed" list open a bracket after a key
check "--what all on a stiffness-only session fits the passive six" \
    'echo "$json3" | grep -q "\"fixed\": \[\"A_r\"\]" && [ "$(echo "$json3" | grep -o "\"[A-Za-z_0-9]*\": \[" | wc -l)" -eq 7 ]'

human=$("$M" --db "$DB" identify 1 --no-store)
check "the human report names the fixed parameter and why" \
    'echo "$human" | grep -q "A_r *fixed: enters a stiffness sweep only"'

err=$("$M" --db "$DB" identify 1 --what solenoid 2>&1); rc=$?
check "solenoid on a stiffness-only session is refused (exit 2)" \
    '[ $rc -eq 2 ] && echo "$err" | grep -q "no actuator or plunger steps"'
"$M" --db "$DB" identify 7 >/dev/null 2>&1; rc=$?
check "an unknown session is refused (exit 2)" '[ $rc -eq 2 ]'
"$M" --db "$DB" identify 1 --what everything >/dev/null 2>&1; rc=$?
check "a bad --what is refused (exit 2)" '[ $rc -eq 2 ]'
"$M" --db "$DB" identify >/dev/null 2>&1; rc=$?
check "a missing SESSION is refused (exit 2)" '[ $rc -eq 2 ]'

exit $bad
