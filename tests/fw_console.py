#!/usr/bin/env python3
"""fw_console.py PORT SCENARIO - a console written from docs/protocol.md alone
(COBS, CRC-32C, the message table), driving a rig over its pty to check the
rig-side rules the real console cannot provoke: power-on safety, the
watchdog, interlocks and their FAULT values, SET_FREQ 0, and a hostile
console (garbage, floods, stale and repeated seq numbers, out-of-range and
non-finite set-points) that must never drive the coil outside its limits.

Prints TAP-like "ok N - what" / "not ok N - what" lines; exit 1 on any
failure.  Every wait is bounded (no assertion depends on timing: the rig's
own sample index is the clock).  Used by tests/e2e_firmware.sh.
"""
import math
import os
import random
import select
import struct
import sys
import termios
import time
import tty

HELLO, DESCRIPTOR, HEARTBEAT, ACK, SAMPLES, FAULT = 1, 2, 3, 4, 5, 6
SET_TEST, SET_BIAS, SET_OSC, SET_FREQ, SET_SHAKER, SET_SOS, STREAM, ZERO, SAFE = range(0x10, 0x19)
F_WATCHDOG, F_CLAMP, F_INTERLOCK, F_TRAVEL, F_OVERRUN = 1, 2, 3, 4, 5
HB_STREAMING, HB_DRIVE, HB_TRIPPED = 1, 2, 4


sys.dont_write_bytecode = True  # no __pycache__ left in the tree
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), 'helpers'))
from framing import Decoder, cobs_encode, crc32c, frame  # noqa: E402  (docs/protocol.md's framing)


class Rig:
    def __init__(self, port):
        self.fd = os.open(port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd)
        self.seq = 0
        self.tag = 100
        self.dec = Decoder()
        self.frames = []
        self.desc = None
        self.scale = [4 / 32767, 2.5 / 32767, 500 / 32767, 500 / 32767]
        self.chscale = self.scale + [self.scale[2]]  # until the DESCRIPTOR says
        self.samples = []  # (index, [physical x4])
        self.acks = {}
        self.faults = []
        self.hbs = []

    def send_raw(self, fid, payload, seq=None):
        if seq is None:
            seq = self.seq
            self.seq = (self.seq + 1) & 0xFFFF
        self.write(frame(fid, seq, payload))
        return seq

    def write(self, data):
        end = time.time() + 2
        while data and time.time() < end:
            try:
                n = os.write(self.fd, data)
                data = data[n:]
            except BlockingIOError:
                self.pump(0.005)

    def hello(self):
        self.desc = None
        self.send_raw(HELLO, struct.pack('<H', 1))

    def cmd(self, fid, value=None, tag=None, seq=None):
        if tag is None:
            self.tag = (self.tag + 1) & 0xFFFF
            tag = self.tag
        p = struct.pack('<H', tag)
        if fid in (SET_TEST, STREAM):
            p += struct.pack('<B', int(value))
        elif fid in (SET_BIAS, SET_OSC, SET_FREQ, SET_SHAKER):
            p += struct.pack('<d', value)
        elif fid == SET_SOS:
            nsec, gain, b, a = value
            p += struct.pack('<Bd', nsec, gain)
            for k in range(3):
                for j in range(3):
                    p += struct.pack('<dd', b[k][j] if k < nsec else 0.0, a[k][j] if k < nsec else 0.0)
        self.send_raw(fid, p, seq)
        return tag

    def heartbeat(self):
        self.send_raw(HEARTBEAT, struct.pack('<IBBHI', 0, 0, 0, 0, 0))

    def on_frame(self, fid, p):
        if fid == DESCRIPTOR and len(p) == 99:
            self.desc = struct.unpack('<HBBBBBI16s4d5d', p)
            self.scale = list(self.desc[8:12])
            # channels: current, displacement, force, then acceleration (caps 0x01) and the
            # engine force F_e on the force scale (caps 0x08, issue 24; docs/protocol.md)
            caps = self.desc[4]
            self.chscale = self.scale[:3] + ([self.scale[3]] if caps & 0x01 else []) + \
                ([self.scale[2]] if caps & 0x08 else [])
        elif fid == HEARTBEAT and len(p) == 12:
            self.hbs.append(struct.unpack('<IBBHI', p))
        elif fid == ACK and len(p) == 16:
            tag, cmd, st, idx, detail = struct.unpack('<HBBId', p)
            self.acks.setdefault(tag, []).append((cmd, st, idx, detail))
        elif fid == FAULT and len(p) == 24:
            self.faults.append(struct.unpack('<BBHIdd', p))
        elif fid == SAMPLES and len(p) >= 6:
            first, count, nch = struct.unpack('<IBB', p[:6])
            v = struct.unpack('<%dh' % (count * nch), p[6:6 + 2 * count * nch])
            for k in range(count):
                self.samples.append((first + k, [v[k * nch + c] * self.chscale[c] for c in range(nch)]))

    def pump(self, seconds):
        end = time.time() + seconds
        while True:
            left = end - time.time()
            if left <= 0:
                return
            r, _, _ = select.select([self.fd], [], [], left)
            if not r:
                continue
            try:
                data = os.read(self.fd, 65536)
            except (BlockingIOError, OSError):
                continue
            for fid, _seq, p in self.dec.push(data):
                self.on_frame(fid, p)

    def wait(self, what, seconds=5.0):
        """Pump until what() is true or the bound passes; returns what()."""
        end = time.time() + seconds
        while not what() and time.time() < end:
            self.pump(0.02)
        return what()

    def ack(self, tag, seconds=3.0):
        self.wait(lambda: tag in self.acks, seconds)
        return self.acks.get(tag, [None])[-1]

    def connect(self):
        """Wait until the rig is heard (QEMU notices a pty's reader late),
        then HELLO until a DESCRIPTOR."""
        self.wait(lambda: self.hbs, 5)
        for _ in range(10):
            self.hello()
            if self.wait(lambda: self.desc is not None, 0.5):
                return True
        return False

    def alive(self, seconds):
        """Keep the watchdog fed while pumping for seconds."""
        end = time.time() + seconds
        while time.time() < end:
            self.heartbeat()
            self.pump(0.05)


