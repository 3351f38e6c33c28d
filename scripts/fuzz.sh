#!/bin/sh
# fuzz.sh SECONDS - build every tests/fuzz_*.c as a libFuzzer target (clang,
# ASan + UBSan) against the library sources, and run each for SECONDS.
# Seeds come from tests/corpus/<target>/ when present.  Fails on any crash.
set -eu
secs=${1:-20}
out=build-fuzz
mkdir -p "$out"
# the version header the Makefile writes for ui/cli_help.c
printf '#define ML_VERSION_STRING "%s (fuzz build)"\n' "$(cat VERSION)" > "$out/build_version.h"
pkgs="gsl libserialport sqlite3 ncursesw"
cflags="-std=c11 -g -O1 -D_GNU_SOURCE -I. -I$out $(pkg-config --cflags $pkgs) -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all"
libs="$(pkg-config --libs $pkgs) -lm -lpthread"
objs=""
for src in core/*.c drivers/*.c db/*.c app/*.c ui/*.c; do
    o="$out/$(echo "$src" | tr / _).o"
    if [ ! -f "$o" ] || [ "$src" -nt "$o" ]; then
        clang $cflags -c -o "$o" "$src"
    fi
    objs="$objs $o"
done
status=0
for f in tests/fuzz_*.c; do
    [ -f "$f" ] || continue
    name=$(basename "$f" .c)
    bin="$out/$name"
    clang $cflags -fsanitize=fuzzer -o "$bin" "$f" $objs $libs
    corpus="$out/corpus-$name"
    mkdir -p "$corpus"
    [ -d "tests/corpus/$name" ] && cp -n tests/corpus/"$name"/* "$corpus"/ 2>/dev/null || true
    echo "fuzz: $name for ${secs}s"
    if ! "$bin" -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -print_final_stats=0 "$corpus" \
            >"$out/$name.log" 2>&1; then
        echo "fuzz: $name FAILED (see $out/$name.log):"; tail -30 "$out/$name.log"; status=1
    else
        echo "fuzz: $name ok ($(grep -c . "$corpus"/* 2>/dev/null | wc -l) corpus entries)"
    fi
done
exit $status
