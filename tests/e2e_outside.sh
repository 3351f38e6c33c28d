#!/bin/sh
# e2e_outside.sh - the independent simulator's sessions (tests/data/README.md)
# through the real binary, `import` then `diagnose --json`, issue 21:
#  - the three mechanisms outside the catalogue (a hardening rubber, a Dahl
#    element beside the rubber, free play in the clamp): the catalogue alone
#    says `unexplained`; with the right effect file, written from the data
#    README's line alone (examples/effects/), the verdict names it, its
#    parameters within 10% of the truth, and the gap falls to the noise
#    (<= 1.3); with a wrong file (another session's mechanism) that file is
#    not named;
#  - dry friction at 0.05, 0.2 and 0.4 N (the plunger sticks and slips) and
#    with a sensor delay: coulomb_friction (and sensor_delay) named from the
#    catalogue, F_c within 10%, gap <= 1.3: the time-domain predictor at
#    work where harmonic balance cannot describe the motion.
# The data are files, so every check is deterministic.  Each diagnosis
# takes seconds to a minute (the time-domain predictor); under the
# sanitizers (build-asan, 3-10 times slower) only the fast half runs: that
# build checks memory, and the default build checks the numbers.
# outside_free_play's stiff link makes every time-domain step slow (RK4
# needs 14 to 54 substeps an interval in contact): its diagnoses take five
# to ten minutes each on two threads, in the default build only, and the
# wrong file on it (the written candidate and dry friction both in the time
# domain on the stiff data) runs only with MOUNTLAB_LONG=1 (`make
# test-long`): it took 43 minutes of one core (verdict unexplained,
# cubic_rubber's gap 33.5 behind dry friction's 31.2), which CI's 90
# minutes do not hold; an implicit treatment of the stiff link is what
# would make it affordable.
set -u
M=${MOUNTLAB_BIN:-./mountlab}
D=${MOUNTLAB_TESTDATA:-$(cd "$(dirname "$0")" && pwd)/data}
X=$(cd "$(dirname "$0")/.." && pwd)/examples/effects
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
DB="$T/s.db"
n=0; bad=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ $# -gt 1 ] && printf '%s\n' "$2" | head -c 1500 | sed 's/^/#   /'; }
case "$M" in *asan*) full=0 ;; *) full=1 ;; esac

import() { "$M" --db "$DB" import "$D/$1.csv.gz" --json | sed -n 's/.*"session": \([0-9]*\).*/\1/p'; }

# expect JSON SPEC: a Python check of the diagnosis (j), printing what failed
expect() {
    printf '%s' "$1" | python3 -c '
import json, sys
spec = sys.argv[1]
try:
    j = json.loads(sys.stdin.read())
except Exception as e:
    print("not JSON:", e); sys.exit(1)
named = {e["name"]: e["params"] for e in j.get("effects", [])}
def near(name, p, truth, tol=0.10):
    v = named.get(name, {}).get(p)
    return v is not None and abs(v - truth) <= tol * abs(truth)
ok = eval(spec)
if not ok:
    print("verdict", j.get("verdict"), "named", named, "gap", j.get("gap_before"), "->", j.get("gap_after"))
sys.exit(0 if ok else 1)
' "$2"
}

run() { # NAME SESSION SPEC [diagnose args...]
    name=$1 sid=$2 spec=$3
    shift 3
    out=$("$M" --db "$DB" diagnose "$sid" --json "$@" 2>&1)
    why=$(expect "$out" "$spec") && ok "$name" || nok "$name" "$why"
}

# --- mechanisms outside the catalogue ------------------------------------------
s=$(import outside_cubic_rubber)
run "outside_cubic_rubber, the catalogue alone: unexplained" "$s" 'j["verdict"] == "unexplained" and not named'
run "outside_cubic_rubber with cubic_rubber.eff: named, k3 within 10% of 6 N/mm^3, gap <= 1.3" "$s" \
    'j["verdict"] == "effect" and list(named) == ["cubic_rubber"] and near("cubic_rubber", "k3", 6) and j["gap_after"] <= 1.3' \
    --effect "$X/cubic_rubber.eff"