n = 0
bad = 0


def check(what, cond):
    global n, bad
    n += 1
    print(('ok %d - %s' if cond else 'not ok %d - %s') % (n, what))
    sys.stdout.flush()
    if not cond:
        bad = 1


def scenario_poweron(r):
    """A freshly booted rig: commands before HELLO move nothing and start no stream."""
    check('the rig is heard (heartbeats) before any HELLO', r.wait(lambda: len(r.hbs) >= 2, 5))
    tags = [r.cmd(SET_TEST, 1), r.cmd(SET_BIAS, 1.0), r.cmd(SET_OSC, 0.4), r.cmd(SET_FREQ, 40), r.cmd(STREAM, 1)]
    r.pump(0.6)
    check('no command before HELLO is acknowledged', not any(t in r.acks for t in tags))
    check('no SAMPLES before HELLO', not r.samples)
    late = [h for h in r.hbs[-3:]]
    check('heartbeats say: not streaming, no drive (flags %s)' % [h[1] for h in late],
          late and all(not (h[1] & (HB_DRIVE | HB_STREAMING)) for h in late))
    # the FAULT frame itself went out before anyone listened (QEMU drops what
    # it writes to an unopened pty): the heartbeats carry it
    check('the watchdog is armed from boot: heartbeats say tripped, last fault WATCHDOG (%s)' %
          [(h[1], h[2]) for h in late], late and all(h[1] & HB_TRIPPED and h[2] == F_WATCHDOG for h in late))
    check('HELLO is answered with a DESCRIPTOR', r.connect())
    check('after HELLO the firmware names itself (%r)' % (r.desc[7].rstrip(b'\0') if r.desc else None),
          r.desc is not None and r.desc[7].startswith(b'mountlab-'))


def start_actuator(r, bias=1.0, osc=0.4, freq=40.0):
    for fid, v in ((SET_TEST, 1), (SET_BIAS, bias), (SET_OSC, osc), (SET_FREQ, freq), (STREAM, 1)):
        a = r.ack(r.cmd(fid, v))
        if not a or a[1] != 0:
            return False
    return True


