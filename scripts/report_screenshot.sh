#!/bin/sh
# report_screenshot.sh - regenerate docs/report-screenshot.png, the committed
# picture of a test report (issue 16), from the real program and a real
# browser: the eddy_lag example sweep of tests/data imported into a scratch
# store, diagnosed, reported, and the page rendered by headless Chromium.
#
#   make mountlab && scripts/report_screenshot.sh [path/to/mountlab]
#
# Look at the new picture (and `git diff --stat docs/`) before committing
# it: it is how the report looks to whoever receives one.
set -eu
here=$(cd "$(dirname "$0")/.." && pwd)
bin=${1:-$here/mountlab}
out=$here/docs/report-screenshot.png
tmp=$(mktemp -d /tmp/report_screenshot.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
"$bin" --db "$tmp/s.db" import "$here/tests/data/eddy_lag.csv.gz" --operator "example" \
    --note "eddy_lag example sweep (tests/data)" >/dev/null
"$bin" --db "$tmp/s.db" diagnose 1 >/dev/null
"$bin" --db "$tmp/s.db" report 1 -o "$tmp/report.html" 2>/dev/null
chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$tmp/profile" --host-resolver-rules="MAP * ~NOTFOUND" \
    --hide-scrollbars --window-size=800,1800 --screenshot="$out" "file://$tmp/report.html" 2>/dev/null
python3 "$here/tests/helpers/png_check.py" "$out" 800 1800
echo "written $out"
