/*
 * link.h - the console's one connection to a rig: transport, protocol,
 * handshake, heartbeats, commands with acknowledgement, and a sample ring.
 *
 * The application loop (the shell, which drives the console and `mountlab
 * run`) and `mountlab probe` talk to every rig through this interface and
 * nothing else.  It picks the transport
 * from the port name:
 *   "sim"                      the built-in virtual rig (drivers/rig.c) on a
 *                              thread behind a new pty pair: the console
 *                              still speaks the real protocol over a real
 *                              pseudo-terminal;
 *   a pseudo-terminal path     plain termios (drivers/pty.c), e.g. the
 *   ("/dev/pts/N", any pty)    `port PATH` printed by `mountlab rig`;
 *   anything else              libserialport (drivers/serial.c), 8N1.
 *
 * It is single-threaded and non-blocking: the caller owns the loop and its
 * one wait point, polls link_fd() for input, and calls link_poll() whenever
 * the fd is readable and at least every LINK_POLL_MAX_S (heartbeats, command
 * resends and timeouts are driven from link_poll).  Samples go into a
 * bounded ring the caller drains with link_read_samples(); acks and faults
 * into small bounded queues.  Memory is fixed at link_open.
 *
 * Link states: UP after a good handshake; LOST when nothing was heard for
 * PROTO_LINK_TIMEOUT_S (0.5 s: a dead rig is reported within 1 s) or the
 * port hung up or failed; while LOST, link_poll tries to reopen the same
 * port every LINK_REOPEN_S and redoes the handshake (CONNECTING, then UP).
 * Not so a pseudo-terminal whose other end has closed: the kernel gives its
 * name to the next terminal anyone opens, which is not our rig, so that
 * loss is final (a new `mountlab rig` has a new path: link_open it).
 * What the rig says is checked before it is believed (STYLE rule 12): the
 * descriptor against drivers/peer's ranges (refused: ML_EPROTO naming the
 * field, its value and the range); every SAMPLES frame against the
 * descriptor (channels, batch size: a contradiction loses the link for
 * good, ML_EPROTO) and its index against the stream (a duplicate is stale;
 * a jump further than the rig's clock can have run since the last frame is
 * a protocol error, dropped, unless LINK_RESYNC_FRAMES frames in a row agree
 * with each other: then the link follows them, time continuing, and counts
 * the dropped samples lost); every ACK's sample index against the rig's
 * last known index and the host's elapsed time (outside: the command
 * fails with ML_EPROTO).  A rig that restarted (its sequence numbers begin
 * again, its uptime goes back, it answers PROTO_ST_NO_HELLO) makes the link
 * LOST and reconnect; a descriptor that differs from the first one, mid-
 * session or after a reconnect, loses the link for good (ML_EPROTO): the
 * session's record of the rig would be wrong.
 * A HELLO puts the rig in its safe state (no drive, not streaming), so after
 * a reconnect the caller re-sends its set-points and STREAM: a state change
 * to UP is the cue.
 *
 * Usage (headless):
 *     ml_link *l; link_opts o = link_opts_default(); ml_err e = {0};
 *     if (link_open(&l, "sim", &o, &e) != ML_OK) return cli_fail(&e);
 *     link_ack a;
 *     if (link_command(l, &(proto_cmd){.id = PROTO_SET_BIAS, .u.value = 1.0}, 2.0, &a, &e)
 *         != ML_OK) ...                  // ML_EINTERLOCK / ML_ERANGE: refused, message says why
 *     link_command(l, &(proto_cmd){.id = PROTO_STREAM, .u.on = 1}, 2.0, NULL, &e);
 *     link_sample buf[512];
 *     for (;;) {
 *         struct pollfd p = {link_fd(l), POLLIN, 0};
 *         poll(&p, link_fd(l) >= 0, 50);
 *         int ev = link_poll(l, link_now(), &e);
 *         size_t n = link_read_samples(l, buf, 512);   // t, current_a, disp_mm, ...
 *         if (ev & LINK_EV_STATE && link_state_of(l) == LINK_LOST) ...  // e.msg says why
 *     }
 *     link_close(l);
 *
 * The type is ml_link, not "link": POSIX's link(2) in <unistd.h> owns that
 * name, and every file with a poll loop includes <unistd.h>.
 *
 * Units: s, A, mm, N, m/s^2, Hz.
 */
