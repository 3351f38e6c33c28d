/*
 * proto.h - the framed binary protocol between the console and the rig.
 *
 * This is firmware code: it compiles freestanding for a microcontroller (no
 * malloc, no stdio, no libm, no errno; only <stdint.h>, <stddef.h> and
 * <string.h>'s memcpy/memset), every buffer is the caller's, and the decoder
 * takes one byte at a time.  The console (drivers/link.c), the virtual rig
 * (drivers/rig.c) and the fuzzer all use exactly this code.  Because it must
 * run where ml_err cannot (no snprintf), it reports with its own small enum,
 * proto_rc; the link turns those into ml_err sentences.
 *
 * On the wire (docs/protocol.md is the long form):
 *
 *     frame   = COBS(raw) 0x00
 *     raw     = id:u8  seq:u16  payload[len]  crc:u32      (little-endian)
 *     crc     = CRC-32C (Castagnoli, reflected, init/xorout 0xFFFFFFFF)
 *               over id, seq and payload
 *
 * COBS removes every 0x00 from the frame, so 0x00 is only ever a delimiter
 * and a receiver that starts mid-stream, or meets garbage, resynchronises on
 * the next one.  CRC-32C, not CRC-16: sample frames are ~200 bytes and run
 * at ~400 frames/s; a 16-bit check passes one corrupted frame in 65536,
 * which a noisy cable reaches in minutes, while CRC-32C keeps Hamming
 * distance 6 at these lengths and is what SSE4.2/ARMv8 compute in hardware.
 *
 * Every frame carries a sequence number, counted per direction from 0 and
 * wrapping at 65536; the receiver counts the gaps (frames lost) and drops
 * anything older than what it has seen (duplicates, reordering).
 *
 * One table, proto_msgs[], describes every message (id, name, payload size,
 * direction); the encoder checks against it, the decoder rejects frames
 * whose length disagrees with it, and docs/protocol.md lists it.
 *
 * Units in payloads: A, mm, N, m/s^2, Hz, s; set-points are IEEE-754
 * binary64 (so the console's record of a set-point is bit-exact what the rig
 * runs); samples are int16 ADC counts times the descriptor's scales.
 */
#ifndef ML_PROTO_H
#define ML_PROTO_H

#include <stddef.h>
#include <stdint.h>

#define PROTO_VERSION 1

#define PROTO_CHANNELS \
    4 /* channels with a scale of their own in the descriptor: current,
                                 displacement, force, acceleration */
#define PROTO_MAX_CHANNELS \
    5 /* channels a SAMPLES frame may carry: those four and the engine
                                 force F_e (PROTO_CAP_FORCE_E, extension), which reads on the
                                 force scale */
#define PROTO_MAX_VALUES (PROTO_MAX_BATCH * PROTO_CHANNELS) /* count x nch of a SAMPLES frame at most */
#define PROTO_MAX_BATCH 32                                  /* samples per SAMPLES frame at most */
#define PROTO_SOS_MAX 3                                     /* biquad sections of an uploaded controller */
#define PROTO_FW_LEN 16 /* firmware id on the wire: 16 bytes, NUL-padded, all 16 may be used */
#define PROTO_HDR 3     /* id + seq */
#define PROTO_CRC 4
#define PROTO_MAX_PAYLOAD (6 + PROTO_MAX_VALUES * 2)
#define PROTO_MAX_RAW (PROTO_HDR + PROTO_MAX_PAYLOAD + PROTO_CRC)
/* COBS adds one byte per 254 plus one; then the delimiter.  With a
 * 262-byte payload: raw 269 bytes, wire 272 (docs/protocol.md, checked by
 * tests/test_proto.c). */
#define PROTO_MAX_WIRE (PROTO_MAX_RAW + PROTO_MAX_RAW / 254 + 2)

