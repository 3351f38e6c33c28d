#!/usr/bin/env python3
"""results_check.py MOUNTLAB DB RESULTS.csv RAW.csv.gz - check `export
--results` of a session imported from RAW against things it did not make:

  - one row per step of RAW, set-points equal to RAW's;
  - the measured transfer function equal to a least-squares sine fit done
    here, independently, on RAW's samples (offset + fundamental per
    channel, ratio of output over input phasors, phasor convention of
    docs/analysis.md: Y sin(wt + phi) -> Y e^{j phi}), within 0.25 of the
    exported standard error (the export fits harmonics 2-5 too);
  - the model columns equal to `mountlab model TEST --freq F --bias B --amp A
    --csv` at the same set-points, to 1e-9 relative.
Prints one line per check ("ok ..." / "not ok ...")."""
import cmath
import csv
import gzip
import math
import subprocess
import sys
from collections import OrderedDict


def solve3(a, b):
    # Gaussian elimination with partial pivoting on a 3x3 system
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for c in range(3):
        p = max(range(c, 3), key=lambda r: abs(m[r][c]))
        m[c], m[p] = m[p], m[c]
        for r in range(c + 1, 3):
            f = m[r][c] / m[c][c]
            for k in range(c, 4):
                m[r][k] -= f * m[c][k]
    x = [0.0] * 3
    for r in (2, 1, 0):
        x[r] = (m[r][3] - sum(m[r][k] * x[k] for k in range(r + 1, 3))) / m[r][r]
    return x


def phasor(t, y, f):
    w = 2 * math.pi * f
    rows = [(1.0, math.sin(w * ti), math.cos(w * ti)) for ti in t]
    ata = [[sum(r[i] * r[j] for r in rows) for j in range(3)] for i in range(3)]
    aty = [sum(r[i] * yi for r, yi in zip(rows, y)) for i in range(3)]
    c0, s, c = solve3(ata, aty)
    return complex(s, c)   # s sin + c cos = Y sin(wt + phi), Y e^{j phi} = s + j c


def main():
    mountlab, db, results, raw = sys.argv[1:5]
    steps = OrderedDict()
    with gzip.open(raw, "rt") as f:
        rd = csv.reader(l for l in f if not l.startswith("#"))
        hdr = next(rd)
        ix = {k: i for i, k in enumerate(hdr)}
        for r in rd:
            key = (int(r[ix["run"]]), int(r[ix["step"]]))
            s = steps.setdefault(key, {"test": r[ix["test"]], "sp": [float(r[ix[k]]) for k in
                                       ("freq_hz", "bias_a", "osc_a", "disp_amp_mm")], "t": [], "i": [], "x": [], "F": []})
            s["t"].append(float(r[ix["t_s"]]))
            s["i"].append(float(r[ix["current_a"]]))
            s["x"].append(float(r[ix["displacement_mm"]]))
            s["F"].append(float(r[ix["force_n"]]))
    rows = list(csv.DictReader(open(results)))
    bad = 0

    def check(cond, what):
        nonlocal bad
        print(("ok - " if cond else "not ok - ") + what)
        bad |= not cond

    check(len(rows) == len(steps), f"{len(rows)} rows for {len(steps)} steps")
    sp_ok, worst, worst_at = True, 0.0, None
    for r in rows:
        s = steps.get((int(r["run"]), int(r["step"])))
        if s is None or s["test"] != r["test"]:
            sp_ok = False
            continue
        if [float(r[k]) for k in ("freq_hz", "bias_a", "osc_a", "amp_mm")] != s["sp"]:
            sp_ok = False
        inp = s["x"] if s["test"] in ("stiffness", "tuning") else s["i"]
        h = phasor(s["t"], s["F"], s["sp"][0]) / phasor(s["t"], inp, s["sp"][0])
        d = abs(h - complex(float(r["re"]), float(r["im"]))) / float(r["se"])
        if d > worst:
            worst, worst_at = d, (r["run"], r["step"])
    check(sp_ok, "set-points and tests equal the raw CSV's, step by step")
    check(worst < 0.25, f"measured F/X, F/I equal an independent sine fit: worst {worst:.3f} se at run/step {worst_at}")
    runs = OrderedDict()
    for r in rows:
        runs.setdefault(r["run"], []).append(r)
    mworst = 0.0
    for run, rs in runs.items():
        test = rs[0]["test"]
        amp = rs[0]["amp_mm"] if test in ("stiffness", "tuning") else rs[0]["osc_a"]
        out = subprocess.run([mountlab, "model", test, "--freq", ",".join(r["freq_hz"] for r in rs),
                              "--bias", rs[0]["bias_a"], "--amp", amp, "--csv"], capture_output=True, text=True)
        pred = list(csv.DictReader(out.stdout.splitlines()))
        if out.returncode != 0 or len(pred) != len(rs):
            check(False, f"mountlab model for run {run}: {out.stderr.strip()}")
            continue
        for r, p in zip(rs, pred):
            a, b = complex(float(r["model_re"]), float(r["model_im"])), complex(float(p["re"]), float(p["im"]))
            mworst = max(mworst, abs(a - b) / abs(b))
    check(mworst < 1e-9, f"model columns equal `mountlab model` at the same set-points (worst relative {mworst:.2e})")
    return bad


if __name__ == "__main__":
    sys.exit(main())