#ifndef ML_LINK_H
#define ML_LINK_H

#include <stddef.h>
#include <stdint.h>

#include "core/effects.h"
#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"
#include "core/sim.h"
#include "drivers/proto.h"

#define LINK_POLL_MAX_S 0.05    /* call link_poll at least this often */
#define LINK_REOPEN_S 0.5       /* while LOST, retry opening the port this often */
#define LINK_RING_DEFAULT 65536 /* samples (6.5 s at 10 kHz) */
#define LINK_ACKQ 16            /* acks kept until read */
#define LINK_FAULTQ 16          /* faults kept until read */
#define LINK_CMDQ 32            /* commands queued, one in flight */
#define LINK_RESYNC_FRAMES 3    /* SAMPLES frames agreeing with each other, not the stream: follow them */
#define LINK_RESTART_FRAMES \
    32 /* stale frames in sequence: the rig restarted its count (a
                                  replayed chunk of a 4 KiB read is ~20 frames) */
#define LINK_RESTART_UPTIME_MS \
    300 /* a stale heartbeat this far behind: the rig restarted (a
                                      replayed one is milliseconds old) */

typedef struct ml_link ml_link;

typedef enum link_state {
    LINK_CONNECTING, /* port open, HELLO sent, no DESCRIPTOR yet */
    LINK_UP,         /* handshake done, frames flowing */
    LINK_LOST,       /* silent for PROTO_LINK_TIMEOUT_S, or the port failed */
} link_state;

const char *link_state_str(link_state s);

/* Flags returned by link_poll. */
#define LINK_EV_SAMPLES 0x01 /* new samples in the ring */
#define LINK_EV_FAULT 0x02   /* a fault frame arrived (link_next_fault) */
#define LINK_EV_STATE 0x04   /* link_state changed */
#define LINK_EV_ACK 0x08     /* a command was answered or failed (link_next_ack) */
#define LINK_EV_ANC 0x10     /* an ANC_STATUS arrived (link_anc_status; extension) */

/* One sample, scaled to physical units. */
typedef struct link_sample {
    double t;         /* rig time, s: sample index / rate (continuous across batches) */
    double current_a; /* coil current, A */
    double disp_mm;   /* displacement, mm */
    double force_n;   /* load-cell force, N */
    double accel_ms2; /* plunger acceleration, m/s^2; NAN when the rig has no such channel */
    double fe_n;      /* engine force F_e, N (PROTO_CAP_FORCE_E); NAN when the rig has no such channel */
} link_sample;

/* The outcome of one command. */
typedef struct link_ack {
    uint16_t tag;            /* as returned by link_send */
    uint8_t cmd;             /* proto_msg id */
    ml_status status;        /* ML_OK; ML_EINTERLOCK/ML_ERANGE/ML_EINVAL refused by the rig;
                            ML_ETIMEOUT no ack after PROTO_RETRIES resends; ML_ELINK link lost;
                            ML_EPROTO the ACK contradicted the command or the stream
                            (link_protocol_error says how) */
    proto_status rig_status; /* the rig's own code (PROTO_ST_OK when not refused) */
    double t_effect;         /* rig time (s) of the first sample with the command in effect;
                            NAN when the command failed (timeout, link lost) */
    double detail;           /* on refusal: the limit that refused it (A, mm, Hz) */
} link_ack;