/* Timing (docs/protocol.md, "timing"); both ends use these. */
#define PROTO_HEARTBEAT_S 0.1    /* each side sends a HEARTBEAT this often */
#define PROTO_LINK_TIMEOUT_S 0.5 /* console: nothing heard for this long = link lost */
#define PROTO_WATCHDOG_S 0.3     /* rig: console silent this long = drive off */
#define PROTO_ACK_TIMEOUT_S 0.1  /* console: resend a command unacknowledged this long */
#define PROTO_RETRIES 4          /* resends before a command is reported failed */
#define PROTO_HELLO_PERIOD_S 0.2 /* console: HELLO repeated until DESCRIPTOR */

/* Message ids.  Values are the wire ids: never renumber, only append. */
typedef enum proto_msg {
    PROTO_HELLO = 0x01,      /* C->R: version; rig answers DESCRIPTOR, resets to safe */
    PROTO_DESCRIPTOR = 0x02, /* R->C: capabilities, scales, limits */
    PROTO_HEARTBEAT = 0x03,  /* both: alive, state, fault count */
    PROTO_ACK = 0x04,        /* R->C: a command's tag and outcome */
    PROTO_SAMPLES = 0x05,    /* R->C: a batch of samples */
    PROTO_FAULT = 0x06,      /* R->C: a fault raised or cleared */
    PROTO_ANC_STATUS = 0x07, /* R->C: the adaptive cancellation's state (extension) */
    PROTO_SET_TEST = 0x10,   /* C->R: test (mount_test 0..3); the fixture follows */
    PROTO_SET_BIAS = 0x11,   /* C->R: coil bias current, A */
    PROTO_SET_OSC = 0x12,    /* C->R: coil oscillation amplitude, A */
    PROTO_SET_FREQ = 0x13,   /* C->R: excitation frequency, Hz */
    PROTO_SET_SHAKER = 0x14, /* C->R: shaker displacement amplitude, mm */
    PROTO_SET_SOS = 0x15,    /* C->R: controller biquads for the tuning test */
    PROTO_STREAM = 0x16,     /* C->R: start (1) / stop (0) streaming samples */
    PROTO_ZERO = 0x17,       /* C->R: tare displacement and force offsets */
    PROTO_SAFE = 0x18,       /* C->R: drive off now (bias, osc, shaker to 0) */
    PROTO_SET_FORCE = 0x19,  /* C->R: engine-force amplitude, N (transmissibility; extension) */
    PROTO_SET_ANC = 0x1A,    /* C->R: adaptive cancellation at the excitation frequency on/off,
                                its time constant and secondary path (extension, core/anc.h) */
} proto_msg;

#define PROTO_DIR_C2R 1u
#define PROTO_DIR_R2C 2u

typedef struct proto_msg_desc {
    uint8_t id;         /* proto_msg */
    const char *name;   /* "SET_BIAS" */
    uint16_t size;      /* payload bytes (fixed), or the header size when per_item */
    uint16_t per_item;  /* SAMPLES: bytes per sample per channel (2); else 0 */
    uint8_t dir;        /* PROTO_DIR_* bits */
    uint8_t is_command; /* 1: carries a tag and is acknowledged */
    const char *what;   /* one line for docs and help */
} proto_msg_desc;

extern const proto_msg_desc proto_msgs[];
extern const size_t proto_nmsgs;

/* The row for id, or NULL for an unknown id. */
const proto_msg_desc *proto_msg_find(uint8_t id);

/* Outcomes of the protocol's own functions. */
typedef enum proto_rc {
    PROTO_OK = 0,
    PROTO_NEED_MORE, /* decoder: frame not complete yet (not an error) */
    PROTO_E_CRC,     /* frame failed its CRC */
    PROTO_E_COBS,    /* COBS structure broken (a code byte points past the end) */
    PROTO_E_SHORT,   /* shorter than header + CRC */
    PROTO_E_LONG,    /* longer than PROTO_MAX_WIRE before a delimiter */
    PROTO_E_UNKNOWN, /* an id not in proto_msgs */
    PROTO_E_SIZE,    /* payload length disagrees with the table */
    PROTO_E_VALUE,   /* a field out of its domain (batch count, nsec, NaN) */
    PROTO_E_SPACE,   /* the caller's output buffer is too small */
} proto_rc;

const char *proto_rc_str(proto_rc rc);

