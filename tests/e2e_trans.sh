#!/bin/sh
# e2e_trans.sh - the transmissibility test end to end (issue 24): an engine
# mass on the mount driven by a force F_e, F_T/F_e measured.
#
#   - the script checker knows the test (forces, the exciter's rating, a
#     current law's current at each frequency) and refuses with exit 2;
#   - a passive sweep on the virtual rig (--port sim, nothing hidden) agrees
#     with the model's eq. 4.30 to the noise: every |resid| below 4 and the
#     gap sqrt(mean resid^2) below 2 (3 steps, 6 terms: a true model passes
#     with P ~ 1 - 5e-4; a settle of 8 s, since the mass's mode rings down
#     with a time constant of about a second);
#   - the session stores F_e as the channel fe_n and the force amplitude as
#     each step's set-point; raw CSV export writes both and imports back;
#     results and UFF exports and the report know the test;
#   - seeded synthetic sessions (mountlab simulate, deterministic): nothing
#     hidden gives the verdict none; a hidden eddy_lag, with the thesis's
#     current law for a 50% reduction in the loop, makes the measured T_r
#     disagree with the nominal model and the diagnosis names eddy_lag.
M=${MOUNTLAB_BIN:-./mountlab}
n=0; bad=0
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "$2" ] && printf '%s\n' "$2" | sed 's/^/#   /'; }
rows() { awk '$1 ~ /^[0-9.]+$/ && NF == 8' "$1"; }

# ---- the checker ---------------------------------------------------------
cat >"$tmp/bad.txt" <<'EOF'
set bias 1
set controller "-0.2"
sweep transmissibility at 12,20 forces 10
sweep transmissibility at 12 amps 0.1
sweep stiffness at 12 forces 3
set force 300
EOF
"$M" run "$tmp/bad.txt" --check >"$tmp/bad.out" 2>&1
rc=$?
if [ $rc -eq 2 ] && grep -q 'bad.txt:3: at 12 Hz, bias 1 A, force 10 N: oscillating current 2 A is not below the bias' "$tmp/bad.out" &&
    grep -q "bad.txt:4: a transmissibility sweep drives the engine force" "$tmp/bad.out" &&
    grep -q "bad.txt:5: 'forces' belongs to a transmissibility sweep" "$tmp/bad.out" &&
    grep -q "bad.txt:6: engine-force amplitude 300 N exceeds the exciter's rating 200 N" "$tmp/bad.out" &&
    printf 'set bias 1\nsweep transmissibility at 12\n' | "$M" run - --check 2>&1 |
    grep -q ":2: a transmissibility sweep needs an engine-force amplitude"; then
    ok "the checker refuses bad transmissibility lines, each named (exit 2)"
else
    nok "the checker refuses bad transmissibility lines, each named (exit 2)" "rc=$rc $(cat "$tmp/bad.out")"
fi

# ---- a passive sweep on the virtual rig ----------------------------------
cat >"$tmp/pass.txt" <<'EOF'
set bias 1
set settle 8
set dwell 0.5 6cycles
sweep transmissibility at 4,12,25 forces 10
EOF
"$M" --db "$tmp/s.db" --port sim run "$tmp/pass.txt" >"$tmp/pass.out" 2>"$tmp/pass.err"
rc=$?
stats=$(rows "$tmp/pass.out" | awk '{ r = $8 < 0 ? -$8 : $8; if (r > m) m = r; s += r * r; k++ }
                                   END { printf "%d %g %g", k, m, k ? sqrt(s / k) : 99 }')
set -- $stats
if [ $rc -eq 0 ] && [ "$1" = 3 ] && awk -v m="$2" -v g="$3" 'BEGIN { exit !(m < 4 && g < 2) }' &&
    grep -q '^# run 1: transmissibility, bias 1 A, force 10 N; |T_r| in 1' "$tmp/pass.out"; then
    ok "a passive transmissibility sweep on the virtual rig agrees with eq. 4.30 to the noise (max |resid| $2, gap $3)"
else
    nok "a passive transmissibility sweep on the virtual rig agrees with eq. 4.30 to the noise" \
        "rc=$rc stats=$stats $(cat "$tmp/pass.out" "$tmp/pass.err" | tail -12)"
fi

ch=$(sqlite3 "$tmp/s.db" "SELECT channels FROM sessions WHERE id = 1" 2>&1)
fa=$(sqlite3 "$tmp/s.db" "SELECT DISTINCT force_amp_n FROM steps" 2>&1)
if [ "$ch" = "accel_ms2,fe_n" ] && [ "$fa" = "10.0" ]; then
    ok "the session stores F_e as the channel fe_n and 10 N as each step's set-point"
else
    nok "the session stores F_e as the channel fe_n and 10 N as each step's set-point" "channels '$ch' force '$fa'"
fi

"$M" --db "$tmp/s.db" export 1 --csv "$tmp/s.csv" >/dev/null 2>&1 &&
    "$M" --db "$tmp/s2.db" import "$tmp/s.csv" >/dev/null 2>&1 &&
    "$M" --db "$tmp/s2.db" export 1 --csv "$tmp/s2.csv" >/dev/null 2>&1
if grep -q '^run,test,step,freq_hz,bias_a,osc_a,disp_amp_mm,t_s,current_a,displacement_mm,force_n,force_amp_n,accel_ms2,fe_n$' "$tmp/s.csv" &&
    grep -q '^1,transmissibility,1,4,1,0,0,' "$tmp/s.csv" && cmp -s "$tmp/s.csv" "$tmp/s2.csv"; then
    ok "raw CSV carries force_amp_n and fe_n; export -> import -> export is byte-identical"
else
    nok "raw CSV carries force_amp_n and fe_n; export -> import -> export is byte-identical" "$(head -3 "$tmp/s.csv")"
fi

"$M" --db "$tmp/s.db" export 1 --results "$tmp/r.csv" >/dev/null 2>&1
"$M" --db "$tmp/s.db" export 1 --uff "$tmp/r.uff" >/dev/null 2>&1
"$M" --db "$tmp/s.db" report 1 -o "$tmp/r.html" >/dev/null 2>&1
zeta=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) c[$i] = i; next }
                { printf "%s %s %s\n", $c["force_n"], $c["zeta_mag"], $c["zeta_model_mag"] }' "$tmp/r.csv" | head -1)
