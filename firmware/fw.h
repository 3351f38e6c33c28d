/*
 * fw.h - the firmware's protocol server and sampling loop, with no hardware.
 *
 * Everything the microcontroller decides lives here: the command handler
 * (tags, sequence numbers, interlocks), the watchdog, the faults, the
 * phase-accumulator sine, the uploaded controller (second-order sections),
 * tare, the coil clamp and the batching of SAMPLES frames into a TX ring.
 * It touches no register: firmware/board.h moves bytes and analog values in
 * and out, and tests/test_fw.c drives exactly this code on the host.
 *
 * Two contexts share an fw, each with its own entry points:
 *   - thread context (the main loop): fw_rx_byte() feeds received bytes to
 *     the protocol decoder and queues each good frame in a small mailbox;
 *   - the sampling interrupt: fw_sample() runs once per sample period.  It
 *     executes the queued frames first (so an ACK's sample_index is exactly
 *     the first sample taken with the command in effect), then the
 *     watchdog, the drive, the controller and the interlocks, then packs the
 *     sample; frames it makes go into the TX ring, never waiting for it.
 *   - the UART transmitter (interrupt or main loop) drains the ring with
 *     fw_tx_peek()/fw_tx_take().
 * The mailbox and the ring are single-producer single-consumer queues with
 * one index owned by each side, so no lock is needed on a Cortex-M.
 *
 * The rig-side rules (docs/firmware.md, issue 14):
 *   - power-on is safe: no drive and no stream before the first HELLO;
 *     commands before it are ignored (counted); the watchdog runs from boot;
 *   - sequence numbers are checked: a stale or repeated seq is never
 *     executed; if it repeats the last command it is re-ACKed;
 *     a command repeated with the last tag is re-ACKed, not re-executed;
 *   - SET_FREQ 0 stops the oscillation and the shaker (their amplitudes
 *     are kept for the next frequency; the ACK's detail says which amplitude
 *     was suspended), never leaving a DC offset;
 *   - every limit that refuses a set-point raises FAULT INTERLOCK carrying
 *     the quantity actually compared and the limit it was compared with.
 *
 * Units: A, mm, N, m/s^2, Hz, s; samples are int16 ADC counts times the
 * descriptor's scales; set-points arrive as double, run as float.
 */
#ifndef ML_FW_H
#define ML_FW_H

#include <stdint.h>

#include "core/anc.h"
#include "drivers/proto.h"

#define FW_MAILBOX 8      /* frames queued between the main loop and the ISR */
#define FW_TX_RING 8192   /* bytes of the TX ring (power of two) */
#define FW_SINE_BITS 10   /* sine table: 1024 points, linear interpolation */
#define FW_LAG_MAX_S 0.25 /* behind real time by more than this: skip (OVERRUN) */
#define FW_PLUNGER_MM 3.0 /* plunger travel limit, mm (the virtual rig's RIG_PLUNGER_MM) */

/* Analog inputs, in the descriptor's counts (index = channel), plus the
 * plunger position used only by the TRAVEL interlock (mm, not streamed). */
typedef struct fw_in {
    int16_t ch[PROTO_MAX_CHANNELS]; /* current, displacement, force, acceleration, and the
                                       engine force F_e where the board has it (fw_config) */
    float plunger_mm;               /* plunger travel x_s, mm */
} fw_in;

/* What the sampling step commands, held until the next sample. */
typedef struct fw_out {
    float coil_a;    /* coil current command, A, always within [0, coil_limit_a] */
    float shaker_mm; /* shaker displacement command, mm, within +-travel_mm */
    /* the excitation's parts, for a front end that reconstructs the sine
     * continuously (the emulated plant; a DAC only needs the two above) */
    float bias_a, ctrl_a;   /* bias and the controller's held output, A */
    float osc_a, amp_mm;    /* oscillation (A) and shaker (mm) amplitudes in force */
    float force_n;          /* engine-force amplitude in force, N (transmissibility) */
    uint32_t phase, dphase; /* excitation phase at this sample and its increment
                               per sample, 2^32 = one cycle */
    uint8_t test;           /* mount_test in force (which fixture the rig is in) */
    uint32_t next_index;    /* sample index of the next reading, the one this drive is held
                               for: the session clock (index/rate) of the emulated plant's
                               clocked effects */
} fw_out;

typedef struct fw_config {
    uint32_t rate_hz;             /* sample rate, Hz */
    double scale[PROTO_CHANNELS]; /* units per count: A, mm, N, m/s^2 */
    char fw_name[PROTO_FW_LEN];   /* descriptor's firmware id */
    int engine_force;             /* 1: the board has an exciter and its force sensor F_e
                                     (channel 4, on the force scale): the transmissibility
                                     test (extension, issue 24) */
} fw_config;

