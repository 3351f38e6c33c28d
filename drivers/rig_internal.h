/*
 * rig_internal.h - the virtual rig without a port, for the benchmarks and the
 * tests.  INTERNAL: only bench/ and tests/ include this header; a console
 * talks to a rig through its pty (rig.h), never through these.
 *
 * A port-less rig does all of its per-sample work (simulation, noise, ADC
 * quantisation, SAMPLES and HEARTBEAT framing) with the bytes it would send
 * discarded: what its real-time headroom is measured on.
 */
#ifndef ML_RIG_INTERNAL_H
#define ML_RIG_INTERNAL_H

#include <stdint.h>

#include "drivers/proto.h"
#include "drivers/rig.h"

/* A rig with no pty and no thread (rig_free releases it).  ML_EINVAL for a
 * bad rate, as rig_new. */
ml_status rig_new_offline(rig **out, const rig_opts *o, ml_err *e);

/* Execute a command as if it had arrived (no ACK is sent); the rig's own
 * status for it (PROTO_ST_OK or the refusal). */
proto_status rig_offline_apply(rig *r, const proto_cmd *c);

/* nsamples samples of the rig's work, streaming whatever STREAM said (the
 * frames are made and dropped).  The caller is the console: the watchdog
 * sees no silence (it used to turn the drive off 0.3 s in). */
void rig_offline_run(rig *r, uint64_t nsamples);

/* The adaptive cancellation as an ANC_STATUS would report it now (extension,
 * issue 24): for the benchmark's convergence figure. */
void rig_offline_anc(const rig *r, proto_anc_status *out);

#endif