def scenario_watchdog(r):
    check('connect', r.connect())
    check('actuator test at 1 A + 0.4 A, 40 Hz, streaming', start_actuator(r))
    r.alive(0.6)
    cur = [s[1][0] for s in r.samples]
    check('the coil oscillates while the console speaks (max %.3f A)' % max(cur or [0]), cur and max(cur) > 1.3)
    r.faults.clear()
    r.wait(lambda: any(f[0] == F_WATCHDOG and f[1] == 1 for f in r.faults), 3)
    wd = [f for f in r.faults if f[0] == F_WATCHDOG and f[1] == 1]
    check('silence: WATCHDOG raised (%s)' % (wd[:1],), bool(wd))
    if wd:
        f = wd[0]
        # the rig's own measure on its sample clock: the trip is within 0.5 s
        # of silence in the record itself (the host's clock says nothing here:
        # bytes wait in QEMU and the pty)
        check('its value is the silence measured, 0.3..0.35 s, against 0.3 s (%.4f / %.4f)' % (f[4], f[5]),
              0.3 <= f[4] <= 0.35 and f[5] == 0.3)
        r.pump(0.3)
        after = [s[1][0] for s in r.samples if s[0] > f[3] + 1]
        check('the coil is at zero after the trip (%d samples, max |i| %.4f A)' % (len(after), max(map(abs, after or [9]))),
              after and max(map(abs, after)) < 0.01)
    r.heartbeat()
    r.wait(lambda: any(f[0] == F_WATCHDOG and f[1] == 0 for f in r.faults), 2)
    check('the next frame heard clears it', any(f[0] == F_WATCHDOG and f[1] == 0 for f in r.faults))
    r.samples.clear()
    r.alive(0.4)
    cur = [s[1][0] for s in r.samples]
    check('and the drive stays off until commanded (max %.4f A)' % max(map(abs, cur or [9])),
          cur and max(map(abs, cur)) < 0.01)


def scenario_interlocks(r):
    check('connect', r.connect())
    check('actuator test at 1 A + 0.4 A, 40 Hz', start_actuator(r))
    cases = [  # (what, id, value, status, fault value, limit)
        ('oscillation not below the bias', SET_OSC, 1.2, 1, 1.2, 1.0),
        ('bias + oscillation vs the gap current', SET_BIAS, 1.7, 1, 2.1, 2.0),
        ('bias + oscillation vs the coil rating', SET_BIAS, 2.5, 2, 2.9, 2.6),
        ('frequency above 250 Hz', SET_FREQ, 300.0, 2, 300.0, 250.0),
        ('shaker beyond 2 mm', SET_SHAKER, 2.5, 2, 2.5, 2.0),
    ]
    for what, fid, v, st, fv, lim in cases:
        r.faults.clear()
        a = r.ack(r.cmd(fid, v))
        r.wait(lambda: any(f[0] == F_INTERLOCK for f in r.faults), 1)
        f = [x for x in r.faults if x[0] == F_INTERLOCK]
        check('%s: status %s, detail %s (want %d, %g)' % (what, a and a[1], a and a[3], st, lim),
              a is not None and a[1] == st and abs(a[3] - lim) < 1e-6)
        check('%s: FAULT INTERLOCK with the quantity compared %s (want %g / %g)' % (what, f[:1], fv, lim),
              bool(f) and abs(f[0][4] - fv) < 1e-6 and abs(f[0][5] - lim) < 1e-6)
    for what, fid, v in (('NaN bias', SET_BIAS, float('nan')), ('negative oscillation', SET_OSC, -0.1),
                         ('infinite frequency', SET_FREQ, float('inf'))):
        a = r.ack(r.cmd(fid, v))
        check('%s refused as a bad argument (status %s)' % (what, a and a[1]), a is not None and a[1] == 3)
    r.alive(0.3)
    r.samples.clear()
    a = r.ack(r.cmd(SET_FREQ, 0.0))
    check('SET_FREQ 0 with an oscillation is accepted and says what it stopped (detail %s A)' % (a and a[3]),
          a is not None and a[1] == 0 and abs(a[3] - 0.4) < 1e-6)
    r.alive(0.5)
    cur = [s[1][0] for s in r.samples if a and s[0] >= a[2]]  # from the ACK's first sample on
    mean = sum(cur) / len(cur) if cur else 0
    dev = max(abs(c - 1.0) for c in cur) if cur else 9
    check('after SET_FREQ 0 the coil carries the bias alone: mean %.4f A, max deviation %.4f A' % (mean, dev),
          cur and abs(mean - 1.0) < 0.002 and dev < 0.01)
    a = r.ack(r.cmd(SET_FREQ, 40.0))
    r.alive(0.3)
    cur = [s[1][0] for s in r.samples if a and s[0] >= a[2]]
    check('a new frequency resumes the oscillation (max %.3f A)' % max(cur or [0]), cur and max(cur) > 1.35)


