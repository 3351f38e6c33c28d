#!/bin/sh
# e2e_report.sh - `report`, `export --results` and `export --uff` end to end
# (issue 16), checked by things that did not write them:
#   - the report opened from disk in real headless Chromium: --dump-dom shows
#     one chart per run and panel, --screenshot gives a non-blank PNG of the
#     window's size (tests/helpers/png_check.py decodes it), and the page asks
#     the network for nothing (no http(s) references in the file; the net log
#     of the load, read by tests/helpers/netlog_check.py, which is first shown
#     to catch a page that does);
#   - the results export of an imported raw CSV against an independent sine
#     fit, the raw CSV's set-points and `mountlab model`
#     (tests/helpers/results_check.py); of a live run against the store's
#     results table read with sqlite3;
#   - the UFF file read back by a dataset 58 reader written from the format
#     description (tests/helpers/uff58_read.py), values within the printed
#     precision;
#   - printing: the layout fits A4's printable width, and the page prints to
#     PDF on Letter and on A4;
#   - the console's `:report ID` word and review `p` key (under tmux);
#   - bad input (unknown session, a session with no steps, an unwritable
#     path): exit 2 or 1 with the reason, and no file left behind.
bin=${MOUNTLAB_BIN:-./mountlab}
here=$(cd "$(dirname "$0")" && pwd)
data=${MOUNTLAB_TESTDATA:-$here/data}
helpers=$here/helpers
n=0; bad=0
t() { n=$((n + 1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; bad=1; [ -n "$3" ] && echo "$3" | sed 's/^/#   /'; fi; }
tmp=$(mktemp -d /tmp/e2e_report.XXXXXX) || exit 1
trap 'rm -rf "$tmp"' EXIT
db=$tmp/s.db
ml() { "$bin" --db "$db" "$@"; }
# headless Chromium as the issue asks, with every hostname unresolvable, on
# a fresh profile each time
chrome() {
    prof=$(mktemp -d "$tmp/profile.XXXXXX")
    timeout 120 chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
        --disable-background-networking --disable-component-update --disable-sync \
        --user-data-dir="$prof" --host-resolver-rules="MAP * ~NOTFOUND" "$@" 2>>"$tmp/chrome.err"
}

# ---- fixtures: two imported sessions, a diagnosis, an identification
ml import "$data/nominal.csv.gz" --operator 'ada <&> "lovelace"' >/dev/null &&
    ml import "$data/eddy_lag.csv.gz" >/dev/null
t $? "import the example sweeps as sessions 1 and 2"
ml diagnose 2 >/dev/null; t $? "diagnose 2 stores a diagnosis (nothing adopted)"
ml identify 1 >/dev/null; t $? "identify 1 stores an identification"

# ---- the report
ml report 2 -o "$tmp/r2.html" 2>"$tmp/err"; rc=$?
t $rc "report 2 -o FILE exits 0" "$(cat "$tmp/err")"
grep -q "written to $tmp/r2.html" "$tmp/err"; t $? "report says where it wrote"
ml report 1 -o "$tmp/r1.html" 2>/dev/null; t $? "report 1 (with an identification) exits 0"

# nothing in the file points outside it: no URL in src/href/url(), no @import
if grep -Eiq "(src|href|xlink:href)[[:space:]]*=[[:space:]]*[\"']?[[:space:]]*[a-z]*:?//|url\([[:space:]]*[\"']?[[:space:]]*[a-z]*:?//|@import|<script|<link" \
    "$tmp/r2.html" "$tmp/r1.html"; then t 1 "no external references in the HTML"
elif grep -q "http" "$tmp/r2.html" "$tmp/r1.html"; then t 1 "no 'http' anywhere in the HTML"
else t 0 "the HTML has no src/href/url()/@import/script/link reference and no 'http'"; fi
grep -q 'ada &lt;&amp;&gt; &quot;lovelace&quot;' "$tmp/r1.html"
t $? "the operator's name is escaped in the report"

# the expected panels, counted from the results export (not from the report):
# stiffness and tuning runs have 4 (|K|, phase, K', K''), others 2; runs the
# diagnosis compares (stiffness, actuator) one more
ml export 2 --results "$tmp/r2.csv"; t $? "export 2 --results FILE exits 0"
want=$(awk -F, 'NR > 1 && !seen[$2]++ { p += ($4 == "stiffness" || $4 == "tuning") ? 4 : 2;
                 p += ($4 == "stiffness" || $4 == "actuator") ? 1 : 0 } END { print p }' "$tmp/r2.csv")
runs=$(awk -F, 'NR > 1 && !seen[$2]++ { n++ } END { print n }' "$tmp/r2.csv")
chrome --dump-dom "file://$tmp/r2.html" >"$tmp/dom.html"
t $? "chromium --dump-dom loads the report" "$(tail -5 "$tmp/chrome.err")"
python3 - "$tmp/dom.html" "$want" "$runs" >"$tmp/dom.out" <<'EOF'
import re, sys
dom, want, runs = open(sys.argv[1]).read(), int(sys.argv[2]), int(sys.argv[3])
figs = re.findall(r'<figure class="panel" data-run="(\d+)" data-panel="(\w+)">(.*?)</figure>', dom, re.S)
keys = [(r, p) for r, p, _ in figs]
one_svg = all(body.count("<svg") == 1 and 'class="chart"' in body for _, _, body in figs)
per_run = {r for r, p in keys if p == "mag"}
ok = len(figs) == want and len(set(keys)) == len(keys) and one_svg and len(per_run) == runs
print(f"{len(figs)} panels (want {want}), {len(set(keys))} distinct, one svg each: {one_svg}, "
      f"magnitude charts for {len(per_run)} of {runs} runs")
sys.exit(0 if ok else 1)
EOF
t $? "the DOM holds one SVG chart per run and panel: $(cat "$tmp/dom.out")"
grep -q '<polyline class="curve"' "$tmp/dom.html" && grep -q '<circle' "$tmp/dom.html"
t $? "charts carry model curves and measured points"

# the net log of a load: a control page that does fetch proves the check can fail
printf '<html><body><img src="http://mountlab.invalid/x.png"></body></html>\n' >"$tmp/control.html"
chrome --log-net-log="$tmp/control.json" --dump-dom "file://$tmp/control.html" >/dev/null
out=$(python3 "$helpers/netlog_check.py" "$tmp/control.json"); rc=$?
[ $rc -eq 1 ] && echo "$out" | grep -q mountlab.invalid
t $? "the net-log check catches a page that fetches (control: $out)"
chrome --log-net-log="$tmp/net.json" --window-size=1000,1400 --screenshot="$tmp/shot.png" \
    "file://$tmp/r2.html" >/dev/null
out=$(python3 "$helpers/netlog_check.py" "$tmp/net.json"); rc=$?
t $rc "the report asks the network for nothing while it loads" "$out"
out=$(python3 "$helpers/png_check.py" "$tmp/shot.png" 1000 1400); rc=$?
t $rc "--screenshot is a non-blank 1000x1400 PNG ($out)"

# printing: the layout fits the printable width of A4, the narrower paper
# (210 mm - 2 x 14 mm margins = 688 CSS px), measured by a script the test
# adds to a copy (the report itself has none); and the page prints to PDF on
# Letter (Chromium's default) and on A4
sed 's|</body>|<script>document.body.setAttribute("data-width", document.documentElement.scrollWidth)</script></body>|' \
    "$tmp/r2.html" >"$tmp/width.html"
w=$(chrome --hide-scrollbars --window-size=688,1000 --dump-dom "file://$tmp/width.html" | sed -n 's/.*data-width="\([0-9]*\)".*/\1/p')
[ -n "$w" ] && [ "$w" -le 688 ]; t $? "the report fits A4's printable width: $w <= 688 px"
sed 's|</style>|@page{size:A4}</style>|' "$tmp/r2.html" >"$tmp/a4.html"
chrome --no-pdf-header-footer --print-to-pdf="$tmp/letter.pdf" "file://$tmp/r2.html" >/dev/null
chrome --no-pdf-header-footer --print-to-pdf="$tmp/a4.pdf" "file://$tmp/a4.html" >/dev/null
python3 - "$tmp/letter.pdf" "$tmp/a4.pdf" >"$tmp/pdf.out" <<'EOF'
import re, sys
out = []
for path, want in zip(sys.argv[1:], ((612, 792), (595, 842))):
    d = open(path, "rb").read()
    pages = len(re.findall(rb"/Type\s*/Page[^s]", d))
    boxes = {tuple(round(float(v)) for v in b.split()[2:]) for b in re.findall(rb"/MediaBox\s*\[([^\]]*)\]", d)}
    assert boxes == {want} and pages >= 5, (path, boxes, pages)
    out.append(f"{pages} pages of {want[0]}x{want[1]} pt")
print(", ".join(out))
EOF
t $? "prints to PDF on Letter and on A4 ($(cat "$tmp/pdf.out"))"

# identification and diagnosis sections render what is stored
grep -q '<section id="identification">' "$tmp/r1.html" && grep -q '<td>K_r</td>' "$tmp/r1.html"
t $? "report 1 shows the stored identification with its parameters"
verdict=$(sqlite3 "$db" "SELECT json_extract(body, '$.verdict') FROM reports WHERE session_id = 2 AND kind = 'diagnose'")
grep -q "verdict: <b>$verdict</b>" "$tmp/r2.html"
t $? "report 2 shows the stored verdict ($verdict)"

# ---- results export: round trip through import
ml export 1 --results "$tmp/r1.csv"; t $? "export 1 --results r1.csv exits 0"
python3 "$helpers/results_check.py" "$bin" "$db" "$tmp/r1.csv" "$data/nominal.csv.gz" >"$tmp/rc.out"; rc=$?
while read -r line; do t "$(case $line in ok*) echo 0;; *) echo 1;; esac)" "results: ${line#*- }"; done <"$tmp/rc.out"
[ $rc -eq 0 ] || t 1 "results_check.py failed to run" "$(cat "$tmp/rc.out")"

ml export 1 --results "$tmp/r1.json" && ml export 1 --results "$tmp/r1b.out" --json
t $? "export --results FILE.json and --json exit 0"
python3 - "$tmp/r1.json" "$tmp/r1b.out" "$tmp/r1.csv" <<'EOF'
import csv, json, sys
a, b = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
rows = list(csv.DictReader(open(sys.argv[3])))
assert a == b and len(a["steps"]) == len(rows) == 144, "JSON by extension and by --json differ"
for j, c in zip(a["steps"], rows):
    for k, v in c.items():
        w = j[k]
        if v == "":
            assert w is None, (k, w)
        elif isinstance(w, (int, float)):
            assert float(v) == w, (k, v, w)
        else:
            assert v == w, (k, v, w)
EOF
t $? "the JSON results hold the CSV's numbers exactly (nulls where CSV is empty)"

# a live session: the export repeats the store's own results
cat >"$tmp/live.txt" <<'EOF'
set settle 0.2
set dwell 0.2 4cycles
set bias 1
set amp 0.25
sweep stiffness 8 60 3 log
set osc 0.2
sweep actuator 8 60 2
EOF
ml --port sim run "$tmp/live.txt" >/dev/null 2>"$tmp/run.err"
t $? "a live run on the virtual rig (session 3)" "$(tail -3 "$tmp/run.err")"
ml export 3 --results "$tmp/r3.csv"; t $? "export 3 --results exits 0"
sqlite3 -csv "$db" "SELECT r.run_no, s.step_no, printf('%!.17g', x.tf_re), printf('%!.17g', x.tf_im),
                    printf('%!.17g', x.tf_se) FROM results x JOIN steps s ON s.id = x.step_id
                    JOIN runs r ON r.id = s.run_id WHERE r.session_id = 3 ORDER BY r.run_no, s.step_no" >"$tmp/store.csv"
awk -F, 'NR == FNR { re[$1","$2] = $3; im[$1","$2] = $4; se[$1","$2] = $5; n++; next }
         FNR > 1 { k = $2","$3; m++; if (!(k in re) || $10 != "stored" || re[k] + 0 != $11 + 0 ||
                   im[k] + 0 != $12 + 0 || se[k] + 0 != $13 + 0) bad++ }
         END { exit !(n == 5 && m == 5 && !bad) }' "$tmp/store.csv" "$tmp/r3.csv"
t $? "live session: re, im, se equal the store's results table (sqlite3) for all 5 steps"

# ---- UFF dataset 58
ml export 2 --uff "$tmp/r2.uff"; t $? "export 2 --uff FILE exits 0"
python3 "$helpers/uff58_read.py" "$tmp/r2.uff" >"$tmp/uff.json" 2>"$tmp/uff.err"
t $? "an independent dataset 58 reader reads it (80 columns, fixed fields)" "$(cat "$tmp/uff.err")"
python3 - "$tmp/uff.json" "$tmp/r2.csv" >"$tmp/uff.out" <<'EOF'
import csv, json, math, sys
recs = json.load(open(sys.argv[1]))
rows = list(csv.DictReader(open(sys.argv[2])))
runs = {}
for r in rows:
    runs.setdefault(int(r["run"]), []).append(r)
def within(v, ref, digits):
    # Ew.d keeps d significant digits: half a unit in the last place of 0.ddd..d x 10^e
    if ref == 0:
        return v == 0
    e = math.floor(math.log10(abs(ref))) + 1
    return abs(v - ref) <= 0.5 * 10 ** (e - digits) * (1 + 1e-9)
assert len(recs) == len(runs), f"{len(recs)} records for {len(runs)} runs"
for rec in recs:
    rs = runs[rec["func_id"]]
    t = rs[0]["test"]
    assert rec["func_type"] == 4 and rec["ord_type"] == 6 and rec["spacing"] == 0 and rec["n"] == len(rs), rec
    assert rec["axes"][0]["type"] == 18 and rec["axes"][0]["units"] == "Hz"
    ids = " | ".join(rec["id"])
    for want in ("session 2", f"run {rec['func_id']}", t, f"bias {float(rs[0]['bias_a']):g} A"):
        assert want in ids, (want, ids)
    for (x, (re_, im_)), r in zip(zip(rec["x"], rec["y"]), rs):
        assert within(x, float(r["freq_hz"]), 5), (x, r["freq_hz"])
        assert within(re_, float(r["re"]), 12) and within(im_, float(r["im"]), 12), (re_, im_, r["re"], r["im"])
print(f"{len(recs)} records, {sum(r['n'] for r in recs)} points")
EOF
t $? "UFF: one FRF record per run, ID lines name session/run/test/bias, values equal within printed precision ($(cat "$tmp/uff.out"))"

# ---- the console: `:report ID` and the review page's `p` key write the
# report of the session in view to session-N.html and say where
sock=report$$
. "$(cd "$(dirname "$0")" && pwd)/helpers/tmux.sh"
trap 'tmux_kill; rm -rf "$tmp"' EXIT
mkdir -p "$tmp/con"
# wait_screen PATTERN: up to 15 s for the console's screen to show PATTERN
wait_screen() { wait_for con "$1" 15; }
T new-session -d -s con -x 120 -y 30 "cd $tmp/con && LANG=C.UTF-8 '$bin' --db '$db' 2>'$tmp/con.err'; sleep 30"
wait_screen "LINK UP"
T send-keys -t con ":"; T send-keys -t con -l "report 2"; T send-keys -t con Enter
wait_screen "report of session 2 written to $tmp/con/session-2.html" && grep -q "Session 2: test report" "$tmp/con/session-2.html"
t $? "console :report 2 writes session-2.html and says where" "$(cat "$tmp/last")"
T send-keys -t con ":"; T send-keys -t con -l "review"; T send-keys -t con Enter; wait_screen "operator" >/dev/null
T send-keys -t con "p"
wait_screen "report of session 1 written to $tmp/con/session-1.html" && grep -q "Session 1: test report" "$tmp/con/session-1.html"
t $? "console review page: p writes the selected session's report" "$(cat "$tmp/last")"
T send-keys -t con ":"; T send-keys -t con -l "report 99"; T send-keys -t con Enter
wait_screen "report: no session 99" && [ ! -e "$tmp/con/session-99.html" ]
t $? "console :report of an unknown session says why and writes nothing" "$(cat "$tmp/last")"
tmux_kill

# ---- bad input: the reason, the status, and no file
sqlite3 "$db" "INSERT INTO sessions(started, operator) VALUES(strftime('%s','now'), 'nobody')"
empty=$(sqlite3 "$db" "SELECT max(id) FROM sessions")
for args in "report 99 -o $tmp/x.html" "export 99 --results $tmp/x.csv" "export 99 --uff $tmp/x.uff"; do
    # shellcheck disable=SC2086
    ml $args 2>"$tmp/err"; rc=$?
    [ $rc -eq 2 ] && grep -qi "99" "$tmp/err" && [ -z "$(ls "$tmp" | grep '^x\.')" ]
    t $? "$(echo "$args" | cut -d' ' -f1-2): unknown session exits 2 with the reason, no file ($rc: $(cat "$tmp/err"))"
done
for args in "report $empty -o $tmp/x.html" "export $empty --results $tmp/x.csv" "export $empty --uff $tmp/x.uff"; do
    # shellcheck disable=SC2086
    ml $args 2>"$tmp/err"; rc=$?
    [ $rc -eq 2 ] && grep -q "no steps" "$tmp/err" && [ -z "$(ls "$tmp" | grep '^x\.')" ]
    t $? "$(echo "$args" | cut -d' ' -f1-2): a session with no steps exits 2 with the reason, no file ($rc: $(cat "$tmp/err"))"
done
# leftovers: a temporary file sits beside its target, "<path>.tmp<pid>"
left() { ls -a "$(dirname "$1")" 2>/dev/null | grep -F "$(basename "$1").tmp"; }
for out in "$tmp/nodir/r.html" "$tmp/adir"; do
    mkdir -p "$tmp/adir"
    ml report 2 -o "$out" 2>"$tmp/err"; rc=$?
    [ $rc -eq 1 ] && grep -q "$out" "$tmp/err" && [ -z "$(left "$out")" ] && [ ! -e "$tmp/nodir" ]
    t $? "report to an unwritable path ($out) exits 1 with the reason, no temporary file left ($(cat "$tmp/err"))"
    ml export 2 --uff "$out" 2>"$tmp/err"; rc=$?
    [ $rc -eq 1 ] && [ -z "$(left "$out")" ]
    t $? "export --uff to an unwritable path ($out) exits 1, no temporary file left ($(cat "$tmp/err"))"
done
"$bin" --db "$tmp/none.db" report 1 -o "$tmp/x.html" 2>"$tmp/err"; rc=$?
[ $rc -eq 2 ] && grep -q "no session 1" "$tmp/err" && [ ! -e "$tmp/none.db" ] && [ ! -e "$tmp/x.html" ]
t $? "a store that does not exist: no session, exit 2, and no store created ($rc: $(cat "$tmp/err"))"
ml export 2 --results "$tmp/y.csv" --uff "$tmp/y.uff" 2>/dev/null; rc=$?
[ $rc -eq 2 ] && [ ! -e "$tmp/y.csv" ] && [ ! -e "$tmp/y.uff" ]
t $? "export refuses two formats at once with exit 2"
ml report 2>/dev/null; [ $? -eq 2 ]; t $? "report without a session exits 2"

exit $bad
