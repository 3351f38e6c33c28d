#!/usr/bin/env python3
"""png_check.py FILE W H - check a PNG screenshot without any imaging
library: its size is W x H and it is not blank (several colours, and a
share of its pixels not the background).  Decodes the PNG itself (zlib and
the five scanline filters of the PNG specification).  Exit 0 if so; 1 with
the reason otherwise."""
import struct
import sys
import zlib


def pixels(path):
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG file")
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    if w is None or depth != 8 or ctype not in (2, 6) or interlace:
        raise ValueError("expected an 8-bit RGB or RGBA, non-interlaced PNG")
    bpp = 3 if ctype == 2 else 4
    raw, stride = zlib.decompress(idat), w * bpp
    prev, rows, p = bytearray(stride), [], 0
    for _ in range(h):
        f, line = raw[p], bytearray(raw[p + 1:p + 1 + stride])
        p += 1 + stride
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b, c = prev[i], prev[i - bpp] if i >= bpp else 0
            if f == 1: line[i] = (line[i] + a) & 255
            elif f == 2: line[i] = (line[i] + b) & 255
            elif f == 3: line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                pr = a if pa <= pb and pa <= pc else b if pb <= pc else c
                line[i] = (line[i] + pr) & 255
        rows.append(bytes(line))
        prev = line
    return w, h, bpp, rows


def main():
    path, W, H = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    w, h, bpp, rows = pixels(path)
    if (w, h) != (W, H):
        print(f"png_check: {path} is {w}x{h}, expected {W}x{H}")
        return 1
    counts = {}
    for r in rows[::4]:
        for i in range(0, len(r), bpp * 4):
            k = r[i:i + 3]
            counts[k] = counts.get(k, 0) + 1
    total = sum(counts.values())
    bg = max(counts.values())
    if len(counts) < 8 or (total - bg) < 0.01 * total:
        print(f"png_check: {path} looks blank: {len(counts)} colours, {100 * (total - bg) / total:.2f}% "
              "not background")
        return 1
    print(f"png_check: {w}x{h}, {len(counts)} colours, {100 * (total - bg) / total:.1f}% not background")
    return 0


if __name__ == "__main__":
    sys.exit(main())
