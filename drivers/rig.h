/*
 * rig.h - the virtual rig: a simulated microcontroller serving the protocol
 * (drivers/proto.h) on a pseudo-terminal.
 *
 * It runs core/sim.h's nonlinear simulation in real time at its advertised
 * sample rate (default 10 kHz), adds Gaussian sensor noise (0.05 N force,
 * 2e-4 mm displacement, 1e-3 A current, 0.05 m/s^2 acceleration; the noise
 * of tests/data/README.md) from a seeded core/rng.h stream, quantises
 * every channel to a 16-bit ADC over the ranges its descriptor advertises,
 * and streams the counts in SAMPLES frames of 25.  Effects of effects.md
 * can be hidden in it (rig_opts.effects, `mountlab rig --effect`).
 *
 * What it enforces, as firmware would (each refusal is a NAK in the ACK
 * and, for interlocks, a FAULT frame too):
 *   - oscillation amplitude strictly below the bias current;
 *   - bias + oscillation strictly below the air-gap current RIG_GAP_A;
 *   - bias, and bias + oscillation, within the coil rating RIG_COIL_A (2.6 A,
 *     physics.md); the simulation also clamps the instantaneous current to
 *     [0, RIG_COIL_A] (a controller asking for more: PROTO_FAULT_CLAMP);
 *   - shaker amplitude within RIG_TRAVEL_MM, frequency within RIG_FREQ_MAX_HZ;
 *   - plunger travel within RIG_PLUNGER_MM, else drive off (PROTO_FAULT_TRAVEL);
 *   - every refusal by a limit (status 1 or 2) also raises
 *     PROTO_FAULT_INTERLOCK whose value is the quantity the rule compared
 *     (bias + oscillation for the gap) and whose limit is the limit;
 *   - a watchdog, armed from power-up: PROTO_WATCHDOG_S (0.3 s) of console
 *     silence while anything is driven or streamed turns the drive off
 *     (current 0, shaker stopped) and raises PROTO_FAULT_WATCHDOG; the next
 *     frame from the console clears it (the drive stays off until commanded
 *     again).  Measured on the rig's sample clock, so "within 0.5 s" holds in
 *     the sample record itself.
 * Safe at power-up: no drive, no stream, and no command executed before a
 * HELLO (each is answered PROTO_ST_NO_HELLO).  HELLO resets it to safe:
 * drive off, not streaming, test stiffness; the console's sequence numbers
 * count from the HELLO's, and a command whose seq is not newer than the
 * last one seen is not executed (a resend of the last tag is re-ACKed).
 * SET_FREQ 0 is "no excitation": the oscillation and shaker amplitudes are
 * kept but not driven (never a frozen sine, a DC offset), the stop taking
 * effect at the sine's next zero crossing (no step in current or
 * displacement), and the ACK's detail says which oscillation amplitude is
 * held, A.
 * STREAM is idempotent: a STREAM 1 while streaming changes nothing (no
 * sample is skipped), and a STREAM 0 first sends the short batch it holds,
 * so the last sample before the ACK's sample index arrives.
 *
 * Two ways to run it: rig_run() serves on the calling thread until *stop
 * (`mountlab rig`); rig_start() serves on a new thread until rig_free()
 * (`--port sim`).  The console connects to rig_port(), a /dev/pts path.
 */
#ifndef ML_RIG_H
#define ML_RIG_H

#include <signal.h>
#include <stdint.h>

#include "core/effects.h"
#include "core/ml_err.h"
#include "core/params.h"
#include "core/sweep.h"
#include "drivers/proto.h"

#define RIG_RATE_DEFAULT 10000.0 /* Hz */
#define RIG_BATCH 25             /* samples per SAMPLES frame */
/* The hard limits are the project's one interlock table (core/sweep.h), so
 * the firmware refuses exactly what the script checker and the console do. */
#define RIG_COIL_A MOUNT_COIL_RATING_A       /* coil continuous rating, A */
#define RIG_GAP_A SWEEP_IL_GAP_A             /* bias + oscillation that closes the air gap, A */
#define RIG_TRAVEL_MM SWEEP_IL_SHAKER_MM     /* shaker amplitude limit, mm */
#define RIG_FREQ_MAX_HZ SWEEP_IL_FREQ_MAX_HZ /* highest excitation frequency, Hz */
#define RIG_PLUNGER_MM 3.0                   /* plunger travel limit, mm (the rig's own trip) */
#define RIG_EXCITER_N SWEEP_IL_EXCITER_N     /* engine-force amplitude limit, N (extension) */
#define RIG_RANGE_A 4.0                      /* ADC full scale: current +-4 A */
#define RIG_RANGE_MM 2.5                     /* displacement +-2.5 mm */
#define RIG_RANGE_N 500.0                    /* force +-500 N */
#define RIG_RANGE_MS2 500.0                  /* acceleration +-500 m/s^2 */
#define RIG_MAX_LAG_S 0.25                   /* behind real time by more than this: skip ahead (OVERRUN) */

typedef struct rig rig;

typedef struct rig_opts {
    mount_params params; /* the mount (default nominal) */
    effect_set effects;  /* hidden effects (default none) */
    uint64_t seed;       /* noise seed */
    double rate_hz;      /* sample rate, Hz (1000..50000) */
    int noise;           /* 1 (default): sensor noise on; 0: quantisation only */
    int trace_fd;        /* >= 0: one line per command received (not per resend),
                             "CMD VALUE STATUS" e.g. "SET_BIAS 1.5 ok", "SET_TEST
                             actuator ok", written as it is handled: what the rig
                             was told, for tests and audits.  -1 (default): none.
                             The caller owns the descriptor. */
} rig_opts;

rig_opts rig_opts_default(void);

typedef struct rig_stats {
    uint64_t samples;        /* samples simulated */
    uint64_t frames_tx;      /* frames written */
    uint64_t frames_dropped; /* frames not written: the console was not reading */
    uint64_t frames_rx;      /* good frames from the console */
    uint64_t crc_errors, bad_frames;
    uint64_t commands, refused;
    uint64_t stale; /* frames behind the console's sequence: not executed */
    uint64_t watchdog_trips;
    uint64_t overrun_samples; /* samples skipped to catch up with real time */
} rig_stats;

/* A new rig on a new pty pair (not yet serving).  ML_EINVAL for a bad rate,
 * ML_ERANGE / ML_EINVAL when the simulation refuses the parameters. */
ml_status rig_new(rig **out, const rig_opts *o, ml_err *e);

/* The pty path a console opens ("/dev/pts/7"). */
const char *rig_port(const rig *r);

/* Serve on this thread until *stop becomes non-zero (checked every few ms). */
ml_status rig_run(rig *r, volatile sig_atomic_t *stop, ml_err *e);

/* Serve on a new thread. */
ml_status rig_start(rig *r, ml_err *e);

/* Stop a started thread, close the pty, free.  NULL is fine. */
void rig_free(rig *r);

/* Counters (thread-safe snapshot). */
void rig_get_stats(rig *r, rig_stats *out);

#endif
