#!/bin/sh
# runtests.sh BUILD TEST_BIN... - run every cmocka program, then every
# tests/e2e_*.sh script (each line with its seconds), and print one closing
# line "N passed, N failed".
build=$1; shift
pass=0; fail=0; failed=""
# The slowest program, pure computation (no pty, rig, store or terminal),
# runs beside everything else instead of before it: the e2e scripts spend
# most of their time waiting on the rig's clock, and the suite must pass on
# a busy machine anyway.  At a lower priority (nice 10), so that the
# scripts' rigs, emulated firmware and consoles, which keep real time, go
# first; not the lowest, which starves it behind any other work on a busy
# machine.  Its result is counted at the end.
BESIDE="test_diagnose"
bg_out=""; bg_rc=""; bg_name=""; bg_t0=0
for t in "$@"; do
    name=$(basename "$t")
    case " $BESIDE " in *" $name "*) ;; *) continue ;; esac
    bg_name=$name; bg_out=$(mktemp); bg_rc=$(mktemp); bg_t0=$(date +%s)
    ( nice -n 10 "$t" >"$bg_out" 2>&1; echo $? >"$bg_rc" ) &
done
export MOUNTLAB_BIN="$(pwd)/$build/mountlab"
[ -x "$MOUNTLAB_BIN" ] || MOUNTLAB_BIN="$(pwd)/mountlab"
export MOUNTLAB_TESTDATA="$(cd "$(dirname "$0")/.." && pwd)/tests/data"
for t in "$@"; do
    name=$(basename "$t")
    [ "$name" = "$bg_name" ] && continue
    out=$(mktemp)
    t0=$(date +%s)
    if "$t" >"$out" 2>&1; then
        n=$(grep -c '^\[       OK \]' "$out"); pass=$((pass + n))
        echo "ok   $name ($n, $(($(date +%s) - t0)) s)"
    else
        n=$(grep -c '^\[  FAILED  \]' "$out"); [ "$n" -gt 0 ] || n=1
        ok=$(grep -c '^\[       OK \]' "$out"); pass=$((pass + ok))
        fail=$((fail + n)); failed="$failed $name"
        echo "FAIL $name"; sed 's/^/    /' "$out" | tail -40
    fi
    rm -f "$out"
done
for s in tests/e2e_*.sh; do
    [ -f "$s" ] || continue
    name=$(basename "$s" .sh)
    out=$(mktemp)
    t0=$(date +%s)
    if sh "$s" >"$out" 2>&1; then
        n=$(grep -c '^ok ' "$out"); [ "$n" -gt 0 ] || n=1; pass=$((pass + n))
        echo "ok   $name ($n, $(($(date +%s) - t0)) s)"
    else
        n=$(grep -c '^not ok ' "$out"); [ "$n" -gt 0 ] || n=1
        ok=$(grep -c '^ok ' "$out"); pass=$((pass + ok))
        fail=$((fail + n)); failed="$failed $name"
        echo "FAIL $name"; sed 's/^/    /' "$out" | tail -40
    fi
    rm -f "$out"
done
if [ -n "$bg_name" ]; then
    wait
    out=$bg_out
    if [ "$(cat "$bg_rc")" = 0 ]; then
        n=$(grep -c '^\[       OK \]' "$out"); pass=$((pass + n))
        echo "ok   $bg_name ($n, $(($(date +%s) - bg_t0)) s, beside the others)"
    else
        n=$(grep -c '^\[  FAILED  \]' "$out"); [ "$n" -gt 0 ] || n=1
        ok=$(grep -c '^\[       OK \]' "$out"); pass=$((pass + ok))
        fail=$((fail + n)); failed="$failed $bg_name"
        echo "FAIL $bg_name"; sed 's/^/    /' "$out" | tail -40
    fi
    rm -f "$bg_out" "$bg_rc"
fi
[ -n "$failed" ] && echo "failed:$failed"
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
