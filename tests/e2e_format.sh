#!/bin/sh
# e2e_format.sh - scripts/format.sh and .clang-format: --check on a file list
# passes a file laid out in the house style and fails (exit 1, the file
# named) one that is not, without touching it; without --check the file is
# rewritten into the style; a missing file is exit 2.  The modules written
# after .clang-format (core/json, drivers/proto_json, bench/) follow it; the
# tables fenced with clang-format off/on keep their hand layout.
src=$(cd "$(dirname "$0")/.." && pwd)
n=0; bad=0
t() { n=$((n + 1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; bad=1; fi; }
mkdir -p "$src/build"
tmp=$(mktemp -d "$src/build/e2e_format.XXXXXX") || exit 1  # below the project's .clang-format
trap 'rm -rf "$tmp"' EXIT
f="$src/scripts/format.sh"

cat >"$tmp/good.c" <<'C'
/* good.c - laid out as the house style says. */
static int twice(int x) { return 2 * x; }

int sum(const int *v, int n)
{
    int s = 0;
    for (int i = 0; i < n; i++) {
        if (v[i] < 0)
            continue;
        s += twice(v[i]);
    }
    return s;
}
C
printf 'int sum(const int* v,int n){\n\tint s=0;\n\tfor(int i=0;i<n;i++) s+=v[i];\n\treturn s;\n}\n' >"$tmp/bad.c"
cp "$tmp/bad.c" "$tmp/bad.orig"

"$f" --check "$tmp/good.c" >"$tmp/out" 2>"$tmp/err"; rc=$?
[ $rc -eq 0 ] && [ ! -s "$tmp/out" ] && grep -q "0 of 1 files differ" "$tmp/err"
t $? "--check passes a file in the house style (exit $rc)"

"$f" --check "$tmp/good.c" "$tmp/bad.c" >"$tmp/out" 2>"$tmp/err"; rc=$?
[ $rc -eq 1 ] && grep -qx "$tmp/bad.c" "$tmp/out" && ! grep -q good.c "$tmp/out" && grep -q "1 of 2 files differ" "$tmp/err"
t $? "--check on a list fails (exit $rc) and names only the file that differs"
cmp -s "$tmp/bad.c" "$tmp/bad.orig"; t $? "--check changes nothing"

"$f" "$tmp/bad.c" && "$f" --check "$tmp/bad.c" >/dev/null 2>&1
t $? "without --check the file is rewritten into the style"
grep -q '^int sum(const int \*v, int n)$' "$tmp/bad.c" && ! grep -q "$(printf '\t')" "$tmp/bad.c"
t $? "the rewrite puts the function brace on its own line, the pointer on the name, no tabs"

"$f" --check "$tmp/none.c" >/dev/null 2>&1; [ $? -eq 2 ]; t $? "a missing file is exit 2"

# issue 22: the tables are laid out by hand and kept so (clang-format off/on):
# formatting a copy leaves every line between the markers as it was
for tf in core/effects.c core/params.c drivers/proto.c ui/console_keys.c ui/cli_help.c core/script.c; do
    cp "$src/$tf" "$tmp/table.c"
    "$f" "$tmp/table.c" >/dev/null 2>&1
    off() { awk '/clang-format off/ { on = 1 } on { print } /clang-format on/ { on = 0 }' "$1"; }
    [ -n "$(off "$src/$tf")" ] && [ "$(off "$src/$tf")" = "$(off "$tmp/table.c")" ]
    t $? "$tf: its table is fenced with clang-format off/on and formatting leaves it as laid out"
done

(cd "$src" && "$f" --check core/json.c core/json.h drivers/proto_json.c drivers/proto_json.h \
    bench/hooks.c bench/hooks.h bench/main.c tests/test_json.c >/dev/null 2>&1)
t $? "the JSON writer, proto_json and bench/ follow .clang-format"
exit $bad