typedef struct link_stats {
    link_state state;
    uint64_t bytes_rx, bytes_tx;
    uint64_t frames;           /* good frames received */
    uint64_t samples;          /* samples received (and put in the ring) */
    uint64_t crc_errors;       /* frames failing their CRC */
    uint64_t bad_frames;       /* malformed frames (COBS, size, unknown id) */
    uint64_t dropped;          /* frames lost: gaps in the rig's sequence numbers */
    uint64_t stale;            /* duplicate or out-of-order frames discarded */
    uint64_t samples_lost;     /* gaps in the sample index (lost frames, rig overruns);
                                 a STREAM 0 then 1 is not one: the index starts afresh */
    uint64_t ring_overflow;    /* samples overwritten before the caller read them */
    uint64_t retries;          /* command resends */
    uint64_t cmd_failed;       /* commands never acknowledged */
    uint64_t faults;           /* FAULT frames received */
    uint64_t reconnects;       /* times the link came back UP after LOST */
    uint64_t proto_errors;     /* good frames contradicting the descriptor or the stream: an
                                 implausible sample index, an ACK outside the rig's clock, an
                                 unknown fault code (link_protocol_error: the latest) */
    uint64_t resyncs;          /* times the sample index was followed to a new place */
    uint64_t index_breaks;     /* times a SAMPLES frame's first_index was not the stream's next
                                 one (mod 2^32), forward or back, near or far: samples were
                                 lost or repeated (link_index_break: the latest, in words).
                                 A frame continuing the last break's is the same break. */
    uint64_t samples_repeated; /* samples sent again (their index had passed): dropped with
                                 their frame (its newer samples then count as lost) */
    uint64_t rig_restarts;     /* losses because the rig restarted (seq, uptime, NO_HELLO) */
    uint64_t acks;             /* commands acknowledged */
    double ack_rtt_min_s, ack_rtt_max_s, ack_rtt_sum_s; /* host s from the last sending to
                                 its ACK (mean = sum / acks) */
    int has_fault;
    proto_fault last_fault; /* the latest fault frame */
    double last_rx_s;       /* link_now() of the last good frame */
} link_stats;

typedef struct link_opts {
    /* the built-in virtual rig ("sim") only: */
    mount_params params; /* the mount it simulates (default nominal) */
    effect_set effects;  /* effects hidden in it (default none) */
    uint64_t seed;       /* its noise seed */
    double rate_hz;      /* its sample rate (default 10000) */
    /* every port: */
    int baud;              /* serial ports only (default 921600) */
    double open_timeout_s; /* handshake deadline in link_open (default 2 s) */
    size_t ring_samples;   /* sample ring capacity (default LINK_RING_DEFAULT) */
    int no_heartbeat;      /* tests: never send heartbeats, so the rig's watchdog trips */
} link_opts;

link_opts link_opts_default(void);

/* Open port (see the top of this file), do the handshake (HELLO, DESCRIPTOR,
 * version check) within opts->open_timeout_s, and return the link UP in *out.
 * opts may be NULL (defaults).  Errors: ML_ENOTFOUND no such port, ML_EIO
 * open/configure failed (OS text), ML_ETIMEOUT no DESCRIPTOR (or no first
 * HEARTBEAT after it: the rig's clock, which the first ACK is checked
 * against), ML_EPROTO a different protocol version or a descriptor outside drivers/peer's ranges
 * (the message names the field, its value and the accepted range), ML_ENOMEM. */
ml_status link_open(ml_link **out, const char *port, const link_opts *opts, ml_err *e);

/* Close the port (sending SAFE first when UP), stop a built-in rig, free all.
 * NULL is fine. */
void link_close(ml_link *l);

/* The descriptor to poll for input, or -1 while LOST with the port closed.
 * It may change after a reconnect: fetch it every turn. */
int link_fd(const ml_link *l);

/* Monotonic clock, s (CLOCK_MONOTONIC); what link_poll expects as now_s. */
double link_now(void);