def scenario_hostile(r, seed):
    rnd = random.Random(seed)
    check('connect', r.connect())
    check('actuator test streaming', start_actuator(r, 1.0, 0.3, 30))
    end = time.time() + 4
    sent = 0
    while time.time() < end:
        k = rnd.randrange(6)
        if k == 0:  # garbage, with and without delimiters
            r.write(bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 300))))
        elif k == 1:  # a flood of valid commands, no waiting
            for _ in range(rnd.randrange(5, 50)):
                # (no ZERO: a tare moves the displacement channel's zero, not the shaker)
                fid = rnd.choice([SET_BIAS, SET_OSC, SET_FREQ, SET_SHAKER, SET_TEST, STREAM, SAFE])
                v = rnd.choice([rnd.uniform(-3, 5), rnd.uniform(0, 2.6), 1e300, -0.0, float('nan'), float('inf'),
                                rnd.uniform(0, 400), 2.0, 2.6, 2.6000001])
                if fid in (SET_TEST, STREAM):
                    v = rnd.randrange(0, 6)
                r.cmd(fid, v)
                sent += 1
        elif k == 2:  # stale and repeated sequence numbers
            old = (r.seq - rnd.randrange(1, 2000)) & 0xFFFF
            r.cmd(rnd.choice([SET_BIAS, SET_OSC]), rnd.uniform(0, 2.6), seq=old)
        elif k == 3:  # a bit flipped in a good frame
            raw = bytearray(struct.pack('<BHHd', SET_BIAS, r.seq, 7, 2.5))
            raw += struct.pack('<I', crc32c(raw))
            raw[rnd.randrange(len(raw))] ^= 1 << rnd.randrange(8)
            r.write(cobs_encode(bytes(raw)) + b'\0')
            r.seq = (r.seq + 1) & 0xFFFF
        elif k == 4:  # a controller with absurd gain for the tuning test
            r.cmd(SET_SOS, (1, rnd.choice([1e3, -1e3, 1e30]), [[1, 0, 0]] * 3, [[1, 0, 0]] * 3))
        else:
            r.heartbeat()
        r.pump(0.01)
    r.alive(0.5)
    cur = [s[1][0] for s in r.samples]
    check('the firmware kept streaming through %d commands and garbage (%d samples)' % (sent, len(cur)),
          len(cur) > 1000)
    lo, hi = min(cur or [0]), max(cur or [0])
    check('the coil current never left [0, 2.6] A (+ sensor noise): %.4f .. %.4f A' % (lo, hi),
          lo > -0.01 and hi < 2.61)
    disp = [abs(s[1][1]) for s in r.samples]
    check('the shaker never went beyond 2 mm: max |x| %.4f mm' % max(disp or [0]), max(disp or [0]) < 2.01)
    r.hbs.clear()
    check('and it still answers: HELLO -> DESCRIPTOR', r.connect())


def main():
    port, what = sys.argv[1], sys.argv[2]
    r = Rig(port)
    if what == 'poweron':
        scenario_poweron(r)
    elif what == 'watchdog':
        scenario_watchdog(r)
    elif what == 'interlocks':
        scenario_interlocks(r)
    elif what == 'hostile':
        scenario_hostile(r, int(sys.argv[3]) if len(sys.argv) > 3 else 1)
    else:
        print('usage: fw_console.py PORT poweron|watchdog|interlocks|hostile [SEED]', file=sys.stderr)
        return 2
    # leave it safe
    r.cmd(SAFE)
    r.pump(0.1)
    return bad


if __name__ == '__main__':
    sys.exit(main())