run "outside_cubic_rubber with dahl_rubber.eff (another session's mechanism): not named" "$s" \
    '"dahl_rubber" not in named' --effect "$X/dahl_rubber.eff"

s=$(import outside_dahl_rubber)
run "outside_dahl_rubber, the catalogue alone: unexplained" "$s" 'j["verdict"] == "unexplained" and not named'
run "outside_dahl_rubber with dahl_rubber.eff: named, k_h and F_h within 10% of 30 N/mm and 0.3 N, gap <= 1.3" "$s" \
    'j["verdict"] == "effect" and list(named) == ["dahl_rubber"] and near("dahl_rubber", "k_h", 30) and near("dahl_rubber", "F_h", 0.3) and j["gap_after"] <= 1.3' \
    --effect "$X/dahl_rubber.eff"
run "outside_dahl_rubber with cubic_rubber.eff: not named" "$s" '"cubic_rubber" not in named' --effect "$X/cubic_rubber.eff"

if [ $full -eq 1 ]; then # free play's stiff link makes every time-domain step slow: not under the sanitizers
    s=$(import outside_free_play)
    run "outside_free_play, the catalogue alone: unexplained" "$s" 'j["verdict"] == "unexplained" and not named'
    run "outside_free_play with free_play.eff: named, delta and k_c within 10% of 0.004 mm and 5e4 N/mm, gap <= 1.3" "$s" \
        'j["verdict"] == "effect" and list(named) == ["free_play"] and near("free_play", "delta", 0.004) and near("free_play", "k_c", 5e4) and j["gap_after"] <= 1.3' \
        --effect "$X/free_play.eff"
    # the wrong file on it: the written candidate and dry friction both in
    # the time domain on the stiff data, 43 minutes of one core, which
    # CI's 90 minutes do not hold: `make test-long` runs it
    if [ "${MOUNTLAB_LONG:-0}" = 1 ]; then
        run "outside_free_play with cubic_rubber.eff (another session's mechanism): not named" "$s" \
            '"cubic_rubber" not in named' --effect "$X/cubic_rubber.eff"
    else
        ok "# SKIP outside_free_play with cubic_rubber.eff: make test-long checks it"
    fi
fi

# --- dry friction of a real guide: stick-slip, predicted in the time domain -------
s=$(import friction_0.05)
run "friction_0.05: coulomb_friction named, F_c within 10% of 0.05 N, gap <= 1.3" "$s" \
    'j["verdict"] == "effect" and "coulomb_friction" in named and near("coulomb_friction", "F_c", 0.05) and j["gap_after"] <= 1.3'
if [ $full -eq 1 ]; then
    s=$(import friction_0.2)
    run "friction_0.2: coulomb_friction named, F_c within 10% of 0.2 N, gap <= 1.3" "$s" \
        'j["verdict"] == "effect" and "coulomb_friction" in named and near("coulomb_friction", "F_c", 0.2) and j["gap_after"] <= 1.3'
    s=$(import friction_0.4)
    run "friction_0.4: coulomb_friction named, F_c within 10% of 0.4 N, gap <= 1.3" "$s" \
        'j["verdict"] == "effect" and "coulomb_friction" in named and near("coulomb_friction", "F_c", 0.4) and j["gap_after"] <= 1.3'
    s=$(import friction_delay)
    run "friction_delay: coulomb_friction and sensor_delay named, F_c within 10% of 0.15 N, tau_d within 10% of 1e-4 s, gap <= 1.3" "$s" \
        'j["verdict"] == "effect" and near("coulomb_friction", "F_c", 0.15) and near("sensor_delay", "tau_d", 1e-4) and j["gap_after"] <= 1.3'
else
    ok "# SKIP outside_free_play, friction_0.2, friction_0.4, friction_delay under the sanitizers (the default build checks them)"
fi
[ $bad -eq 0 ]