/* Do all pending work without blocking: read what is there, decode, queue
 * samples/acks/faults, send due heartbeats and command (re)sends, detect
 * timeouts, reopen a lost port.  Returns LINK_EV_* flags (0: nothing new).
 * When it reports a change to LOST, *e (may be NULL) says why. */
int link_poll(ml_link *l, double now_s, ml_err *e);

link_state link_state_of(const ml_link *l);
/* The firmware name made text (drivers/peer: valid UTF-8, no control
 * characters, all 16 bytes kept), "" before UP.  Use it, not desc->fw, for
 * anything shown or stored. */
const char *link_fw_text(const ml_link *l);
/* The latest protocol error as a sentence, "" when none. */
const char *link_protocol_error(const ml_link *l);
/* The latest break in the sample index, in words ("" = none): "sample
 * index broke: first_index 2147483668 where 20 was next (-2147483648,
 * 2147483648 ahead mod 2^32): not where the rig's clock can be, frame
 * dropped" (under SWEEP_TEXT_LEN, so an event holds it whole). */
const char *link_index_break(const ml_link *l);
const proto_desc *link_desc(const ml_link *l); /* valid once UP has been reached */
void link_get_stats(const ml_link *l, link_stats *out);

/* Move up to max samples, oldest first, from the ring into buf; returns how
 * many.  Samples are never duplicated or reordered; every loss is counted in
 * the stats (samples_lost, ring_overflow). */
size_t link_read_samples(ml_link *l, link_sample *buf, size_t max);
/* Samples waiting in the ring. */
size_t link_samples_ready(const ml_link *l);

/* Queue a command (c->tag is ignored: the link assigns one and returns it in
 * *tag, which may be NULL).  Commands go out in order, one in flight at a
 * time, each resent after PROTO_ACK_TIMEOUT_S up to PROTO_RETRIES times; the
 * outcome arrives as a link_ack (LINK_EV_ACK).  Fails (ML_EINVAL) for a
 * non-command id, ML_ELINK when not UP, ML_ERANGE when LINK_CMDQ are queued. */
ml_status link_send(ml_link *l, const proto_cmd *c, uint16_t *tag, ml_err *e);

/* Next outcome, oldest first; returns 1 and fills *out, or 0 when none. */
int link_next_ack(ml_link *l, link_ack *out);
/* Next fault frame, oldest first; returns 1 and fills *out, or 0 when none. */
int link_next_fault(ml_link *l, proto_fault *out);
/* The latest ANC_STATUS (extension): 1 and *out, or 0 when none has come
 * since the link opened.  *count (may be NULL) counts those received. */
int link_anc_status(const ml_link *l, proto_anc_status *out, uint64_t *count);

/* Blocking convenience for the headless mode: send c and poll the link until
 * its ack arrives or timeout_s passes.  Samples keep flowing into the ring
 * meanwhile; other commands' acks stay queued.  Returns the ack's status
 * (refusals as ML_EINTERLOCK/ML_ERANGE/ML_EINVAL with a sentence naming the
 * command, the value and the limit).  ack may be NULL. */
ml_status link_command(ml_link *l, const proto_cmd *c, double timeout_s, link_ack *ack, ml_err *e);

/* Convenience constructors for link_send / link_command. */
proto_cmd link_cmd_test(mount_test t);
proto_cmd link_cmd_value(proto_msg id, double v); /* SET_BIAS A, SET_OSC A, SET_FREQ Hz, SET_SHAKER mm */
proto_cmd link_cmd_stream(int on);
proto_cmd link_cmd_sos(const sim_ctrl_sos *sos);
proto_cmd link_cmd_plain(proto_msg id); /* ZERO, SAFE */

/* A one-line description of a command for messages ("SET_BIAS 1.5 A"). */
void link_cmd_describe(const proto_cmd *c, char *buf, size_t len);

#endif
