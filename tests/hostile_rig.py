#!/usr/bin/env python3
"""hostile_rig.py - a rig that speaks the protocol but misbehaves, on a real
pty, and the scenarios of issue 14 run against `mountlab probe` and `run`.

    python3 tests/hostile_rig.py MOUNTLAB_BIN [SCENARIO...]

The fake rig is written from docs/protocol.md alone (COBS, CRC-32C, the
message table, the handshake), not from the C code, so it is also a check
that the document is enough to build a rig.  It runs on a thread behind a
pty pair made here; mountlab is a separate process given the pty's path.

For every scenario the harness asserts: the command returns within its bound
(no hang), it was not killed by a signal (no crash), its exit status is the
documented one, its message names the cause, `probe --json` is strict JSON;
and for `run`: PRAGMA integrity_check is ok, no non-finite sample or result
is stored, every session is closed (ended set, no step without window
times), the rig's name is valid UTF-8 and its descriptor valid JSON, and an
event names what went wrong.  Output is TAP ("ok N - ..."), as the other
tests/e2e_* scripts print; the exit status is 1 if any check failed.
"""
import json
import math
import os
import random
import re
import select
import sqlite3
import struct
import subprocess
import sys
import tempfile
import threading
import time
import tty

# ---- the protocol, from docs/protocol.md ----------------------------------
# (the framing: tests/helpers/framing.py, shared with tests/fw_console.py)

sys.dont_write_bytecode = True  # no __pycache__ left in the tree
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "helpers"))
from framing import Decoder, frame  # noqa: E402

HELLO, DESCRIPTOR, HEARTBEAT, ACK, SAMPLES, FAULT = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
SET_TEST, SET_BIAS, SET_OSC, SET_FREQ, SET_SHAKER, SET_SOS, STREAM, ZERO, SAFE = range(0x10, 0x19)
CMD_SIZE = {SET_TEST: 3, SET_BIAS: 10, SET_OSC: 10, SET_FREQ: 10, SET_SHAKER: 10, SET_SOS: 155,
            STREAM: 3, ZERO: 2, SAFE: 2}
ST_OK, ST_NO_HELLO = 0, 5
FAULT_CLAMP = 2


# ---- the fake rig -----------------------------------------------------------

NOMINAL = dict(version=1, nch=4, max_batch=20, tests=0x0F, caps=0x07, sos_max=3, rate=2000,
               fw=b"hostile-rig 1", scales=(4 / 32767, 2.5 / 32767, 500 / 32767, 500 / 32767),
               coil=2.6, gap=2.0, travel=2.0, freq_max=250.0, plunger=3.0)


def descriptor(d):
    fw = d["fw"][:16].ljust(16, b"\0")
    return (struct.pack("<HBBBBBI", d["version"], d["nch"], d["max_batch"], d["tests"], d["caps"], d["sos_max"],
                        d["rate"] & 0xFFFFFFFF) + fw + struct.pack("<4d", *d["scales"]) +
            struct.pack("<5d", d["coil"], d["gap"], d["travel"], d["freq_max"], d["plunger"]))


