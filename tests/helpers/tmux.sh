# tests/helpers/tmux.sh - the real console under a private tmux server, driven
# by keys and read as text, for the end-to-end scripts that drive it
# (e2e_console.sh, e2e_console_truth.sh, e2e_report.sh, e2e_docs.sh).
# Sourced, not run:
#
#     sock=mountlab-test-$$; tmp=$(mktemp -d)
#     . "$(dirname "$0")/helpers/tmux.sh"
#     T new-session -d -s con -x 100 -y 30 "sh $tmp/con.sh"
#     check "the console starts" 'wait_for con "LINK UP" 15'
#
# Needs $sock (the private server's name: every server a test starts is its
# own, and killed with tmux_kill on exit) and $tmp (a scratch folder: the
# last screen read is kept in $tmp/last, and printed under a failed check).
# Every wait polls with a bound in seconds and asserts no duration: a
# loaded machine only makes it slower.

# T ARGS: tmux on the private server.
T() { tmux -L "$sock" "$@"; }
tmux_kill() { tmux -L "$sock" kill-server 2>/dev/null; }

# TAP lines: ok/notok count in $n and $fails; check NAME CODE evals CODE.
: "${n:=0}" "${fails:=0}"
ok() { n=$((n + 1)); echo "ok $n - $1"; }
notok() {
    n=$((n + 1)); fails=$((fails + 1)); echo "not ok $n - $1"
    [ -f "$tmp/last" ] && sed 's/^/#   /' "$tmp/last"
}
check() { if eval "$2"; then ok "$1"; else notok "$1"; fi; }

tmux_require() {
    command -v tmux >/dev/null 2>&1 && return 0
    echo "not ok 1 - tmux is not installed"; exit 1
}

# cap SESSION: the screen as text (also kept in $tmp/last).
cap() { T capture-pane -p -t "$1" >"$tmp/last" 2>/dev/null; cat "$tmp/last"; }
# wait_for SESSION REGEX SECONDS: poll the screen until REGEX shows up.
wait_for() {
    _i=0; _lim=$(($3 * 10))
    while [ $_i -lt $_lim ]; do
        cap "$1" | grep -q -- "$2" && return 0
        sleep 0.1; _i=$((_i + 1))
    done
    return 1
}
# wait_exit FILE SECONDS: wait for an exit-status file a wrapper writes.
wait_exit() {
    _i=0; _lim=$(($2 * 10))
    while [ $_i -lt $_lim ]; do [ -s "$1" ] && return 0; sleep 0.1; _i=$((_i + 1)); done
    return 1
}
# keys SESSION KEY: a key by tmux's name (Tab, Enter, q); lit SESSION TEXT:
# TEXT typed literally; cmdline SESSION LINE: LINE on the console's `:` line.
keys() { T send-keys -t "$1" "$2"; sleep 0.3; }
lit() { T send-keys -t "$1" -l "$2"; sleep 0.3; }
cmdline() { T send-keys -t "$1" ":"; T send-keys -t "$1" -l "$2"; T send-keys -t "$1" Enter; sleep 0.5; }