/* Outcome of a command, carried by ACK. */
typedef enum proto_status {
    PROTO_ST_OK = 0,
    PROTO_ST_INTERLOCK = 1,   /* refused: osc >= bias, or bias + osc >= the gap current */
    PROTO_ST_RANGE = 2,       /* refused: beyond coil rating, travel, frequency range */
    PROTO_ST_BADARG = 3,      /* refused: malformed (non-finite, negative, bad nsec) */
    PROTO_ST_UNSUPPORTED = 4, /* refused: the rig lacks this test or capability */
    PROTO_ST_NO_HELLO = 5,    /* refused: no HELLO since the rig powered up (it rebooted?) */
    PROTO_ST_COUNT
} proto_status;

const char *proto_status_str(proto_status st);

/* Fault codes (FAULT frames and the heartbeat's last_fault). */
typedef enum proto_fault_code {
    PROTO_FAULT_NONE = 0,
    PROTO_FAULT_WATCHDOG = 1,  /* console heartbeat lost: coil current 0, shaker stopped */
    PROTO_FAULT_CLAMP = 2,     /* the coil current hit the coil rating and was clamped */
    PROTO_FAULT_INTERLOCK = 3, /* a set-point was refused by an interlock (value, limit) */
    PROTO_FAULT_TRAVEL = 4,    /* plunger travel beyond its limit: drive turned off */
    PROTO_FAULT_OVERRUN = 5,   /* the rig fell behind real time and skipped samples */
    PROTO_FAULT_MODEL = 6,     /* the virtual rig's simulation failed (a written effect's term
                                  not finite): drive off, streaming stopped; value: the
                                  effect file's line, limit: the simulated time, s */
    PROTO_FAULT_COUNT
} proto_fault_code;

const char *proto_fault_str(proto_fault_code c);

/* Capability bits of the descriptor. */
#define PROTO_CAP_ACCEL 0x01u  /* acceleration channel fitted (4 channels, else 3) */
#define PROTO_CAP_SOS 0x02u    /* runs an uploaded SET_SOS controller */
#define PROTO_CAP_SHAKER 0x04u /* has a shaker */
#define PROTO_CAP_FORCE_E \
    0x08u                   /* engine-force channel F_e fitted: the last channel, N, on
                                   scale[2] (the transmissibility test; extension) */
#define PROTO_CAP_ANC 0x10u /* runs the adaptive cancellation of SET_ANC (extension) */

/* Heartbeat flag bits. */
#define PROTO_HB_STREAMING 0x01u
#define PROTO_HB_DRIVE 0x02u   /* any current or shaker motion commanded */
#define PROTO_HB_TRIPPED 0x04u /* watchdog tripped since the last HELLO or set-point */

/* The rig's self-description, sent in DESCRIPTOR after HELLO. */
typedef struct proto_desc {
    uint16_t version;             /* PROTO_VERSION of the rig */
    uint8_t nchannels;            /* 3 + (PROTO_CAP_ACCEL) + (PROTO_CAP_FORCE_E): 3..5 */
    uint8_t max_batch;            /* samples per SAMPLES frame at most, 1..PROTO_MAX_BATCH */
    uint8_t tests;                /* bit t: mount_test t supported (rig tests 0..3, and 5,
                                   transmissibility: mount_test_on_rig) */
    uint8_t caps;                 /* PROTO_CAP_* */
    uint8_t sos_max;              /* biquad sections the controller takes, 0..PROTO_SOS_MAX */
    uint32_t rate_hz;             /* sample rate, Hz */
    char fw[PROTO_FW_LEN + 1];    /* firmware id, NUL-padded ("mountlab-vrig 1"); the
                                   decoder always NUL-terminates fw[PROTO_FW_LEN], so
                                   a 16-byte name is kept whole.  Raw bytes from the
                                   peer: not necessarily UTF-8 (drivers/peer sanitises) */
    double scale[PROTO_CHANNELS]; /* units per ADC count: A, mm, N, m/s^2 */
    double coil_limit_a;          /* coil continuous rating: |current| never above, A */
    double gap_current_a;         /* bias + osc must stay below this (air gap closes), A */
    double travel_mm;             /* shaker displacement amplitude limit, mm */
    double plunger_travel_mm;     /* plunger travel beyond +-this trips PROTO_FAULT_TRAVEL, mm */
    double freq_max_hz;           /* highest excitation frequency accepted, Hz */
} proto_desc;