class Rig(threading.Thread):
    """A rig on a new pty pair.  Behaviour knobs (all optional):
    desc: descriptor fields to override; clock: samples delivered per claimed
    sample; mute_hello; no_ack; ack_after (ack only the first N commands);
    ack_index ('zero', 'ahead', 'behind'); sample_nch; jump_once / jump_stay
    (frame number at which first_index moves by jump_by, default 0x7FFF0000,
    once or for good; jump_by may be negative: samples sent again);
    at (seconds after the first STREAM 1) with hangup / silent / no_samples /
    reboot / desc_unasked; reboot_desc (descriptor fields after the reboot);
    flood (garbage bytes after each frame); flip_every (a bit flipped in
    every N-th frame); dup_every (every N-th frame sent twice, same seq);
    fault_storm (FAULT frames per second); bad_size (SAMPLES one byte long);
    cycles (what STREAM 0's ACK says a sample's work took, a board's DWT);
    foreign_ids (frames of ids the table lacks)."""

    def __init__(self, **kw):
        super().__init__(daemon=True)
        self.k = kw
        self.d = dict(NOMINAL)
        self.d.update(kw.get("desc", {}))
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self.stop = threading.Event()
        self.error = None
        self.rng = random.Random(14)
        self.out = bytearray()
        self.power_up(time.monotonic())

    def power_up(self, now):
        self.boot = now  # the sample clock's origin
        self.up0 = now   # the uptime's
        self.seq = 0
        self.index = 0
        self.hello = False
        self.streaming = False
        self.batch = []
        self.batch_first = 0
        self.frames = 0
        self.sample_frames = 0
        self.ncmd = 0
        self.last_hb = now
        self.fault_count = 0
        self.jump = 0
        self.drive = dict(test=0, bias=0.0, osc=0.0, amp=0.0, freq=0.0)

    # output
    def send(self, fid, payload, seq=None):
        if self.k.get("silenced"):
            return
        self.frames += 1
        w = frame(fid, self.seq if seq is None else seq, payload)
        if seq is None:
            self.seq = (self.seq + 1) & 0xFFFF
        n = self.k.get("flip_every")
        if n and self.frames % n == 0:
            w = bytearray(w)
            i = self.rng.randrange(len(w) - 1)
            w[i] ^= 1 << self.rng.randrange(8)
            if w[i] == 0:
                w[i] = 0x55
            w = bytes(w)
        self.out += w
        n = self.k.get("dup_every")
        if n and self.frames % n == 0:
            self.out += w
        if self.k.get("flood"):
            g = bytes(self.rng.randrange(256) for _ in range(self.k["flood"]))
            self.out += g + b"\0"
        if self.k.get("foreign_ids") and self.frames % 7 == 0:
            self.out += frame(0x07 + self.frames % 8, self.seq, b"\x01\x02\x03")
            self.seq = (self.seq + 1) & 0xFFFF

    def flush(self):
        if len(self.out) > 1 << 20:
            del self.out[:len(self.out) - (1 << 20)]
        while self.out:
            try:
                n = os.write(self.master, self.out[:4096])
            except BlockingIOError:
                return
            except OSError:
                self.out.clear()
                return
            del self.out[:n]

    # input
    def on_frame(self, fid, seq, p, now):
        if fid == HELLO:
            if self.k.get("mute_hello"):
                return
            self.hello = True
            self.streaming = False
            self.batch = []
            self.drive.update(bias=0.0, osc=0.0, amp=0.0, freq=0.0)
            self.send(DESCRIPTOR, descriptor(self.d))
            return
        if fid not in CMD_SIZE or len(p) != CMD_SIZE[fid]:
            return
        tag = struct.unpack("<H", p[:2])[0]
        if self.k.get("no_ack") or ("ack_after" in self.k and self.ncmd >= self.k["ack_after"]):
            return
        self.ncmd += 1
        if not self.hello:
            self.send(ACK, struct.pack("<HBBId", tag, fid, ST_NO_HELLO, self.index & 0xFFFFFFFF, 0.0))
            return
        v = struct.unpack("<d", p[2:10])[0] if len(p) == 10 else 0.0
        key = {SET_BIAS: "bias", SET_OSC: "osc", SET_SHAKER: "amp", SET_FREQ: "freq"}.get(fid)
        if key:
            self.drive[key] = v
        elif fid == SET_TEST:
            self.drive["test"] = p[2]
        elif fid == SAFE:
            self.drive.update(bias=0.0, osc=0.0, amp=0.0)
        elif fid == STREAM:
            if p[2] and not self.streaming:
                self.batch = []
                if "stream_t0" not in self.__dict__:
                    self.stream_t0 = now
            elif not p[2] and self.streaming:
                self.send_batch()
            self.streaming = bool(p[2])
        detail = 0.0
        if fid == STREAM and not p[2] and self.k.get("cycles"):
            detail = float(self.k["cycles"])  # a board's measured cycles a sample (docs/protocol.md)
        idx = self.index
        mode = self.k.get("ack_index")
        if mode == "zero":
            idx = 0
        elif mode == "ahead":
            idx = self.index + 0x40000000
        elif mode == "behind":
            idx = self.index - 0x40000000
        self.send(ACK, struct.pack("<HBBId", tag, fid, ST_OK, idx & 0xFFFFFFFF, detail))

    # samples
    def sample(self, i):
        t = i / self.d["rate"]
        dr, g = self.drive, self.rng.gauss
        ph = 2 * math.pi * dr["freq"] * t
        osc = dr["osc"] * math.sin(ph) if dr["freq"] > 0 else 0.0
        amp = dr["amp"] * math.sin(ph) if dr["freq"] > 0 else 0.0
        cur = dr["bias"] + osc + g(0, 1e-3)
        disp = amp + g(0, 2e-4)
        force = 200 * dr["amp"] * math.sin(ph + 0.1) + 15 * osc + g(0, 0.05)
        vals = (cur, disp, force, g(0, 0.05))
        out = []
        for c in range(self.k.get("sample_nch", self.d["nch"])):
            s = self.d["scales"][c] if c < 4 else 1.0
            x = vals[c] / s if s and math.isfinite(s) else 0.0
            out.append(max(-32767, min(32767, int(round(x))) if math.isfinite(x) else 0))
        return out

    def send_batch(self):
        if not self.batch:
            return
        nch = len(self.batch[0])
        self.sample_frames += 1
        fno = self.sample_frames
        first = self.batch_first & 0xFFFFFFFF
        by = self.k.get("jump_by", 0x7FFF0000)
        if self.k.get("jump_once") == fno:  # one frame's index wild, the stream goes on
            first = (first + by) & 0xFFFFFFFF
        if self.k.get("jump_stay") == fno:  # the rig's clock itself moves (ACKs, heartbeats too)
            self.jump += by
            self.index += by
            self.boot -= by / (self.d["rate"] * self.k.get("clock", 1.0))
            first = (first + by) & 0xFFFFFFFF
        payload = struct.pack("<IBB", first, len(self.batch), nch)
        payload += struct.pack("<%dh" % (len(self.batch) * nch), *[v for s in self.batch for v in s])
        if self.k.get("bad_size"):
            payload += b"\0"
        self.send(SAMPLES, payload)
        self.batch = []

    def produce(self, now):
        rate = self.d["rate"] * self.k.get("clock", 1.0)
        due = int((now - self.boot) * rate)
        quiet = self.k.get("no_samples_now")
        if not self.streaming or quiet or due - self.index > 4000:
            self.index = max(self.index, due - 4000 if self.streaming and not quiet else due)
        while self.index < due:
            if self.streaming and not quiet:
                if not self.batch:
                    self.batch_first = self.index
                self.batch.append(self.sample(self.index))
                if len(self.batch) >= self.d["max_batch"]:
                    self.send_batch()
            self.index += 1
        if now - self.last_hb >= 0.1:
            self.last_hb = now
            flags = (1 if self.streaming else 0) | (2 if self.drive["bias"] or self.drive["osc"] else 0)
            self.send(HEARTBEAT, struct.pack("<IBBHI", int((now - self.up0) * 1000) & 0xFFFFFFFF, flags,
                                             FAULT_CLAMP if self.fault_count else 0, self.fault_count,
                                             self.index & 0xFFFFFFFF))
        storm = self.k.get("fault_storm")
        if storm and self.hello:
            while getattr(self, "next_fault", 0) <= now:
                self.next_fault = max(getattr(self, "next_fault", now), now - 1) + 1.0 / storm
                self.fault_count = (self.fault_count + 1) & 0xFFFF
                self.send(FAULT, struct.pack("<BBHIdd", FAULT_CLAMP, 1, self.fault_count,
                                             self.index & 0xFFFFFFFF, 2.7, 2.6))

    def scripted(self, now):
        at = self.k.get("at")
        t0 = self.__dict__.get("stream_t0")
        if at is None or t0 is None or now - t0 < at or self.k.get("_done"):
            return
        self.k["_done"] = True
        what = self.k.get("event")
        if what == "hangup":
            self.stop.set()
        elif what == "silent":
            self.k["silenced"] = True
        elif what == "no_samples":
            self.k["no_samples_now"] = True
        elif what == "reboot":
            self.d.update(self.k.get("reboot_desc", {}))
            self.out.clear()
            self.power_up(now)
        elif what == "desc_unasked":
            d = dict(self.d)
            d.update(self.k.get("unasked_desc", {"rate": 4000}))
            self.send(DESCRIPTOR, descriptor(d))

    def run(self):
        dec = Decoder()
        try:
            while not self.stop.is_set():
                r, _, _ = select.select([self.master], [], [], 0.004)
                now = time.monotonic()
                if r:
                    try:
                        data = os.read(self.master, 4096)
                    except (BlockingIOError, OSError):
                        data = b""
                    for fid, seq, p in dec.push(data):
                        self.on_frame(fid, seq, p, now)
                self.produce(now)
                self.scripted(now)
                self.flush()
        except Exception as ex:  # a harness bug, reported as a failed check
            self.error = repr(ex)
        finally:
            os.close(self.master)
            os.close(self.slave)


