#!/usr/bin/env python3
"""uff58_read.py FILE - read a Universal File Format file of dataset 58
records, written for the tests from the published description of dataset 58
(SDRC / UC-SDRL, "Function at Nodal DOF"), not from mountlab's writer.

Reads by fixed columns, as a Fortran READ would:
  delimiter "    -1" (I6), dataset number "    58" (I6),
  records 1-5   ID lines (80A1),
  record 6      2(I5,I10),2(1X,10A1,I10,I4),
  record 7      3I10,3E13.5,
  records 8-11  I10,3I5,2(1X,20A1),
  record 12     by the ordinate type and spacing of record 7 (cases 1-8),
  delimiter "    -1".
Fails (exit 1, with the line number) on anything else, including a line
longer than 80 columns.  Prints the records as JSON on stdout."""
import json
import sys


class Bad(Exception):
    pass


def fields(line, widths, lineno):
    out, pos = [], 0
    for w in widths:
        out.append(line[pos:pos + w])
        pos += w
    return out


def fint(s, lineno):
    s = s.strip()
    try:
        return int(s)
    except ValueError:
        raise Bad(f"line {lineno}: '{s}' is not an integer field")


def freal(s, lineno):
    t = s.strip().upper().replace("D", "E")
    if not t:
        raise Bad(f"line {lineno}: empty real field")
    # Fortran drops the E for three-digit exponents: 0.12345+100
    if "E" not in t and ("+" in t[1:] or "-" in t[1:]):
        k = max(t.rfind("+"), t.rfind("-"))
        t = t[:k] + "E" + t[k:]
    try:
        return float(t)
    except ValueError:
        raise Bad(f"line {lineno}: '{s}' is not a real field")


def axis(line, lineno):
    f = fields(line.ljust(67), [10, 5, 5, 5, 1, 20, 1, 20], lineno)
    if f[4] != " " or f[6] != " ":
        raise Bad(f"line {lineno}: record 8-11 separators are not blank")
    return {"type": fint(f[0], lineno), "len_exp": fint(f[1], lineno), "force_exp": fint(f[2], lineno),
            "temp_exp": fint(f[3], lineno), "label": f[5].strip(), "units": f[7].strip()}


def read(path):
    lines = open(path, encoding="ascii").read().split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    for i, l in enumerate(lines):
        if len(l) > 80:
            raise Bad(f"line {i + 1}: {len(l)} columns (records are 80 columns at most)")
    recs, i = [], 0
    while i < len(lines):
        if lines[i] != "    -1":
            raise Bad(f"line {i + 1}: expected the delimiter '    -1', got '{lines[i]}'")
        if i + 1 >= len(lines) or lines[i + 1][:6] != "    58" or lines[i + 1][6:].strip():
            raise Bad(f"line {i + 2}: expected dataset number '    58'")
        i += 2
        r = {"id": []}
        for k in range(5):
            if not lines[i].strip():
                raise Bad(f"line {i + 1}: ID line {k + 1} is blank (must be NONE at least)")
            r["id"].append(lines[i].rstrip())
            i += 1
        f = fields(lines[i].ljust(80), [5, 10, 5, 10, 1, 10, 10, 4, 1, 10, 10, 4], i + 1)
        if f[4] != " " or f[8] != " ":
            raise Bad(f"line {i + 1}: record 6 separators are not blank")
        r["func_type"], r["func_id"] = fint(f[0], i + 1), fint(f[1], i + 1)
        r["version"], r["load_case"] = fint(f[2], i + 1), fint(f[3], i + 1)
        r["resp"] = [f[5].strip(), fint(f[6], i + 1), fint(f[7], i + 1)]
        r["ref"] = [f[9].strip(), fint(f[10], i + 1), fint(f[11], i + 1)]
        i += 1
        f = fields(lines[i].ljust(69), [10, 10, 10, 13, 13, 13], i + 1)
        r["ord_type"], r["n"], r["spacing"] = fint(f[0], i + 1), fint(f[1], i + 1), fint(f[2], i + 1)
        r["xmin"], r["dx"], r["z"] = freal(f[3], i + 1), freal(f[4], i + 1), freal(f[5], i + 1)
        i += 1
        r["axes"] = []
        for k in range(4):
            r["axes"].append(axis(lines[i], i + 1))
            i += 1
        cplx = r["ord_type"] in (5, 6)
        double = r["ord_type"] in (4, 6)
        if r["ord_type"] not in (2, 4, 5, 6) or r["spacing"] not in (0, 1):
            raise Bad(f"record 7: ordinate type {r['ord_type']} / spacing {r['spacing']} unknown")
        # per value: widths of (x), then y parts, per line: how many values
        if not double:
            per_line, vals = 6, []          # 6E13.5 in every single precision case
            want = r["n"] * ((2 if cplx else 1) + (1 if r["spacing"] == 0 else 0))
            while len(vals) < want:
                l = lines[i]
                for k in range(0, len(l), 13):
                    vals.append(freal(l[k:k + 13], i + 1))
                i += 1
            step = len(vals) // r["n"]
            pts = [vals[k * step:(k + 1) * step] for k in range(r["n"])]
        else:
            pts = []
            while len(pts) < r["n"]:
                l, ln = lines[i], i + 1
                if r["spacing"] == 0 and cplx:      # case 8: E13.5,2E20.12
                    pts.append([freal(l[0:13], ln), freal(l[13:33], ln), freal(l[33:53], ln)])
                elif r["spacing"] == 0:              # case 6: 2(E13.5,E20.12)
                    for k in range(0, len(l), 33):
                        pts.append([freal(l[k:k + 13], ln), freal(l[k + 13:k + 33], ln)])
                else:                                # cases 5, 7: 4E20.12
                    v = [freal(l[k:k + 20], ln) for k in range(0, len(l), 20)]
                    s = 2 if cplx else 1
                    pts += [v[k:k + s] for k in range(0, len(v), s)]
                i += 1
        x, y = [], []
        for k, p in enumerate(pts[:r["n"]]):
            if r["spacing"] == 0:
                x.append(p[0])
                p = p[1:]
            else:
                x.append(r["xmin"] + k * r["dx"])
            y.append([p[0], p[1]] if cplx else [p[0], 0.0])
        r["x"], r["y"] = x, y
        if i >= len(lines) or lines[i] != "    -1":
            raise Bad(f"line {i + 1}: expected the closing delimiter '    -1'")
        i += 1
        recs.append(r)
    return recs


if __name__ == "__main__":
    try:
        json.dump(read(sys.argv[1]), sys.stdout)
    except (Bad, IndexError, UnicodeDecodeError) as e:
        print(f"uff58_read: {sys.argv[1]}: {e}", file=sys.stderr)
        sys.exit(1)
