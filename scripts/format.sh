#!/bin/sh
# format.sh [--check] [FILE...] - the house style of .clang-format.
#
# With no FILE: every C source and header of the project (git's tracked
# *.c and *.h, or the source folders when this is not a git checkout).
# FILEs are taken relative to the current folder; each is formatted by the
# .clang-format found above it (the project's).
# Without --check: rewrites each file in place.  With --check: changes
# nothing, lists each file whose layout differs from the style, says how many
# of how many differ, and exits 1 if any does (0 if none).  Exit 2 if
# clang-format is missing or a FILE does not exist.
set -u
root=$(cd "$(dirname "$0")/.." && pwd) || exit 2
check=0
if [ "${1:-}" = "--check" ]; then
    check=1
    shift
fi
case "${1:-}" in -*) echo "usage: scripts/format.sh [--check] [FILE...]" >&2; exit 2 ;; esac
if ! command -v clang-format >/dev/null 2>&1; then
    echo "format.sh: clang-format is not installed (Debian: apt-get install clang-format)" >&2
    exit 2
fi
if [ $# -eq 0 ]; then
    cd "$root" || exit 2
    if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
        set -- $(git ls-files '*.c' '*.h')
    else
        set -- $(find core drivers db app ui bench tests main.c -name '*.[ch]' 2>/dev/null | sort)
    fi
fi
total=0; differ=0
for f in "$@"; do
    if [ ! -f "$f" ]; then
        echo "format.sh: no such file: $f" >&2
        exit 2
    fi
    total=$((total + 1))
    if [ $check -eq 1 ]; then
        if ! clang-format --style=file "$f" | cmp -s - "$f"; then
            echo "$f"
            differ=$((differ + 1))
        fi
    else
        clang-format --style=file -i "$f" || exit 1
    fi
done
if [ $check -eq 1 ]; then
    echo "format.sh: $differ of $total files differ from .clang-format" >&2
    [ $differ -eq 0 ]
fi