# ---- scenarios ------------------------------------------------------------------

SCRIPT = """set settle 0.1
set dwell 0.2 2cycles
set bias 1
set osc 0.2
sweep actuator at 20,40,60
"""

BOUND_S = 25  # no command may take longer: each returns in a few seconds


def nan_desc(**f):
    return {"desc": f}


# (name, command, rig knobs, expected exit, regex the message must match (stderr), what it shows)
SCENARIOS = [
    ("nominal-probe", "probe", {}, 0, None, "a well-behaved fake rig: probe exits 0"),
    ("nominal-run", "run", {}, 0, None, "a well-behaved fake rig: 3 steps recorded, exit 0"),
    ("fw-cycles", "probe", {"cycles": 1234}, 0, None, "a rig that measures its cycles: probe reports them"),
    ("rate-4e9", "probe", nan_desc(rate=4000000000), 1, r"rate_hz = 4000000000 Hz; accepted 1000\.\.100000 Hz",
     "rate 4e9 refused, field/value/range named"),
    ("rate-4e9-run", "run", nan_desc(rate=4000000000), 1, r"rate_hz = 4000000000", "run refuses it too, no hang"),
    ("rate-1", "run", nan_desc(rate=1), 1, r"rate_hz = 1 Hz", "rate 1 refused (no one-sample steps)"),
    ("rate-0", "probe", nan_desc(rate=0), 1, r"rate_hz = 0 Hz", "rate 0 refused, not 'no answer to HELLO'"),
    ("channels-0", "probe", nan_desc(nch=0), 1, r"nchannels = 0; accepted 3\.\.5", "0 channels refused"),
    ("channels-200", "probe", nan_desc(nch=200), 1, r"nchannels = 200", "200 channels refused"),
    ("batch-0", "probe", nan_desc(max_batch=0), 1, r"max_batch = 0", "batch of 0 refused"),
    ("scale-1e-320", "run", nan_desc(scales=(4 / 32767, 2.5 / 32767, 1e-320, 500 / 32767)), 1, r"scale\[2\]",
     "a denormal scale refused before anything is stored"),
    ("scale-nan", "probe", nan_desc(scales=(float("nan"), 1e-4, 0.015, 0.015)), 1, r"scale\[0\] = nan",
     "a NaN scale refused"),
    ("limit-nan", "probe", nan_desc(coil=float("nan")), 1, r"coil_limit_a = nan", "a NaN limit refused"),
    ("limit-inf", "run", nan_desc(gap=float("inf")), 1, r"gap_current_a = inf", "an infinite limit refused"),
    ("version-2", "probe", nan_desc(version=2), 1, r"protocol version 2", "another protocol revision refused"),
    ("fw-quote", "run", nan_desc(fw=b'rig "A" \\ x'), 0, None, "a name with \" and \\ is escaped, the run works"),
    ("fw-quote-probe", "probe", nan_desc(fw=b'rig "A" \\ x'), 0, None, "probe's JSON escapes the name"),
    ("fw-utf8", "run", nan_desc(fw=b"rig \xff\xfe\xc3(\x1b[2J"), 0, None, "invalid UTF-8 and controls sanitised"),
    ("fw-16", "probe", nan_desc(fw=b"0123456789abcdef"), 0, None, "a 16-character name is kept whole"),
    ("nch-mismatch", "run", {"sample_nch": 3}, 1, r"3 channels, the descriptor advertised 4",
     "3-channel frames from a 4-channel rig: protocol error, nothing stored as NaN"),
    ("bad-size", "probe", {"bad_size": True}, 1, r"no samples", "SAMPLES of the wrong size (another revision)"),
    ("foreign-ids", "probe", {"foreign_ids": True}, 0, None, "frames of unknown ids ignored, no loss"),
    ("jump-once", "probe", {"jump_once": 30}, 1, r"samples lost", "one wild first_index: one frame lost, not 2.1e9"),
    ("jump-stay", "probe", {"jump_stay": 30}, 1, r"resynchronis", "a moved index is followed (no wedge)"),
    # issue 22: any index but the next one (mod 2^32) loses or repeats samples,
    # whatever the distance: an event says so and run/probe exit 1 (a jump of
    # exactly 2^31 used to be followed silently and the run exit 0)
    ("jump-run", "run", {"jump_stay": 20}, 1, r"sample index broke", "a moved index mid-sweep: exit 1, an event"),
    ("jump-2^31-run", "run", {"jump_stay": 20, "jump_by": 1 << 31}, 1, r"sample index broke .*2147483648 ahead",
     "an index 2^31 ahead mid-sweep: exit 1, an event"),
    ("jump-2^31-probe", "probe", {"jump_stay": 30, "jump_by": 1 << 31}, 1, r"breaks in the sample index",
     "probe: an index 2^31 ahead"),
    ("jump-2^31-once-run", "run", {"jump_once": 20, "jump_by": 1 << 31}, 1, r"sample index broke",
     "one frame 2^31 ahead mid-sweep: exit 1"),
    ("jump-1-run", "run", {"jump_stay": 20, "jump_by": 1}, 1, r"sample index broke: .*\(\+1, 1 ahead",
     "one sample skipped mid-sweep: exit 1"),
    ("jump-back-run", "run", {"jump_stay": 20, "jump_by": -10}, 1, r"sample index broke: .*\(-10, .*repeated",
     "the index 10 back mid-sweep (samples repeated): exit 1"),
    ("jump-back-probe", "probe", {"jump_stay": 30, "jump_by": -10}, 1, r"breaks in the sample index",
     "probe: the index 10 back"),
    ("jump-back-far-run", "run", {"jump_stay": 20, "jump_by": 3 << 30}, 1, r"sample index broke: .*\(-1073741824,",
     "the index 2^30 back (3 x 2^30 ahead mod 2^32) mid-sweep: exit 1"),
    ("ack-zero", "run", {"ack_index": "zero"}, 1, r"ACK for SET_\w+ says sample 0", "ACK index 0: protocol error"),
    ("ack-ahead", "run", {"ack_index": "ahead"}, 1, r"protocol error: the ACK", "ACK index far ahead: no hang"),
    ("ack-behind", "probe", {"ack_index": "behind"}, 1, r"protocol error: the ACK", "ACK index wrapped behind"),
    ("no-ack", "probe", {"no_ack": True}, 1, r"no acknowledgement", "a rig that never ACKs"),
    ("stall-handshake", "probe", {"mute_hello": True}, 1, r"no answer to HELLO", "stall at the handshake"),
    ("stall-config", "run", {"ack_after": 4}, 1, r"ACK timeout|no acknowledgement|no ack",
     "stall while configuring a step"),
    ("stall-samples", "run", {"at": 0.5, "event": "no_samples"}, 1, r"no samples from the rig",
     "samples stop mid-window, heartbeats go on"),
    ("stall-silent", "run", {"at": 0.5, "event": "silent"}, 1, r"link lost: .*no frame",
     "the rig goes silent mid-sweep"),
    ("hangup", "run", {"at": 0.5, "event": "hangup"}, 1, r"link lost", "the rig hangs up mid-sweep"),
    ("slow-clock", "run", {"clock": 0.05}, 1, r"not complete after .* of host time|no samples",
     "a rig delivering a twentieth of its rate: bounded by the host's clock"),
    ("slow-clock-probe", "probe", {"clock": 0.5}, 1, r"on the host's clock", "probe sees the rate on the host's clock"),
    ("reboot", "run", {"at": 0.5, "event": "reboot"}, 1, r"restarted", "a reboot mid-session ends the recording"),
    ("reboot-new-desc", "run", {"at": 0.5, "event": "reboot", "reboot_desc": {"rate": 4000}}, 1,
     r"restarted|descriptor changed", "a reboot into another descriptor"),
    ("desc-unasked", "run", {"at": 0.5, "event": "desc_unasked"}, 1, r"descriptor changed mid-session",
     "a different DESCRIPTOR while UP ends the recording"),
    ("flood", "probe", {"flood": 300}, 0, None, "300 garbage bytes after every frame: no loss, no hang"),
    ("bitflips", "probe", {"flip_every": 40}, 1, r"samples lost", "bit flips: CRC errors, losses counted"),
    ("bitflips-run", "run", {"flip_every": 60}, 1, r"sample index broke",
     "bit flips mid-sweep: steps retaken, results sound, the losses said (exit 1)"),
    ("duplicates", "probe", {"dup_every": 5}, 0, None, "duplicated frames dropped as stale, no loss"),
    ("fault-storm", "probe", {"fault_storm": 200}, 1, r"faults raised", "200 faults a second: probe exits 1"),
]


