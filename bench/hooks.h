/*
 * hooks.h - what the benchmarks (and their tests) drive below the public
 * API.  INTERNAL: only bench/ and tests/ include this header; the library's
 * public headers carry no benchmark code.
 *
 * The hooks themselves (bench/hooks.c) are built from the public API of
 * drivers/ and db/, plus drivers/rig_internal.h's port-less rig; they are
 * linked into build/mountlab-bench and into the tests that check them, never
 * into libmountlab.a.
 */
#ifndef ML_BENCH_HOOKS_H
#define ML_BENCH_HOOKS_H

#include <complex.h>
#include <stddef.h>
#include <stdint.h>

#include "core/ml_err.h"
#include "drivers/link.h"
#include "drivers/proto.h"
#include "drivers/rig.h"

/* Decode n wire bytes with a fresh decoder d and return the good frames
 * (the decoder-throughput figure times this over a buffer of encoded SAMPLES
 * frames). */
size_t bench_decode_buffer(const uint8_t *buf, size_t n, proto_decoder *d);

typedef struct bench_stream {
    double seconds; /* wall time streamed, s */
    double rate_hz; /* samples received per wall second */
    uint64_t samples, samples_lost, dropped, crc_errors, bad_frames, ring_overflow;
} bench_stream;

/* Sustained-rate measurement: open port (e.g. "sim" with opts->rate_hz set
 * to 10 or 50 kHz), stream for `seconds`, draining the ring as a console
 * would, and report the achieved rate and every loss counter (zero losses
 * is the pass mark). */
ml_status bench_link_stream(const char *port, const link_opts *opts, double seconds, bench_stream *out, ml_err *e);

/* The rig's real-time headroom: its whole per-sample work (simulation,
 * noise, quantisation, frame encoding) for sim_s simulated seconds of a
 * 1 A / 0.4 A / 40 Hz actuator test, as fast as it goes, without a port.
 * *rtf = simulated seconds per wall second (> 1: keeps up). */
ml_status bench_rig_headroom(const rig_opts *o, double sim_s, double *rtf, ml_err *e);

/* Adaptive cancellation on the port-less virtual rig (issue 24): the engine
 * mass at 20 Hz, 10 N, 1 A bias, settled 4 s; then SET_ANC with time constant
 * tau_s and the model's secondary path s (N/A); *t_s receives the rig-time
 * seconds until F_T at the frequency is 30 dB below its level at the start
 * (ANC_CONVERGED), NAN if not within 10 s. */
ml_status bench_anc_converge(const rig_opts *o, double tau_s, double complex s, double *t_s, ml_err *e);

/* Record nsamples synthetic samples (steps of 100k, values that need
 * float64) into a new session of the store at path through the live writer
 * (db/ingest), as fast as it takes them.  *rate = samples per second from the
 * first hand-in to the last commit; *max_latency_s = the worst
 * arrival-to-durable delay of any commit. */
ml_status bench_ingest(const char *path, size_t nsamples, double *rate, double *max_latency_s, ml_err *e);

#endif
