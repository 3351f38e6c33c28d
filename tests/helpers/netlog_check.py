#!/usr/bin/env python3
"""netlog_check.py NETLOG.json - list what a page opened from disk asked the
network for, from a Chromium net log (--log-net-log).  A request counts as
the page's when its URL_REQUEST_START_JOB event carries the page's
network isolation key (a file:// site); the browser's own background
requests (update checks, account probes) carry none and are left out.
Prints each such URL; exit 1 if there is any, 0 if none."""
import json
import sys

d = json.load(open(sys.argv[1]))
names = {v: k for k, v in d["constants"]["logEventTypes"].items()}
urls = set()
for ev in d.get("events", []):
    if names.get(ev.get("type")) != "URL_REQUEST_START_JOB":
        continue
    p = ev.get("params", {})
    url = p.get("url", "")
    if "file://" in p.get("network_isolation_key", "") and not url.startswith(("file:", "data:")):
        urls.add(url)
for u in sorted(urls):
    print(u)
sys.exit(1 if urls else 0)
