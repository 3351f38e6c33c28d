#!/bin/sh
# e2e_docs.sh - every mountlab command line shown in README.md and docs/*.md
# runs as documented.
#
# A line counts as an example when it sits in a code block (indented by four
# spaces, or fenced) and starts with `mountlab` (or `$ mountlab`, or the
# firmware's `firmware/qemu.sh`, which serves like `mountlab rig`); synopsis
# lines, which carry placeholders (an upper-case word such as FILE or N,
# brackets, a bar, an ellipsis outside quotes), are not examples.  Each
# example runs through sh with the binary first on PATH, in a scratch folder
# whose store holds the three sessions of tests/data (1 nominal, 2 eddy_lag,
# 3 turbulent_track), one fresh store per document; `examples/` and
# `tests/data/` are there as in the repository.  The expected exit status is
# 0 unless the line's comment says `# exit N`.  A serial device or
# pseudo-terminal path in an example (/dev/pts/5, /dev/ttyACM0) stands for a
# rig: it is replaced by the port of a virtual rig the test serves.  A line
# that serves until killed (`mountlab rig`) passes when it prints its port
# line; a console line (no command) passes when the console comes up under
# tmux and quits on `q`.  A fenced block marked ```sh runs as one script
# (its lines share variables; background jobs are stopped at its end) and
# must exit 0.
top=$(cd "$(dirname "$0")/.." && pwd)
bin=${MOUNTLAB_BIN:-$top/mountlab}
. "$top/tests/helpers/tmux.sh"
n=0; bad=0
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "$2" ] && printf '%s\n' "$2" | tail -8 | sed 's/^/#   /'; }
tmp=$(mktemp -d) || exit 1
sock=docs$$
rigpid=
cleanup() { [ -n "$rigpid" ] && kill "$rigpid" 2>/dev/null; tmux_kill; rm -rf "$tmp"; }
trap cleanup EXIT INT TERM

mkdir -p "$tmp/bin" "$tmp/tests"
ln -s "$bin" "$tmp/bin/mountlab"
ln -s "$top/tests/data" "$tmp/tests/data"
ln -s "$top/examples" "$tmp/examples"
PATH="$tmp/bin:$PATH"; export PATH

# A virtual rig for the examples that name a port.
"$bin" rig --seed 1 > "$tmp/rig.out" 2>&1 &
rigpid=$!
for i in $(seq 50); do grep -q '^port ' "$tmp/rig.out" 2>/dev/null && break; sleep 0.1; done
rigport=$(sed -n 's/^port //p' "$tmp/rig.out")
[ -n "$rigport" ] || { nok "a virtual rig for the examples" "$(cat "$tmp/rig.out")"; exit 1; }

# examples FILE: the example lines of a markdown file, one per line as
# "L<tab>LINE"; a fenced block marked ```sh is one script, written to
# $tmp/block.K and listed as "B<tab>PATH".
examples() {
    awk -v dir="$tmp" '
        /^[ \t]*```sh[ \t]*$/ && !fenced { fenced = 1; shblock = 1; k++; f = dir "/block." k; printf "" > f; next }
        /^[ \t]*```/ { if (shblock) { close(f); print "B\t" f } fenced = !fenced; shblock = 0; next }
        shblock { print > f; next }
        {
            line = $0
            if (!fenced && line !~ /^    /) next
            sub(/^[ \t]+/, "", line); sub(/^\$ /, "", line)
            if (line !~ /^(mountlab( |$)|firmware\/qemu\.sh)/) next
            bare = line
            gsub(/"[^"]*"/, "", bare); gsub(/\047[^\047]*\047/, "", bare)
            sub(/[ \t]+#.*$/, "", bare)
            if (bare ~ /[][|]|\.\.\./) next
            if (bare ~ /(^|[ =:,])[A-Z][A-Z0-9_]*($|[ ,:=.])/) next
            print "L\t" line
        }' "$1"
}

seed_store() { # DIR
    rm -rf "$1"; mkdir -p "$1"
    for f in nominal eddy_lag turbulent_track; do
        XDG_DATA_HOME="$1" "$bin" import "$top/tests/data/$f.csv.gz" >/dev/null || return 1
    done
}

# is_console LINE: no command after the global options.
is_console() {
    set -f; set -- ${1%%#*}; shift; set +f
    while [ $# -gt 0 ]; do
        case $1 in
        --db|--port) shift 2 ;;
        --version|--help|-h|-V) return 1 ;;
        -*) return 0 ;;
        *) return 1 ;;
        esac
    done
    return 0
}

