#!/bin/sh
# e2e_cli.sh - the command table is the one source of the usage: every
# command answers `help CMD` and `CMD --help` with exit 0 and the same text;
# the manual page's COMMANDS section is the table's (`help --roff`), renders
# without warnings, and names every command; docs/cli.md shows every
# synopsis; --version prints VERSION; `make install` / `make uninstall`
# honour DESTDIR and PREFIX.
top=$(cd "$(dirname "$0")/.." && pwd)
bin=${MOUNTLAB_BIN:-$top/mountlab}
n=0; bad=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "$2" ] && printf '%s\n' "$2" | head -12 | sed 's/^/#   /'; }
tmp=$(mktemp -d) || exit 1
trap 'rm -rf "$tmp"' EXIT

# --- version ------------------------------------------------------------------
out=$("$bin" --version); rc=$?
want=$(cat "$top/VERSION")
case $out in "mountlab $want"*) [ $rc -eq 0 ] && ok "--version: $out" || nok "--version exit $rc" ;;
*) nok "--version prints VERSION ($want)" "$out" ;; esac
if git -C "$top" rev-parse --short=12 HEAD >/dev/null 2>&1; then
    c=$(git -C "$top" rev-parse --short=12 HEAD)
    printf '%s' "$out" | grep -q "git $c" && ok "--version names the commit $c" || nok "--version names the commit $c" "$out"
fi

# --- help for every command -----------------------------------------------------
"$bin" help --list > "$tmp/list" || nok "help --list"
cmds=$(cut -f1 "$tmp/list")
[ "$(echo "$cmds" | wc -l)" -ge 12 ] && ok "the table lists $(echo "$cmds" | wc -l) commands" || nok "help --list" "$cmds"
for c in $cmds; do
    a=$("$bin" help "$c"); ra=$?
    b=$("$bin" "$c" --help); rb=$?
    syn=$(awk -F'\t' -v c="$c" '$1 == c { print $2 }' "$tmp/list")
    if [ $ra -eq 0 ] && [ $rb -eq 0 ] && [ "$a" = "$b" ] && printf '%s' "$a" | grep -qF -- "$syn"; then
        ok "$c: help and --help agree, exit 0"
    else
        nok "$c: help ($ra) and --help ($rb)" "$a"
    fi
    grep -qF -- "mountlab $syn" "$top/docs/cli.md" && ok "$c: docs/cli.md shows 'mountlab $syn'" ||
        nok "$c: docs/cli.md lacks the synopsis 'mountlab $syn'"
done
"$bin" help nosuch >/dev/null 2>"$tmp/err"; rc=$?
[ $rc -eq 2 ] && grep -q "unknown command 'nosuch'" "$tmp/err" && ok "help of an unknown command: exit 2, named" || nok "help nosuch: $rc" "$(cat "$tmp/err")"
"$bin" nosuch >/dev/null 2>"$tmp/err"; rc=$?
[ $rc -eq 2 ] && grep -q "unknown command 'nosuch'" "$tmp/err" && ok "an unknown command: exit 2, named" || nok "nosuch: $rc"
"$bin" --help | grep -q '^commands:' && ok "--help lists the commands" || nok "--help"
# a usage error prints the table's synopsis
"$bin" import >/dev/null 2>"$tmp/err"; rc=$?
syn=$(awk -F'\t' '$1 == "import" { print $2 }' "$tmp/list")
[ $rc -eq 2 ] && grep -qF "usage: mountlab $syn" "$tmp/err" && ok "a usage error prints the synopsis from the table" ||
    nok "import with no FILE: $rc" "$(cat "$tmp/err")"

# --- the manual page ------------------------------------------------------------
page=$top/man/mountlab.1
"$bin" help --roff > "$tmp/roff"
awk '/^\.\\" BEGIN COMMANDS/ { on = 1; next } /^\.\\" END COMMANDS/ { on = 0 } on' "$page" > "$tmp/section"
cmp -s "$tmp/roff" "$tmp/section" && ok "man page COMMANDS section equals the table (scripts/regen-man.sh)" ||
    nok "man page COMMANDS section differs from the table: run scripts/regen-man.sh" "$(diff "$tmp/section" "$tmp/roff" | head)"
grep -q "^\.TH MOUNTLAB 1 \"[^\"]*\" \"mountlab $want\"" "$page" && ok "man page title carries VERSION $want" || nok "man page .TH version"
w=$(groff -ww -z -man "$page" 2>&1)
[ -z "$w" ] && ok "groff -ww -z: no warnings" || nok "groff warnings" "$w"
MANWIDTH=80 man -l "$page" > "$tmp/man.txt" 2>"$tmp/man.err"
if [ -s "$tmp/man.txt" ] && [ ! -s "$tmp/man.err" ]; then ok "man -l renders the page"; else nok "man -l" "$(cat "$tmp/man.err")"; fi
for sec in NAME SYNOPSIS DESCRIPTION OPTIONS COMMANDS "EXIT STATUS" ENVIRONMENT FILES EXAMPLES; do
    grep -q "^$sec" "$tmp/man.txt" || { nok "man page has no $sec section"; continue; }
done
ok "man page has NAME ... EXAMPLES"
for c in $cmds; do grep -q "^   $c\$" "$tmp/man.txt" || nok "man page has no subsection for $c"; done
ok "man page has a subsection per command"

# --- install / uninstall --------------------------------------------------------
dest=$tmp/dest
if make -s -C "$top" install DESTDIR="$dest" PREFIX=/usr >"$tmp/inst" 2>&1; then
    [ -x "$dest/usr/bin/mountlab" ] && [ -f "$dest/usr/share/man/man1/mountlab.1" ] &&
        ok "make install DESTDIR PREFIX=/usr: usr/bin/mountlab and usr/share/man/man1/mountlab.1" ||
        nok "make install left" "$(find "$dest")"
    "$dest/usr/bin/mountlab" --version >/dev/null && ok "the installed binary runs" || nok "installed binary"
    [ -x "$dest/usr/libexec/mountlab/mountlab-bench" ] && [ -f "$dest/usr/libexec/mountlab/peer.py" ] &&
        ok "the benchmark program and its peer in usr/libexec/mountlab" || nok "bench not installed" "$(find "$dest")"
    "$dest/usr/bin/mountlab" bench --only frf_ns_per_point --quick --no-peer --json >"$tmp/bench.out" 2>&1 &&
        grep -q frf_ns_per_point "$tmp/bench.out" && ok "the installed mountlab bench finds its program" ||
        nok "installed bench" "$(cat "$tmp/bench.out")"
    make -s -C "$top" uninstall DESTDIR="$dest" PREFIX=/usr >/dev/null 2>&1
    left=$(find "$dest" -type f)
    [ -d "$dest/usr/libexec/mountlab" ] && left="$left libexec/mountlab"
    [ -z "$left" ] && ok "make uninstall removes everything it installed" || nok "make uninstall left" "$left"
else
    nok "make install" "$(cat "$tmp/inst")"
fi
exit $bad
