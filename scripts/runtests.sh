#!/bin/sh
# runtests.sh BUILD TEST_BIN... - run every cmocka program, then every
# tests/e2e_*.sh script (each line with its seconds), and print one closing
# line "N passed, N failed".
build=$1; shift
pass=0; fail=0; failed=""
export MOUNTLAB_BIN="$(pwd)/$build/mountlab"
[ -x "$MOUNTLAB_BIN" ] || MOUNTLAB_BIN="$(pwd)/mountlab"
export MOUNTLAB_TESTDATA="$(cd "$(dirname "$0")/.." && pwd)/tests/data"
for t in "$@"; do
    name=$(basename "$t")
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
[ -n "$failed" ] && echo "failed:$failed"
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
