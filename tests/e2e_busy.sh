#!/bin/sh
# e2e_busy.sh - scripts/busy.sh (issue 22): CMD runs with two CPU-bound
# processes beside it, its exit status is busy.sh's, and none of them is
# left once it ends; BUSY_HOGS sets the count; no CMD is exit 2.
top=$(cd "$(dirname "$0")/.." && pwd)
n=0; bad=0
t() { n=$((n + 1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; bad=1; fi; }
tmp=$(mktemp -d) || exit 1
trap 'rm -rf "$tmp"' EXIT
# the command lists busy.sh's other children (its own pipeline runs under it)
spy='for p in $(pgrep -P $PPID); do [ $p != $$ ] && echo $p; done >"$0"; exit 3'

"$top/scripts/busy.sh" sh -c "$spy" "$tmp/pids" 2>/dev/null; rc=$?
[ $rc -eq 3 ]; t $? "busy.sh exits with the command's status ($rc)"
[ "$(wc -l <"$tmp/pids")" -eq 2 ]; t $? "two processes ran beside the command ($(tr '\n' ' ' <"$tmp/pids"))"
left=""
for p in $(cat "$tmp/pids"); do kill -0 "$p" 2>/dev/null && left="$left $p"; done
[ -z "$left" ]; t $? "none of them is left after it ends (${left:-none alive})"

BUSY_HOGS=3 "$top/scripts/busy.sh" sh -c "$spy" "$tmp/pids3" 2>/dev/null
[ "$(wc -l <"$tmp/pids3")" -eq 3 ]; t $? "BUSY_HOGS=3: three beside it"

"$top/scripts/busy.sh" >/dev/null 2>&1; [ $? -eq 2 ]; t $? "no command: exit 2"
echo "1..$n"
exit $bad