if [ "$(echo "$zeta" | awk '{ print $1 }')" = 10 ] && echo "$zeta" | awk '{ exit !($2 > 0.98 && $2 < 1.02 && $3 > 0.999 && $3 < 1.001) }' &&
    grep -q 'Engine force' "$tmp/r.uff" && grep -q 'transmissibility' "$tmp/r.uff" &&
    grep -q 'engine force 10 N' "$tmp/r.html" && grep -q '|T_r|' "$tmp/r.html"; then
    ok "results (force, zeta_Tr 1 without a law), UFF (engine force reference) and the report know the test"
else
    nok "results, UFF and the report know the test" "zeta '$zeta' $(grep -c 'Engine force' "$tmp/r.uff")"
fi

# ---- the diagnosis from seeded synthetic sessions -----------------------
"$M" simulate --plan transmissibility --seed 3 --csv "$tmp/p.csv" >/dev/null 2>&1 &&
    "$M" --db "$tmp/p.db" import "$tmp/p.csv" >/dev/null 2>&1
out=$("$M" --db "$tmp/p.db" diagnose 1 2>&1)
if echo "$out" | grep -q '^verdict: none'; then
    ok "a passive synthetic transmissibility session, nothing hidden: verdict none"
else
    nok "a passive synthetic transmissibility session, nothing hidden: verdict none" "$(echo "$out" | head -6)"
fi

# the thesis's law for a 50% reduction over 10-40 Hz, designed from the model
H=$("$M" model transmissibility --freq 20 --design 0.5:10:40 --amp 10 2>&1 | sed -n 's/^mountlab model: designed H(s) = //p')
"$M" simulate --plan transmissibility --controller "$H" --band 10:40 --seed 5 --csv "$tmp/n.csv" >/dev/null 2>&1 &&
    "$M" --db "$tmp/n.db" import "$tmp/n.csv" >/dev/null 2>&1
out=$("$M" --db "$tmp/n.db" diagnose 1 2>&1)
if [ -n "$H" ] && echo "$out" | grep -q '^verdict: none'; then
    ok "with the 50% law in the loop, nothing hidden: verdict none"
else
    nok "with the 50% law in the loop, nothing hidden: verdict none" "H '$H' $(echo "$out" | head -6)"
fi
"$M" simulate --plan transmissibility --controller "$H" --band 10:40 --effect eddy_lag:tau_e=0.0015 --seed 5 \
    --csv "$tmp/e.csv" >/dev/null 2>&1 && "$M" --db "$tmp/e.db" import "$tmp/e.csv" >/dev/null 2>&1
out=$("$M" --db "$tmp/e.db" diagnose 1 2>&1)
gap=$(echo "$out" | sed -n 's/^gap \([0-9.]*\) over.*/\1/p')
if awk -v g="$gap" 'BEGIN { exit !(g > 5) }' &&
    echo "$out" | grep -q '^verdict: effect -- gap .* with eddy_lag tau_e=0.001[45]'; then
    ok "a hidden eddy_lag makes T_r disagree (gap $gap) and the diagnosis names it from a transmissibility session"
else
    nok "a hidden eddy_lag makes T_r disagree and the diagnosis names it" "$(echo "$out" | head -8)"
fi

echo "# e2e_trans: $n checks"
exit $bad