typedef struct fw_stats {
    uint32_t frames_rx, frames_tx, tx_dropped; /* frames in, out, not fitting the ring */
    uint32_t mailbox_full;                     /* good frames dropped: the ISR had not caught up */
    uint32_t ignored;                          /* commands before the first HELLO */
    uint32_t stale;                            /* frames with a stale or repeated seq (not executed) */
    uint32_t reacks;                           /* ACKs repeated for a resent tag or a repeated seq */
    uint32_t refused, watchdog_trips, clamps, overrun_samples;
} fw_stats;

typedef struct fw_mail {
    uint8_t id;
    uint16_t seq;
    union {
        uint16_t hello_version;
        proto_cmd cmd;
    } u;
} fw_mail;

typedef struct fw {
    fw_config cfg;
    proto_desc desc;
    /* main loop side */
    proto_decoder dec;
    fw_mail mail[FW_MAILBOX];
    uint32_t mail_w, mail_r; /* written by the main loop / the ISR (atomic) */
    /* TX ring: head written by the ISR, tail by the transmitter */
    uint8_t tx[FW_TX_RING];
    uint32_t tx_head, tx_tail; /* atomic */
    uint16_t tx_seq;
    /* protocol state (ISR only) */
    int hello; /* a console has said HELLO since power-on */
    proto_seq rxseq;
    int have_last;
    uint16_t last_tag;
    uint8_t last_cmd;
    proto_ack last_ack;
    /* drive (ISR only) */
    uint8_t test;
    float bias, osc, amp, force, freq;
    uint32_t phase, dphase;
    int streaming;
    uint32_t cycles_max; /* the board's measured core cycles of one fw_sample (DWT),
                                the most since STREAM 1; 0 = not measured (no counter) */
    /* controller, DF2T in float */
    uint8_t nsec;
    float gain, b[PROTO_SOS_MAX][3], a[PROTO_SOS_MAX][3], sos_st[PROTO_SOS_MAX][2];
    float u_hold;
    /* adaptive cancellation (SET_ANC, core/anc.h in float) */
    anc anc;
    int anc_on;
    uint8_t anc_last; /* state last reported */
    /* tare: running means of displacement and force counts (Q8), offsets */
    int32_t avg_q8[2];
    int32_t tare[2];
    int avg_shift;
    /* watchdog, faults */
    uint32_t index;      /* next sample index */
    uint32_t last_heard; /* index when a frame was last accepted */
    int tripped;
    uint16_t fault_count;
    uint8_t last_fault;
    int clamp_active;
    uint32_t clamp_quiet;
    uint32_t hb_period, wd_samples;
    proto_samples batch;
    float sine[(1u << FW_SINE_BITS) + 1];
    fw_stats st;
} fw;

/* Power-on: safe state (no drive, no stream, stiffness test), watchdog
 * running, descriptor built from cfg.  sinf() fills the sine table here. */
void fw_init(fw *f, const fw_config *cfg);

/* The descriptor this firmware sends (limits from core/sweep.h's table). */
const proto_desc *fw_desc(const fw *f);

/* Main loop: one received byte.  A good frame is queued for the ISR (or
 * dropped and counted when the mailbox is full: the console resends). */
void fw_rx_byte(fw *f, uint8_t byte);

/* Sampling interrupt: one sample.  in is what the ADC read for this sample
 * period; *out gets the drive to hold until the next.  behind: samples the
 * caller's real-time clock says are already due beyond this one (0 when on
 * time); beyond FW_LAG_MAX_S the index skips ahead and OVERRUN is raised.
 * Samples made up more than 10 ms late do not count as console silence. */
void fw_sample(fw *f, const fw_in *in, fw_out *out, uint32_t behind);

/* The board measured one fw_sample at cycles core cycles (its DWT cycle
 * counter; never called where there is none).  The most since STREAM 1 is
 * what an accepted STREAM 0's ACK says in its detail (docs/protocol.md). */
void fw_note_cycles(fw *f, uint32_t cycles);

/* Transmitter: the bytes waiting, contiguous, (*n of them, 0 when empty). */
const uint8_t *fw_tx_peek(const fw *f, uint32_t *n);
/* Transmitter: n bytes of what fw_tx_peek returned have been sent. */
void fw_tx_take(fw *f, uint32_t n);

/* Physical value of channel c for a count (for tests and the board). */
double fw_count_to_unit(const fw *f, int c, int16_t count);

#endif
