"""framing.py - the rig protocol's framing, written from docs/protocol.md
alone ("Frames"), for the Python peers of the tests: tests/hostile_rig.py
(a rig) and tests/fw_console.py (a console).  Not from the C code, so each
peer is also a check that the document is enough to build one.

    frame = COBS(raw) 0x00
    raw   = id:u8  seq:u16  payload  crc:u32     (little-endian)

CRC-32C (Castagnoli, reflected 0x82F63B78, init and final xor 0xFFFFFFFF)
over id, seq and payload.  A receiver discards a run longer than
PROTO_MAX_WIRE (272) bytes up to the next delimiter, and ignores empty
frames.

    from framing import frame, Decoder
    os.write(fd, frame(HELLO, seq, struct.pack("<H", 1)))
    dec = Decoder()
    for fid, seq, payload in dec.push(os.read(fd, 4096)): ...
"""
import struct

PROTO_MAX_WIRE = 272  # the largest frame on the wire, delimiter included


def _crc_table():
    t = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        t.append(c)
    return t


CRC_T = _crc_table()


def crc32c(data):
    c = 0xFFFFFFFF
    for b in data:
        c = CRC_T[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


assert crc32c(b"123456789") == 0xE3069283  # the check value docs/protocol.md gives


def cobs_encode(data):
    """COBS of data: no 0x00 in the result (the delimiter is not added)."""
    out, block = bytearray(), bytearray()
    for b in data:
        if b == 0:
            out += bytes([len(block) + 1]) + block
            block = bytearray()
        else:
            block.append(b)
            if len(block) == 254:
                out += bytes([255]) + block
                block = bytearray()
    out += bytes([len(block) + 1]) + block
    return bytes(out)


def cobs_decode(data):
    """The bytes COBS-encoded in data, or None when data is not COBS."""
    out, i = bytearray(), 0
    while i < len(data):
        code = data[i]
        if code == 0 or i + code > len(data):
            return None
        out += data[i + 1:i + code]
        i += code
        if code < 255 and i < len(data):
            out.append(0)
    return bytes(out)


def raw_frame(fid, seq, payload):
    """id, seq and payload with their CRC: what COBS encodes."""
    raw = struct.pack("<BH", fid, seq & 0xFFFF) + payload
    return raw + struct.pack("<I", crc32c(raw))


def frame(fid, seq, payload):
    """The frame on the wire, delimiter included."""
    return cobs_encode(raw_frame(fid, seq, payload)) + b"\0"


def parse_raw(raw):
    """(id, seq, payload) of a decoded raw frame, or None when it is too
    short or its CRC is wrong."""
    if raw is None or len(raw) < 7:
        return None
    body, crc = raw[:-4], struct.unpack("<I", raw[-4:])[0]
    if crc32c(body) != crc:
        return None
    return body[0], struct.unpack("<H", body[1:3])[0], body[3:]


class Decoder:
    """Bytes in, good frames out: push(data) yields (id, seq, payload) for
    each frame completed by data; bad ones (COBS, size, CRC) are counted in
    self.bad and skipped."""

    def __init__(self):
        self.buf = bytearray()
        self.over = False  # the run has passed PROTO_MAX_WIRE: wait for a delimiter
        self.bad = 0

    def push(self, data):
        for b in data:
            if b != 0:
                if len(self.buf) < PROTO_MAX_WIRE - 1:
                    self.buf.append(b)
                else:
                    self.over = True
                continue
            chunk, over = bytes(self.buf), self.over
            self.buf.clear()
            self.over = False
            if not chunk:
                continue  # an empty frame: a flush
            f = None if over else parse_raw(cobs_decode(chunk))
            if f is None:
                self.bad += 1
                continue
            yield f