/* A controller for SET_SOS (same meaning as core/sim.h's sim_ctrl_sos:
 * biquads in direct form II transposed, x_measured in mm -> i - i_bias in A,
 * a[k][0] == 1). */
typedef struct proto_sos {
    uint8_t nsec;
    double gain;
    double b[PROTO_SOS_MAX][3], a[PROTO_SOS_MAX][3];
} proto_sos;

typedef struct proto_heartbeat {
    uint32_t uptime_ms;    /* sender's clock */
    uint8_t flags;         /* PROTO_HB_* (rig); 0 from the console */
    uint8_t last_fault;    /* proto_fault_code of the latest fault */
    uint16_t fault_count;  /* faults raised since power-up (lets a lost FAULT be noticed) */
    uint32_t sample_index; /* the rig's next sample index */
} proto_heartbeat;

typedef struct proto_ack {
    uint16_t tag;          /* the command's tag */
    uint8_t cmd;           /* the command's proto_msg id */
    uint8_t status;        /* proto_status */
    uint32_t sample_index; /* first sample taken with the command in effect */
    double detail;         /* on refusal: the limit that refused it (A, mm, Hz); else 0 */
} proto_ack;

typedef struct proto_fault {
    uint8_t code;          /* proto_fault_code */
    uint8_t active;        /* 1 raised, 0 cleared */
    uint16_t count;        /* the rig's fault count after this one */
    uint32_t sample_index; /* when */
    double value;          /* what tripped it (A, mm, s of silence, samples skipped) */
    double limit;          /* the limit it crossed, same unit */
} proto_fault;

/* SET_ANC (extension): on 1 starts (or, already adapting, retunes: W kept)
 * the narrowband filtered-x LMS of core/anc.h at the excitation frequency,
 * with adaptation time constant tau_s (s) and the secondary path estimate
 * S_hat = F_T/I there (N/A); on 0 stops it (output 0). */
typedef struct proto_anc {
    uint8_t on;
    double tau_s, s_re, s_im;
} proto_anc;

/* ANC_STATUS (extension): sent with each heartbeat while the adaptation is
 * not off, and at once on every change of state. */
typedef struct proto_anc_status {
    uint8_t state;         /* anc_state (core/anc.h): off, adapting, converged, saturated, diverged */
    uint8_t why;           /* anc_why: why it stopped itself (diverged) */
    uint32_t sample_index; /* when */
    double w_re, w_im;     /* W: the coil current's component at the frequency, A */
    double ft_re, ft_im;   /* F_T's phasor at the frequency (the envelope), N */
    double w_max;          /* the interlocks' limit on |W|, A */
    double ft_start;       /* |F_T| there when the adaptation began, N (0 before) */
} proto_anc_status;

/* A batch of samples, still in ADC counts (the link scales them). */
typedef struct proto_samples {
    uint32_t first_index;                           /* index of the first sample; t = index / rate_hz */
    uint8_t count;                                  /* 1..PROTO_MAX_BATCH, count x nchannels <= PROTO_MAX_VALUES */
    uint8_t nchannels;                              /* 3..PROTO_MAX_CHANNELS */
    int16_t v[PROTO_MAX_BATCH][PROTO_MAX_CHANNELS]; /* [k][ch] */
} proto_samples;

/* A command from the console, with its tag (the rig acknowledges by tag and
 * executes a repeated tag only once, so a resend after a lost ACK is safe). */
typedef struct proto_cmd {
    uint8_t id; /* a proto_msg with is_command */
    uint16_t tag;
    union {
        uint8_t test;  /* SET_TEST: mount_test 0..3 */
        uint8_t on;    /* STREAM */
        double value;  /* SET_BIAS A, SET_OSC A, SET_FREQ Hz, SET_SHAKER mm, SET_FORCE N */
        proto_sos sos; /* SET_SOS */
        proto_anc anc; /* SET_ANC */
    } u;
} proto_cmd;

