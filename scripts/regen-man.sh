#!/bin/sh
# regen-man.sh [MOUNTLAB] - rewrite the COMMANDS section of man/mountlab.1
# from the command table (`mountlab help --roff`), between its BEGIN/END
# marker comments; the rest of the page is written by hand.
# tests/e2e_cli.sh fails when the committed page and the table differ.
set -eu
cd "$(dirname "$0")/.."
bin=${1:-./mountlab}
page=man/mountlab.1
tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
awk -v gen="$("$bin" help --roff)" '
    /^\.\\" BEGIN COMMANDS/ { print; print gen; skip = 1; next }
    /^\.\\" END COMMANDS/ { skip = 0 }
    !skip { print }
' "$page" > "$tmp"
# the version on the title line is VERSION's
sed -i "s/^\.TH MOUNTLAB 1 \"\([^\"]*\)\" \"mountlab [^\"]*\"/.TH MOUNTLAB 1 \"\1\" \"mountlab $(cat VERSION)\"/" "$tmp"
cat "$tmp" > "$page"
