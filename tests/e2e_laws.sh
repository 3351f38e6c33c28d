#!/bin/sh
# e2e_laws.sh - the thesis's current laws in the loop (issue 24, stage 2):
# each of the four reductions of its Figure 4-12 (30, 50, 80, 100%: zeta_Tr
# 0.7, 0.5, 0.2, 0), designed by eq. 4.32's designer over 10-40 Hz for a 10 N
# engine force, run by the virtual rig on the sensed F_e, achieves the
# reduction the model predicts for that law.
#
# Tolerances, stated:
#   - the designer's fit: the model's reduction for the fitted H within 0.03
#     of the target (it reports 1.3, 1.1, 0.12 and 1.1% here);
#   - the measurement: |zeta_measured| within 4 sqrt(2) standard errors of
#     the model's |zeta| for the law as the rig runs it (Tustin at 10 kHz,
#     held) at every step: P ~ 3e-4 per step on pure noise, 8 steps;
#   - seeded synthetic sessions (16 steps each, deterministic): the same at
#     every step.
# Where the interlocks do not allow a design (the 100% law at 40 N needs
# 1.9 A of oscillation on a 1 A bias), the designer says so, the checker
# refuses the sweep naming the frequency, and the rig clamps whatever is
# asked of it (tests/test_rig.c, test_transmissibility_law_clamped).
M=${MOUNTLAB_BIN:-./mountlab}
n=0; bad=0
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "$2" ] && printf '%s\n' "$2" | sed 's/^/#   /'; }

design() { "$M" model transmissibility --freq 20 --design "$1":10:40 --amp "$2" 2>&1; }

# ---- the four designs ----------------------------------------------------
: >"$tmp/laws.txt"
for z in 0.7 0.5 0.2 0; do
    out=$(design $z 10)
    h=$(echo "$out" | sed -n 's/^mountlab model: designed H(s) = //p')
    err=$(echo "$out" | sed -n 's/.*achieves zeta_Tr [0-9.]* within \([0-9.e+-]*\)%.*/\1/p')
    if [ -n "$h" ] && ! echo "$out" | grep -q warning && awk -v e="$err" 'BEGIN { exit !(e + 0 < 3) }'; then
        ok "zeta_Tr $z designed over 10-40 Hz at 10 N: within $err% in the model, inside the interlocks"
    else
        nok "zeta_Tr $z designed over 10-40 Hz at 10 N" "$out"
    fi
    echo "$z $h" >>"$tmp/laws.txt"
done

# ---- run in the loop on the virtual rig ---------------------------------
{
    echo "set bias 1"
    echo "set settle 6"
    echo "set dwell 0.5 6cycles"
    while read -r z h; do
        echo "set controller \"$h\""
        echo "sweep transmissibility at 15,30 forces 10"
    done <"$tmp/laws.txt"
} >"$tmp/run.txt"
"$M" --db "$tmp/s.db" --port sim run "$tmp/run.txt" --json >"$tmp/run.json" 2>"$tmp/run.err"
rc=$?
check=$(python3 - "$tmp/run.json" "$tmp/laws.txt" <<'EOF'
import json, math, sys
runs = json.load(open(sys.argv[1]))["runs"]
targets = [float(l.split()[0]) for l in open(sys.argv[2])]
bad = []
for run, z in zip(runs, targets):
    for s in run["steps"]:
        d = abs(s["zeta_mag"] - s["zeta_model_mag"])
        lim = 4 * math.sqrt(2) * s["zeta_se"]
        print("# zeta_Tr %.1f at %g Hz: measured %.4f +- %.4f, model %.4f (target %.1f)"
              % (z, s["freq_hz"], s["zeta_mag"], s["zeta_se"], s["zeta_model_mag"], z))
        if not (d <= lim and abs(s["zeta_model_mag"] - z) <= 0.03):
            bad.append("%g at %g Hz: %g vs %g" % (z, s["freq_hz"], s["zeta_mag"], s["zeta_model_mag"]))
print("runs %d steps %d bad %s" % (len(runs), sum(len(r["steps"]) for r in runs), "; ".join(bad) or "none"))
EOF
)
echo "$check" | grep '^#'
if [ $rc -eq 0 ] && echo "$check" | grep -q '^runs 4 steps 8 bad none$'; then
    ok "each reduction run in the loop achieves the model's predicted zeta_Tr to the noise (8 steps)"
else
    nok "each reduction run in the loop achieves the model's predicted zeta_Tr" "rc=$rc $check $(tail -3 "$tmp/run.err")"
fi
zs=$(sqlite3 "$tmp/s.db" "SELECT count(*) FROM results WHERE zeta_re IS NOT NULL AND zeta_model_re IS NOT NULL" 2>&1)
if [ "$zs" = 8 ]; then
    ok "the measured reduction is stored beside the model's for every step"
else
    nok "the measured reduction is stored beside the model's for every step" "$zs"
fi

# ---- deterministic: seeded synthetic sessions, 16 steps each -------------
while read -r z h; do
    "$M" simulate --plan transmissibility --controller "$h" --band 10:40 --seed 7 --csv "$tmp/z.csv" >/dev/null 2>&1
    rm -f "$tmp/z.db"
    "$M" --db "$tmp/z.db" import "$tmp/z.csv" >/dev/null 2>&1
    "$M" --db "$tmp/z.db" export 1 --results "$tmp/z.res" >/dev/null 2>&1
    worst=$(awk -F, -v z="$z" 'NR == 1 { for (i = 1; i <= NF; i++) c[$i] = i; next }
        $c["run"] == 2 { se = $c["se"] * $c["zeta_mag"] / $c["mag"]
                         d = $c["zeta_mag"] - $c["zeta_model_mag"]; d = d < 0 ? -d : d
                         t = $c["zeta_model_mag"] - z; t = t < 0 ? -t : t
                         if (d / (1.4142 * se) > m) m = d / (1.4142 * se); if (t > tm) tm = t; k++ }
        END { printf "%d %.2f %.4f", k, m, tm }' "$tmp/z.res")
    set -- $worst
    if [ "$1" = 16 ] && awk -v m="$2" -v t="$3" 'BEGIN { exit !(m < 4 && t <= 0.03) }'; then
        ok "simulated, zeta_Tr $z: 16 steps within 4 se of the model's (worst $2), the model within $3 of the target"
    else
        nok "simulated, zeta_Tr $z: every step within 4 se of the model's, the model within 0.03 of the target" "$worst"
    fi
done <"$tmp/laws.txt"

# ---- where the interlocks do not allow it -------------------------------
out=$(design 0 40)
h40=$(echo "$out" | sed -n 's/^mountlab model: designed H(s) = //p')
printf 'set bias 1\nset controller "%s"\nsweep transmissibility at 10,20 forces 40\n' "$h40" >"$tmp/big.txt"
chk=$("$M" run "$tmp/big.txt" --check 2>&1)
rc=$?
if echo "$out" | grep -q 'warning: the current law needs .* A of oscillation at .* Hz, not below the 1 A bias' &&
    [ $rc -eq 2 ] && echo "$chk" | grep -q 'big.txt:3: at 10 Hz, bias 1 A, force 40 N: oscillating current .* A is not below the bias 1 A'; then
    ok "the 100% law at 40 N: the designer warns beforehand and the checker refuses, naming where"
else
    nok "the 100% law at 40 N: the designer warns and the checker refuses" "$out $chk"
fi

echo "# e2e_laws: $n checks"
exit $bad