run_console() { # LINE XDG
    tmux_kill
    T new-session -d -s con -x 100 -y 30 "cd '$tmp/work' && XDG_DATA_HOME='$2' PATH='$PATH' $1; echo console-exit \$?; sleep 30"
    wait_for con 'Live' 12 && up=1 || up=0
    T send-keys -t con q
    wait_for con 'console-exit' 10
    scr=$(cap con)
    tmux_kill
    [ "$up" -gt 0 ] && printf '%s\n' "$scr" | grep -q 'console-exit 0'
}

run_server() { # LINE XDG
    (cd "$tmp/work" && XDG_DATA_HOME="$2" exec sh -c "exec $1") > "$tmp/srv.out" 2>&1 &
    pid=$!
    for i in $(seq 300); do grep -q '^port /dev/' "$tmp/srv.out" 2>/dev/null && break; sleep 0.1; done
    kill "$pid" 2>/dev/null; wait "$pid" 2>/dev/null
    grep -q '^port /dev/' "$tmp/srv.out"
}

for doc in "$top/README.md" "$top"/docs/*.md; do
    name=${doc#"$top"/}
    xdg="$tmp/xdg"
    seed_store "$xdg" || { nok "$name: seed the store" ""; continue; }
    rm -rf "$tmp/work"; mkdir -p "$tmp/work"
    ln -s "$tmp/tests" "$tmp/work/tests"; ln -s "$tmp/examples" "$tmp/work/examples"
    ln -s "$top/firmware" "$tmp/work/firmware"; ln -s "$top/build" "$tmp/work/build"
    examples "$doc" > "$tmp/lines"
    while IFS="$(printf '\t')" read -r kind line; do
        if [ "$kind" = B ]; then
            # a whole script, in a process group of its own, so that what it
            # left in the background (a rig, QEMU) is stopped when it ends
            rm -f "$tmp/pgid"
            (cd "$tmp/work" && XDG_DATA_HOME="$xdg" exec setsid -w sh -ec "echo \$\$ >'$tmp/pgid'; . '$line'") \
                >"$tmp/block.out" 2>&1 </dev/null &
            bpid=$!
            (sleep 600; kill -TERM -"$(cat "$tmp/pgid")") 2>/dev/null &
            wpid=$!
            wait "$bpid"; rc=$?
            kill "$wpid" 2>/dev/null; kill -TERM -"$(cat "$tmp/pgid")" 2>/dev/null
            first=$(head -1 "$line")
            [ "$rc" -eq 0 ] && ok "$name: the sh block from '$first' (exit 0)" || nok "$name: the sh block from '$first': exit $rc" "$(cat "$tmp/block.out")"
            continue
        fi
        want=0
        case $line in *"# exit "[0-9]*) want=$(printf '%s\n' "$line" | sed 's/.*# exit \([0-9]\).*/\1/') ;; esac
        cmd=$(printf '%s\n' "$line" | sed -e "s#/dev/pts/[0-9][0-9]*#$rigport#g" -e "s#/dev/tty\(ACM\|USB\)[0-9]#$rigport#g")
        cmd=${cmd%%  #*}
        case $cmd in firmware/qemu.sh*)
            run_server "$tmp/work/$cmd" "$xdg" && ok "$name: $line (serves)" || nok "$name: $line" "$(cat "$tmp/srv.out")"
            continue ;;
        esac
        if is_console "$cmd"; then
            run_console "$cmd" "$xdg" && ok "$name: $line (console up, quits)" || nok "$name: $line" "$scr"
            continue
        fi
        case $cmd in
        "mountlab rig"*|*" rig "*"&"*)
            run_server "$cmd" "$xdg" && ok "$name: $line (serves)" || nok "$name: $line" "$(cat "$tmp/srv.out")"
            continue ;;
        esac
        out=$(cd "$tmp/work" && XDG_DATA_HOME="$xdg" timeout 300 sh -c "$cmd" 2>&1 </dev/null); rc=$?
        [ "$rc" -eq "$want" ] && ok "$name: $line (exit $rc)" || nok "$name: $line: exit $rc, documented $want" "$out"
    done < "$tmp/lines"
done
[ $n -gt 10 ] && ok "the docs show $n example command lines" || nok "too few examples found ($n)"
exit $bad
