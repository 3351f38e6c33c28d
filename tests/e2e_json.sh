#!/bin/sh
# e2e_json.sh - every command's --json output is strict JSON (RFC 8259, UTF-8),
# read by Python's json module (an independent parser), with hostile text in
# the strings: an operator and a note holding quotes, backslashes, control
# characters and invalid UTF-8 (a lone byte, an overlong '"', a surrogate)
# come back escaped, with U+FFFD where the bytes were not UTF-8, and are
# stored in the session store as valid UTF-8 (issues 13 and 14).
bin=${MOUNTLAB_BIN:-./mountlab}
data=${MOUNTLAB_TESTDATA:-$(cd "$(dirname "$0")" && pwd)/data}
n=0; bad=0
t() { n=$((n + 1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; bad=1; fi; }
tmp=$(mktemp -d /tmp/e2e_json.XXXXXX) || exit 1
trap 'rm -rf "$tmp"' EXIT
db=$tmp/s.db
ml() { "$bin" --db "$db" "$@"; }
# strict: the bytes must be UTF-8, the text one JSON value
strict() { python3 -c 'import json, sys; json.loads(sys.stdin.buffer.read().decode("utf-8", "strict"))'; }

op=$(printf 'a"b\\c\t\001\037 \377 \300\242 \355\240\200 caf\303\251')
note=$(printf 'line1\nline2 "quoted" \\ back \342\202')
ml import "$data/nominal.csv.gz" --json --operator "$op" --note "$note" >"$tmp/import.json"
t $? "import with a hostile operator and note exits 0"
strict <"$tmp/import.json"; t $? "import --json is strict JSON"

ml sessions --json >"$tmp/sessions.json"; t $? "sessions --json exits 0"
strict <"$tmp/sessions.json"; t $? "sessions --json is strict JSON with hostile strings"
python3 - "$tmp/sessions.json" <<'EOF'
import json, sys
s = json.loads(open(sys.argv[1], "rb").read().decode("utf-8"))[0]
want_op = 'a"b\\c\t\x01\x1f \ufffd \ufffd\ufffd \ufffd\ufffd\ufffd caf\u00e9'
want_note = 'line1\nline2 "quoted" \\ back \ufffd'
sys.exit(0 if s["operator"] == want_op and s["note"] == want_note else
         print(repr(s["operator"]), repr(s["note"])) or 1)
EOF
t $? "operator and note decode to the input, invalid UTF-8 as one U+FFFD per ill-formed subpart"

sqlite3 "$db" "SELECT hex(operator) FROM sessions WHERE id = 1" >"$tmp/hex"
python3 -c 'import sys; bytes.fromhex(open(sys.argv[1]).read().strip()).decode("utf-8", "strict")' "$tmp/hex"
t $? "the store holds the operator as valid UTF-8"

ml sessions --json --operator nobody >"$tmp/none.json" && strict <"$tmp/none.json" &&
    [ "$(cat "$tmp/none.json")" = "[]" ]
t $? "an empty listing is []"

"$bin" model stiffness --freq 10,23,47 --json >"$tmp/model.json" && strict <"$tmp/model.json"
t $? "model --json is strict JSON"

ml identify 1 --json >"$tmp/identify.json" 2>"$tmp/identify.err" && strict <"$tmp/identify.json"
t $? "identify --json is strict JSON"

ml diagnose 1 --json >"$tmp/diagnose.json" 2>"$tmp/diagnose.err" && strict <"$tmp/diagnose.json"
t $? "diagnose --json is strict JSON"
[ "$(sqlite3 "$db" "SELECT count(*) FROM reports WHERE json_valid(body)")" = 2 ]
t $? "both reports are stored as valid JSON"

cat >"$tmp/plan.txt" <<'EOF'
set settle 0.1
set dwell 0.1 2cycles
set bias 1
set amp 0.25
sweep stiffness 8 40 2 log
note a "quoted" \ note
EOF
ml --port sim run "$tmp/plan.txt" --json --quiet >"$tmp/run.json" 2>"$tmp/run.err"
t $? "run --json on the virtual rig exits 0"
strict <"$tmp/run.json"; t $? "run --json is strict JSON (an event's text with quotes and a backslash)"

"$bin" --port sim probe --json --seconds 0.3 >"$tmp/probe.json" && strict <"$tmp/probe.json"
t $? "probe --json is strict JSON"

exit $bad
