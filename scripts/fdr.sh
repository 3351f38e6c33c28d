#!/bin/sh
# fdr.sh [N [FIRST]] - the diagnosis's false-discovery rate (issue 17), measured.
#
# N sessions (default 40) in which no effect is hidden: half nominal, half
# with one nominal parameter of physics.md off by a random factor (0.75 to
# 1.3: K_r, B_r, C1, C2, I_i, R_i, k_s, b_s, G_s in turn), each simulated
# (`mountlab simulate`, its own noise seed), imported and diagnosed against
# the nominal model.  A false discovery is an `effect` verdict: an effect
# named where there is none.  Prints one line per session and a closing
# tally; docs/diagnose.md reports the figure.  Slow (seconds a session):
# not part of `make test`.
set -u
M=${MOUNTLAB_BIN:-./mountlab}
N=${1:-40}
FIRST=${2:-1} # the first session's number: seeds are 1000 + its number
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
DB="$T/s.db"
names="K_r B_r C1 C2 I_i R_i k_s b_s G_s"
nominal() { # NAME -> physics.md's value
    case $1 in K_r) echo 180;; B_r) echo 0.19;; C1) echo 2.39e5;; C2) echo 2.03e7;; I_i) echo 3.2e-10;;
        R_i) echo 2.9e-8;; k_s) echo 5.9;; b_s) echo 0.03;; G_s) echo 6.4;; esac
}
fd=0; none=0; refit=0; unexpl=0; i=$((FIRST - 1))
while [ $i -lt $((FIRST - 1 + N)) ]; do
    i=$((i + 1))
    seed=$((1000 + i))
    what="nominal"
    : >"$T/p.txt"
    if [ $((i % 2)) -eq 0 ]; then
        k=$(( (i / 2 - 1) % 9 + 1 ))
        p=$(echo $names | cut -d' ' -f$k)
        f=$(awk -v s=$seed 'BEGIN { srand(s); printf "%.3f", 0.75 + 0.55 * rand() }')
        v=$(awk -v a="$(nominal "$p")" -v f="$f" 'BEGIN { printf "%.6g", a * f }')
        echo "$p = $v" >"$T/p.txt"
        what="$p x $f"
    fi
    "$M" simulate --csv "$T/s.csv" --params "$T/p.txt" --seed $seed || exit 1
    sid=$("$M" --db "$DB" import "$T/s.csv" --json | sed -n 's/.*"session": \([0-9]*\).*/\1/p')
    j=$("$M" --db "$DB" diagnose "$sid" --json)
    v=$(echo "$j" | sed -n 's/.*"verdict": "\([a-z]*\)".*/\1/p')
    named=$(echo "$j" | grep -o '"name": "[a-z_]*", "params"' | sed 's/"name": "\([a-z_]*\)".*/\1/' | tr '\n' ' ')
    moved=$(echo "$j" | sed -n 's/.*"refit": {\([^}]*\)}.*/\1/p')
    case $v in
        effect) fd=$((fd + 1));;
        none) none=$((none + 1));;
        refit) refit=$((refit + 1));;
        unexplained) unexpl=$((unexpl + 1));;
    esac
    echo "$i seed $seed $what: $v $named{$moved}"
done
echo "sessions $N: false discoveries $fd (effect named where none hidden), none $none, refit $refit, unexplained $unexpl"
