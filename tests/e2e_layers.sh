#!/bin/sh
# e2e_layers.sh - scripts/layers.sh catches a breach of every wall.
#
# The tree is copied to a scratch folder (no git there: layers.sh reads the
# files themselves); the clean copy passes; then one violation of each wall
# is planted in a fresh copy at a time, and layers.sh must fail, naming the
# wall and the file it was planted in (issue 13).
top=$(cd "$(dirname "$0")/.." && pwd)
n=0; bad=0
t() { n=$((n + 1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; bad=1; fi; }
tmp=$(mktemp -d /tmp/e2e_layers.XXXXXX) || exit 1
trap 'rm -rf "$tmp"' EXIT

mkdir "$tmp/clean"
(cd "$top" && git ls-files -co --exclude-standard 2>/dev/null || find . -type f ! -path './.git/*' ! -path './build*') |
    (cd "$top" && tar -cf - -T -) | (cd "$tmp/clean" && tar -xf -)
[ -f "$tmp/clean/scripts/layers.sh" ] && [ -f "$tmp/clean/app/shell.c" ]
t $? "the tree is copied to a scratch folder"

(cd "$tmp/clean" && sh scripts/layers.sh >"$tmp/out" 2>&1)
t $? "the clean copy passes ($(tail -1 "$tmp/out"))"

# plant FILE LINE WHAT DESCRIPTION: append LINE to FILE in a fresh copy;
# layers.sh must fail and print WHAT and FILE.
plant() {
    rm -rf "$tmp/t"; cp -R "$tmp/clean" "$tmp/t"
    printf '%s\n' "$2" >>"$tmp/t/$1"
    (cd "$tmp/t" && sh scripts/layers.sh >"$tmp/out" 2>&1)
    rc=$?
    [ $rc -ne 0 ] && grep -q -- "$3" "$tmp/out" && grep -q -- "$1" "$tmp/out"
    ok=$?
    [ $ok -eq 0 ] || { echo "# layers.sh said (rc $rc):"; sed 's/^/#   /' "$tmp/out"; }
    t $ok "$4"
}

plant core/mount.c '#include "drivers/link.h"' 'core/ includes a layer above the core' \
    "core/ including drivers/ fails"
plant core/sine.c '#include "ui/views.h"' 'core/ includes a layer above the core' "core/ including ui/ fails"
plant core/phasor.c '#include "app/shell.h"' 'core/ includes a layer above the core' "core/ including app/ fails"
plant core/fit.c '#include "db/store.h"' 'core/ includes a layer above the core' "core/ including db/ fails"
plant drivers/rig.c '#include "db/store.h"' 'drivers/ includes something other than core/' \
    "drivers/ including db/ fails"
plant drivers/link.c '#include "app/recorder.h"' 'drivers/ includes something other than core/' \
    "drivers/ including app/ fails"
plant db/store.c '#include "drivers/proto.h"' 'db/ includes something other than core/' \
    "db/ including drivers/ fails"
plant db/ingest.c '#include "ui/tui.h"' 'db/ includes something other than core/' "db/ including ui/ fails"
plant app/shell.c '#include "ui/console_state.h"' 'app/ includes the ui' "app/ including ui/ fails"
plant ui/console_review.c 'static void f(store *st) { store_add_note(st, 1, "x", NULL); }' \
    'ui/ calls a store writer' "ui/ calling store_add_note fails"
plant ui/cli_model.c 'static void g(store *st) { store_adopt_model(st, 1, NULL); }' \
    'ui/ calls a store writer' "ui/ calling store_adopt_model fails"
plant ui/cli_store.c 'static void h(store *st) { store_import_dataset(st, 0, 0, 0, 0, 0); }' \
    'ui/ calls a store writer' "ui/ calling store_import_dataset fails"
plant ui/console.c '#include "db/ingest.h"' 'ui/ includes the writer thread' "ui/ including db/ingest.h fails"
plant ui/tui.c '#include <sqlite3.h>' 'ui/ speaks SQL' "ui/ including sqlite3.h fails"
plant core/mount.c '#include <pthread.h>' 'core/ includes an I/O header' "core/ including pthread.h fails"
plant app/recorder.c 'static void p(void) { printf("x"); }' 'app/ prints or exits' "app/ printing fails"
abs="/wo""rk/main/core"; home="/ho""me/someone/x"; ref="../sha""red/STYLE.md"
plant docs/store.md "see $abs" 'names a path of this machine' "an absolute /work path in docs fails"
plant tests/e2e_run.sh "cd $home" 'names a path of this machine' "an absolute /home path in a test fails"
plant README.md "read $ref" 'names a path of this machine or the reference folder' \
    "naming the reference folder fails"
exit $bad