def near(x, want, tol):
    return x is not None and abs(x - want) <= tol * want


# What probe --json must show beyond the exit status, per scenario.
JSON_CHECKS = {
    "nominal-probe": lambda j: None if (j["samples"] > 1500 and near(j["rate_hz_host"], 2000, 0.2) and
                                        j["ack_rtt_ms"]["n"] >= 2 and j["problems"] == [] and
                                        j["fw_cycles_per_sample"] is None) else "not a clean probe",
    "fw-cycles": lambda j: None if j["fw_cycles_per_sample"] == 1234 else "the rig's measured cycles not reported",
    "fw-quote-probe": lambda j: None if j["rig"]["firmware"] == 'rig "A" \\ x' else "name not kept",
    "fw-16": lambda j: None if j["rig"]["firmware"] == "0123456789abcdef" else "16-character name cut",
    "jump-once": lambda j: None if (j["samples_lost"] == 20 and j["resyncs"] == 0 and j["proto_errors"] == 1)
                           else "one wild index must cost one frame (20 samples)",
    "jump-stay": lambda j: None if (j["resyncs"] == 1 and j["samples_lost"] == 40 and j["samples"] > 1500 and
                                    j["index_breaks"] == 1)
                           else "a moved index must cost two frames, resynchronise once, break once",
    "jump-2^31-probe": lambda j: None if (j["resyncs"] == 1 and j["samples_lost"] == 40 and j["index_breaks"] == 1)
                                 else "an index 2^31 ahead must cost two frames, resynchronise once, break once",
    # the frame 10 back holds 10 samples again and 10 new ones: it is dropped,
    # so the next frame is 10 ahead of the stream (two breaks)
    "jump-back-probe": lambda j: None if (j["index_breaks"] == 2 and j["samples_repeated"] == 10 and
                                          j["samples_lost"] == 10)
                                 else "an index 10 back: 10 samples repeated and 10 lost, two breaks",
    "foreign-ids": lambda j: None if j["samples_lost"] == 0 and j["bad_frames"] > 0 and j["index_breaks"] == 0
                           else "foreign frames not counted",
    "flood": lambda j: None if (j["samples_lost"] == 0 and j["bad_frames"] + j["crc_errors"] > 100 and
                                j["samples"] > 1500) else "garbage must be counted, samples kept",
    "bitflips": lambda j: None if j["crc_errors"] + j["bad_frames"] > 0 and j["samples_lost"] > 0 else "flips not counted",
    "duplicates": lambda j: None if j["stale"] > 10 and j["samples_lost"] == 0 else "duplicates not dropped as stale",
    "fault-storm": lambda j: None if j["faults"]["clamp"] > 100 else "faults not counted",
    "slow-clock-probe": lambda j: None if near(j["rate_hz_host"], 1000, 0.25) and near(j["rate_hz"], 2000, 0.01)
                                  else "the two rates not told apart",
}


