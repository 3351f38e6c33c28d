#!/bin/sh
# e2e_store.sh - `import`, `export` and `sessions` end to end on real files:
# the example sweep of tests/data (gzip) imports with the right counts, exports to
# the same numbers, and export -> import -> export is byte-identical; bad
# files are refused with exit 2 and FILE:LINE, leaving the store as it was;
# an import SIGKILLed at any moment leaves a sound store holding all of the
# session or none of it; filters and --json listing follow cli.md.
bin=${MOUNTLAB_BIN:-./mountlab}
data=${MOUNTLAB_TESTDATA:-$(cd "$(dirname "$0")" && pwd)/data}
nominal=$data/nominal.csv.gz
n=0; bad=0
t() { n=$((n + 1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; bad=1; fi; }
tmp=$(mktemp -d /tmp/e2e_store.XXXXXX) || exit 1
trap 'rm -rf "$tmp"' EXIT
db=$tmp/s.db
ml() { "$bin" --db "$db" "$@"; }
nsessions() { sqlite3 "$db" "SELECT count(*) FROM sessions"; }

# 1. the nominal example, gzip-compressed, with operator and note
out=$(ml import "$nominal" --json --operator ada --note "first look"); rc=$?
t $rc "import nominal.csv.gz exits 0"
[ "$out" = '{"session": 1, "runs": 9, "steps": 144, "samples": 78885}' ]
t $? "import --json reports 9 runs, 144 steps, 78885 samples ($out)"

# 2. export gives back the same numbers, field by field
ml export 1 --csv "$tmp/out.csv"; t $? "export 1 --csv exits 0"
gzip -dc "$nominal" > "$tmp/orig.csv"
grep -v '^#' "$tmp/orig.csv" > "$tmp/orig.rows"
grep -v '^#' "$tmp/out.csv" > "$tmp/out.rows"
awk -F, 'NR == FNR { a[FNR] = $0; next }
    { if (!(FNR in a)) { print "extra line " FNR; bad = 1; exit }
      if (FNR == 1) { if ($0 != a[1]) { print "header " $0; bad = 1 }; next }
      m = split(a[FNR], o, ","); if (m != NF) { print FNR ": columns"; bad = 1; exit }
      for (i = 1; i <= NF; i++) if (i == 2 ? $i != o[i] : $i + 0 != o[i] + 0) {
          print FNR ": field " i ": " $i " != " o[i]; bad = 1; exit } }
    END { if (FNR != length(a)) { print "line count " FNR " != " length(a); bad = 1 } ; exit bad }' \
    "$tmp/orig.rows" "$tmp/out.rows"
t $? "the export holds the original's header and every number of every row"
head -1 "$tmp/out.csv" | grep -qx '# mountlab-raw v1' && grep -qx '# sample_rate_hz=1000' "$tmp/out.csv" &&
    grep -qx '# operator=ada' "$tmp/out.csv" && grep -qx '# notes=first look' "$tmp/out.csv"
t $? "the export's metadata: magic line, sample rate, the session's operator and note"

# 3. export -> import -> export is byte-identical
out=$(ml import "$tmp/out.csv" --json --operator bob --note second); t $? "the export imports back"
ml export 2 --csv "$tmp/out2.csv.gz" && gzip -dc "$tmp/out2.csv.gz" | cmp -s - "$tmp/out.csv"
t $? "re-export (to .gz) is byte-identical to the first export"

# 3b. the other examples round-trip too
for f in eddy_lag turbulent_track; do
    tdb=$tmp/$f.db
    "$bin" --db "$tdb" import "$data/$f.csv.gz" >/dev/null &&
        "$bin" --db "$tdb" export 1 --csv "$tmp/$f.1.csv" &&
        "$bin" --db "$tdb" import "$tmp/$f.1.csv" >/dev/null &&
        "$bin" --db "$tdb" export 2 --csv "$tmp/$f.2.csv" &&
        cmp -s "$tmp/$f.1.csv" "$tmp/$f.2.csv" &&
        [ "$(grep -vc '^#' "$tmp/$f.1.csv")" = "$(gzip -dc "$data/$f.csv.gz" | grep -vc '^#')" ]
    t $? "$f.csv.gz: import, export, re-import, re-export identical, every row kept"
    rm -f "$tmp/$f".*
done

# 4. listing
js=$(ml sessions --json); t $? "sessions --json exits 0"
echo "$js" | grep -q '^\[{"session": 1, "started": "[0-9-]*T[0-9:]*Z", "operator": "ada", "runs": 9, "note": "first look"},$'
t $? "sessions --json lists session 1 first with its operator and note"
echo "$js" | grep -q '{"session": 2,.*"runs": 9'
t $? "session 2 follows"
[ "$(ml sessions --json --operator ada | grep -c '"session"')" = 1 ]; t $? "--operator filters"
[ "$(ml sessions --json --search SECOND | grep -c '"session"')" = 1 ]; t $? "--search finds a note, ignoring case"
[ "$(ml sessions --json --test actuator | grep -c '"session"')" = 2 ]; t $? "--test filters by run test"
[ "$(ml sessions --json --since 2999-01-01)" = "[]" ]; t $? "--since in the future lists none"
ml sessions --since yesterday >/dev/null 2>&1; [ $? -eq 2 ]; t $? "a bad date is refused with 2"

# 5. bad files refused with FILE:LINE, exit 2, store unchanged
before=$(nsessions)
sed '5000s/,stiffness,/,stiffnes,/' "$tmp/orig.csv" > "$tmp/bad1.csv"
msg=$(ml import "$tmp/bad1.csv" 2>&1); rc=$?
[ $rc -eq 2 ] && echo "$msg" | grep -q "bad1.csv:5000: unknown test"
t $? "an unknown test on line 5000 is refused with exit 2 and FILE:5000 ($msg)"
sed '70000s/,[^,]*$/,nan/' "$tmp/orig.csv" > "$tmp/bad2.csv"
msg=$(ml import "$tmp/bad2.csv" 2>&1); rc=$?
[ $rc -eq 2 ] && echo "$msg" | grep -q "bad2.csv:70000: force_n 'nan' is not a finite number"
t $? "a non-finite value late in the file is refused with its line ($msg)"
sed '1s/v1/v2/' "$tmp/orig.csv" | gzip > "$tmp/bad3.csv.gz"
msg=$(ml import "$tmp/bad3.csv.gz" 2>&1); rc=$?
[ $rc -eq 2 ] && echo "$msg" | grep -q "bad3.csv.gz:1:"; t $? "a wrong magic line is refused ($msg)"
[ "$(nsessions)" = "$before" ]; t $? "refused files leave the store as it was"
ml import "$tmp/missing.csv" >/dev/null 2>&1; [ $? -eq 2 ]; t $? "a missing file is refused with 2"
ml export 99 --csv "$tmp/x.csv" >/dev/null 2>&1; [ $? -eq 2 ] && [ ! -e "$tmp/x.csv" ]
t $? "export of an unknown session is refused with 2 and writes nothing"
mkdir "$tmp/adir"
msg=$("$bin" --db "$tmp/adir" sessions 2>&1); [ $? -eq 1 ]; t $? "a store path that cannot be a database fails with 1 ($msg)"
printf 'not a database, just text\n%.0s' 1 2 3 4 5 6 7 8 9 > "$tmp/junk.db"
msg=$("$bin" --db "$tmp/junk.db" import "$tmp/out.csv" 2>&1); [ $? -eq 1 ]; t $? "a file that is not a store fails with 1 ($msg)"

# 6. SIGKILL during a big import: all of the session or none of it
{ head -3 "$tmp/orig.csv"
  for k in 0 1 2 3 4 5; do
      tail -n +4 "$tmp/orig.csv" | awk -F, -v OFS=, -v k=$k '{ $1 += 9 * k; $8 = sprintf("%.6f", $8 + 1000 * k); print }'
  done; } > "$tmp/big.csv"
rows=$(($(wc -l < "$tmp/big.csv") - 3))
t0=$(date +%s.%N)
out=$(ml import "$tmp/big.csv" --json); t $? "a big import ($rows rows) exits 0"
t1=$(date +%s.%N)
echo "$out" | grep -q "\"samples\": $rows}"; t $? "all $rows rows of the big import are there"
# kill later ones late in their run, when the store is being written
ok=0; none=0; whole=0
for frac in 0.5 0.7 0.85 0.95; do
    delay=$(awk -v a="$t0" -v b="$t1" -v f=$frac 'BEGIN { printf "%.2f", (b - a) * f }')
    before=$(nsessions)
    "$bin" --db "$db" import "$tmp/big.csv" >/dev/null 2>&1 &
    pid=$!
    sleep "$delay"
    kill -9 $pid 2>/dev/null
    wait $pid 2>/dev/null
    [ "$(sqlite3 "$db" 'PRAGMA integrity_check')" = ok ] || ok=1
    after=$(nsessions)
    last=$(sqlite3 "$db" "SELECT coalesce(sum(n), 0) FROM samples JOIN steps ON samples.step_id = steps.id
        JOIN runs ON steps.run_id = runs.id WHERE runs.session_id = (SELECT max(id) FROM sessions)")
    if [ "$after" = "$before" ]; then none=$((none + 1))
    elif [ "$after" = $((before + 1)) ] && [ "$last" = "$rows" ]; then whole=$((whole + 1))
    else ok=1; echo "# after kill at $delay s: $before -> $after sessions, last has $last of $rows"; fi
done
echo "# killed imports: $none left nothing, $whole had committed (SIGKILL mid-transaction: tests/test_store.c)"
t $ok "imports killed late in their run leave a sound store with each session whole or absent"
ml sessions >/dev/null; t $? "the store still opens after the kills"

# issue 22: an import with no $USER (env -i) recorded a blank operator; it is
# the password database's name for the effective user
who=$(id -un 2>/dev/null || echo unknown)
env -i "$bin" --db "$tmp/who.db" import "$tmp/orig.csv" --json >/dev/null
op=$(sqlite3 "$tmp/who.db" 'SELECT operator FROM sessions')
[ -n "$who" ] && [ "$op" = "$who" ]; t $? "env -i import: the session's operator is the login name ('$op', want '$who')"
exit $bad
