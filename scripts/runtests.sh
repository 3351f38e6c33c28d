#!/bin/sh
# runtests.sh BUILD TEST_BIN... - run every cmocka program, then every
# tests/e2e_*.sh script (each line with its seconds), and print one closing
# line "N passed, N failed".
#
# The slowest tests, pure computation on files (no pty, rig, store clock or
# terminal), run in a second lane beside everything else instead of in
# line: the other e2e scripts spend most of their time waiting on the rig's
# clock, and the suite must pass on a busy machine anyway.  The lane runs
# its tests one after another at a lower priority (nice 10), so that the
# scripts' rigs, emulated firmware and consoles, which keep real time, go
# first; not the lowest, which starves it behind any other work on a busy
# machine.  Its results are counted at the end.
# $BESIDE, when set, names the lane's tests instead.
build=$1; shift
BESIDE=${BESIDE:-test_diagnose test_nextexp e2e_outside}
export MOUNTLAB_BIN="$(pwd)/$build/mountlab"
[ -x "$MOUNTLAB_BIN" ] || MOUNTLAB_BIN="$(pwd)/mountlab"
export MOUNTLAB_TESTDATA="$(cd "$(dirname "$0")/.." && pwd)/tests/data"
res=$(mktemp -d) || exit 1
trap 'rm -rf "$res"' EXIT

# run1 NAME KIND CMD...: run one test (KIND cmocka or tap), print its line
# (and the tail of its output on failure), and leave "pass fail" in
# $res/NAME.
run1() {
    name=$1 kind=$2; shift 2
    out=$res/$name.out
    t0=$(date +%s)
    if [ "$kind" = cmocka ]; then okpat='^\[       OK \]' badpat='^\[  FAILED  \]'; else okpat='^ok ' badpat='^not ok '; fi
    if "$@" >"$out" 2>&1; then
        n=$(grep -c "$okpat" "$out"); [ "$kind" = cmocka ] || [ "$n" -gt 0 ] || n=1
        echo "$n 0" >"$res/$name"
        echo "ok   $name ($n, $(($(date +%s) - t0)) s$besides)"
    else
        n=$(grep -c "$badpat" "$out"); [ "$n" -gt 0 ] || n=1
        echo "$(grep -c "$okpat" "$out") $n" >"$res/$name"
        echo "FAIL $name$besides"; sed 's/^/    /' "$out" | tail -40
    fi
}
beside() { case " $BESIDE " in *" $1 "*) true ;; *) false ;; esac; }
kind_of() { case "$1" in *.sh) echo tap ;; *) echo cmocka ;; esac; }
cmd_of() { case "$1" in *.sh) echo sh ;; *) echo ;; esac; }

all=""
for t in "$@" tests/e2e_*.sh; do [ -f "$t" ] && all="$all $t"; done

# the second lane, in the background; its lines are printed at the end
lane=$res/lane.txt
(
    besides=", beside the others"
    for t in $all; do
        name=$(basename "$t" .sh)
        beside "$name" || continue
        run1 "$name" "$(kind_of "$t")" nice -n 10 $(cmd_of "$t") "$t"
    done
) >"$lane" 2>&1 &
lanepid=$!

besides=""
for t in $all; do
    name=$(basename "$t" .sh)
    beside "$name" && continue
    run1 "$name" "$(kind_of "$t")" $(cmd_of "$t") "$t"
done
wait $lanepid
cat "$lane"

pass=0; fail=0; failed=""
for t in $all; do
    name=$(basename "$t" .sh)
    if [ -f "$res/$name" ]; then
        read -r p f <"$res/$name"
    else
        p=0 f=1 # the lane died before it ran
        echo "FAIL $name (not run)"
    fi
    pass=$((pass + p)); fail=$((fail + f))
    [ "$f" -gt 0 ] && failed="$failed $name"
done
[ -n "$failed" ] && echo "failed:$failed"
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