def strict_json(text):
    def bad(c):
        raise ValueError("non-finite number %s" % c)
    return json.loads(text, parse_constant=bad)


def check_store(db, failing):
    """Problems with the store after a run (empty list: sound)."""
    probs = []
    if not os.path.exists(db):
        return probs
    con = sqlite3.connect(db)
    con.text_factory = bytes
    ic = con.execute("PRAGMA integrity_check").fetchone()[0]
    if ic != b"ok":
        probs.append("integrity_check: %r" % ic)
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    if "sessions" not in tables:
        return probs
    n_open = con.execute("SELECT count(*) FROM sessions WHERE ended IS NULL").fetchone()[0]
    if n_open:
        probs.append("%d sessions without 'ended'" % n_open)
    n = con.execute("SELECT count(*) FROM steps WHERE t0 IS NULL OR t1 IS NULL").fetchone()[0]
    if n:
        probs.append("%d steps without window times" % n)
    for row in con.execute("SELECT tf_re, tf_im, tf_se, derived FROM results"):
        if not all(isinstance(v, float) and math.isfinite(v) for v in row):
            probs.append("a non-finite result %r" % (row,))
            break
    for n_s, nch, enc, data in con.execute("SELECT n, nch, enc, data FROM samples"):
        off = 0
        for c in range(nch):
            w = 4 if enc >> c & 1 else 8
            vals = struct.unpack_from("<%d%s" % (n_s, "f" if w == 4 else "d"), data, off)
            off += w * n_s
            if not all(math.isfinite(v) for v in vals):
                probs.append("a non-finite sample in channel %d" % c)
                break
    for name, desc in con.execute("SELECT name, descriptor FROM rigs"):
        try:
            name.decode("utf-8")
            strict_json(desc.decode("utf-8"))
        except ValueError as ex:
            probs.append("rigs row not clean: %r %r (%s)" % (name, desc, ex))
    if failing:
        sessions = con.execute("SELECT count(*) FROM sessions").fetchone()[0]
        events = b" | ".join(r[0] for r in con.execute("SELECT text FROM events WHERE kind IN ('link', 'fault', 'limit')"))
        if sessions and not events:
            probs.append("a failed run left no event saying why")
    # no scenario here makes the rig refuse anything: an event saying it did
    # is a false one (it used to say "rig refused SET_FREQ 0 (link lost)")
    for (text,) in con.execute("SELECT text FROM events WHERE text LIKE '%refused%'"):
        probs.append("a false event: %r" % text)
    con.close()
    return probs