/* Any decoded message. */
typedef struct proto_frame {
    uint8_t id;
    uint16_t seq;
    union {
        uint16_t hello_version;
        proto_desc desc;
        proto_heartbeat hb;
        proto_ack ack;
        proto_samples samples;
        proto_fault fault;
        proto_anc_status anc;
        proto_cmd cmd;
    } u;
} proto_frame;

/* Where a descriptor's channels sit in a SAMPLES frame: current 0,
 * displacement 1, force 2, then acceleration (PROTO_CAP_ACCEL) and the
 * engine force F_e (PROTO_CAP_FORCE_E) in that order.  The index, or -1
 * when the rig has no such channel. */
int proto_channel_accel(const proto_desc *d);
int proto_channel_fe(const proto_desc *d);
/* The channel count a descriptor's caps imply: 3 + accel + F_e. */
int proto_channels_for(uint8_t caps);

/* --- checks and primitives ------------------------------------------- */

/* CRC-32C of n bytes, continuing from crc (start with 0).  Check value:
 * proto_crc32c(0, "123456789", 9) == 0xE3069283. */
uint32_t proto_crc32c(uint32_t crc, const void *buf, size_t n);

/* COBS-encode n bytes of in into out (cap bytes), without the delimiter.
 * Returns the encoded length, or 0 if cap is too small (needs n + n/254 + 1). */
size_t proto_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

/* COBS-decode n bytes (no delimiter) into out (cap >= n).  Returns the
 * decoded length, or (size_t)-1 on a broken code sequence or a 0x00 inside. */
size_t proto_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

/* --- encoder ---------------------------------------------------------- */

/* Encode frame f (id, seq and the member of u for id) into out, delimiter
 * included.  cap >= PROTO_MAX_WIRE always suffices.  *len gets the bytes.
 * Refuses ids not in the table (PROTO_E_UNKNOWN) and out-of-domain fields
 * (batch count 0 or > PROTO_MAX_BATCH, nsec > PROTO_SOS_MAX: PROTO_E_VALUE). */
proto_rc proto_encode(const proto_frame *f, uint8_t *out, size_t cap, size_t *len);

/* --- decoder ---------------------------------------------------------- */

/* The incremental decoder: push bytes one at a time; when one completes a
 * good frame it is in *out.  Caller-owned, no allocation, 300-odd bytes.
 * After garbage (a bad CRC, an overlong run) it waits for the next 0x00 and
 * starts afresh, so one bad frame costs exactly one frame. */
typedef struct proto_decoder {
    uint8_t buf[PROTO_MAX_WIRE];
    size_t n;
    int overflow; /* discarding until the next delimiter */
    /* counters, never reset except by proto_decoder_init */
    uint32_t frames;     /* good frames */
    uint32_t crc_errors; /* frames failing the CRC */
    uint32_t bad_frames; /* COBS/length/unknown-id/size/value errors */
    uint32_t bytes;      /* bytes pushed */
} proto_decoder;

void proto_decoder_init(proto_decoder *d);

/* Push one byte.  Returns PROTO_OK when *out holds a newly decoded frame,
 * PROTO_NEED_MORE while a frame is incomplete (or after an empty frame),
 * or an error code for a frame just rejected (already counted; keep
 * pushing: the decoder has resynchronised). */
proto_rc proto_decoder_push(proto_decoder *d, uint8_t byte, proto_frame *out);

/* Decode one complete raw frame (COBS already removed, no delimiter): what
 * proto_decoder_push does at a delimiter.  Exposed for tests and the fuzzer. */
proto_rc proto_decode_raw(const uint8_t *raw, size_t n, proto_frame *out);

/* Sequence bookkeeping for one direction: feed each good frame's seq.
 * Returns 1 to accept the frame, 0 to drop it as stale (a duplicate or one
 * older than the newest seen, by serial-number arithmetic over half the
 * space).  *gap gets the frames skipped before this one (0 if none). */
typedef struct proto_seq {
    int started;
    uint16_t next;
} proto_seq;
int proto_seq_check(proto_seq *s, uint16_t seq, uint32_t *gap);

#endif