def run_scenario(binary, tmp, name, cmd, knobs, want_rc, want_msg, what):
    rig = Rig(**knobs)
    rig.start()
    db = os.path.join(tmp, name + ".db")
    script = os.path.join(tmp, "sweep.txt")
    if cmd == "probe":
        argv = [binary, "--port", rig.path, "probe", "--seconds", "1", "--json"]
    else:
        argv = [binary, "--port", rig.path, "--db", db, "run", script]
    t0 = time.monotonic()
    fails = []
    try:
        p = subprocess.run(argv, capture_output=True, timeout=BOUND_S)
        rc, out, err = p.returncode, p.stdout.decode("utf-8", "replace"), p.stderr.decode("utf-8", "replace")
    except subprocess.TimeoutExpired as ex:
        rc, out, err = None, "", (ex.stderr or b"").decode("utf-8", "replace")
        fails.append("hung: no exit within %d s" % BOUND_S)
    took = time.monotonic() - t0
    rig.stop.set()
    rig.join(5)
    if rig.error:
        fails.append("the fake rig failed: " + rig.error)
    if rc is not None and rc < 0:
        fails.append("killed by signal %d" % -rc)
    elif rc is not None and rc != want_rc:
        fails.append("exit %s, expected %d" % (rc, want_rc))
    if want_msg and not re.search(want_msg, err):
        fails.append("the message does not match /%s/" % want_msg)
    if cmd == "probe" and out.strip():
        try:
            j = strict_json(out)
            if rc is not None and j.get("exit") != rc:
                fails.append("JSON exit %r, process %r" % (j.get("exit"), rc))
            why = JSON_CHECKS[name](j) if name in JSON_CHECKS else None
            if why:
                fails.append(why)
        except (ValueError, KeyError) as ex:
            fails.append("stdout is not strict JSON: %s" % ex)
    if cmd == "run":
        fails += check_store(db, want_rc != 0)
        if want_rc == 0 and os.path.exists(db):
            con = sqlite3.connect(db)
            n = con.execute("SELECT count(*) FROM results").fetchone()[0]
            fw = knobs.get("desc", {}).get("fw")
            names = [r[0] for r in con.execute("SELECT name FROM rigs")]
            con.close()
            if n != 3:
                fails.append("%d results stored, expected 3" % n)
            if fw and b"\xff" not in fw and names != [fw.decode()]:
                fails.append("rigs.name %r, expected %r" % (names, fw))
            if fw and b"\xff" in fw and not all("\ufffd" in x for x in names):
                fails.append("rigs.name %r keeps invalid bytes" % names)
    line = err.strip().splitlines()[-1] if err.strip() else ""
    return fails, took, rc, line, out


def main():
    if len(sys.argv) < 2:
        print("usage: hostile_rig.py MOUNTLAB_BIN [SCENARIO...]", file=sys.stderr)
        return 2
    binary, only = sys.argv[1], set(sys.argv[2:])
    n = bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        with open(os.path.join(tmp, "sweep.txt"), "w") as f:
            f.write(SCRIPT)
        for name, cmd, knobs, want_rc, want_msg, what in SCENARIOS:
            if only and name not in only:
                continue
            n += 1
            fails, took, rc, line, out = run_scenario(binary, tmp, name, cmd, dict(knobs), want_rc, want_msg, what)
            if fails:
                bad += 1
                print("not ok %d - %s: %s (%.1f s)" % (n, name, what, took))
                for x in fails:
                    print("#   " + x)
                print("#   stderr: " + line)
                if out.strip():
                    print("#   stdout: " + out.strip()[:600])
            else:
                print("ok %d - %s: %s (exit %s, %.1f s)%s" % (n, name, what, rc, took,
                                                          ("; " + line[:160]) if line else ""))
            sys.stdout.flush()
    print("1..%d" % n)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
