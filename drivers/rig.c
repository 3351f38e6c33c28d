/*
 * rig.c - the virtual rig: protocol server, real-time pacing, sensors,
 * interlocks and watchdog around core/sim.
 *
 * The work is split so the part that decides (commands, interlocks, the
 * watchdog, sample generation) never touches a descriptor: it appends
 * frames to a byte queue, and the serving loop (rig_run) moves that queue
 * to the pty.  The benchmark drives the same deciding part with no pty.
 */
#include "drivers/rig.h"
#include "drivers/rig_internal.h"

#include <errno.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "core/anc.h"
#include "core/rng.h"
#include "core/sim.h"
#include "drivers/pty.h"

#define TXQ_CAP (64 * 1024)

struct rig {
    rig_opts o;
    double dt;
    proto_desc desc;
    sim_config cfg;
    sim *s;
    rng noise;
    rng noise_fe;  /* F_e's own stream: the other channels' noise is as it was */
    rng noise_anc; /* the force sensor's noise as the cancellation reads it */
    /* adaptive cancellation (SET_ANC, core/anc.h): adapted on every sample */
    anc anc;
    int anc_on;                /* configured (anc_init done): the envelope runs */
    anc_state anc_last;        /* state last reported */
    double anc_imin, anc_imax; /* coil current seen since the last report, A */
    /* pty */
    int master, keep;
    char path[128];
    /* protocol */
    proto_decoder dec;
    proto_seq rxseq; /* the console's sequence numbers, from its HELLO */
    uint16_t tx_seq;
    uint8_t txq[TXQ_CAP];
    size_t txn;
    /* state */
    uint64_t index; /* next sample index */
    int streaming;
    int hello;              /* a console has said HELLO since power-up: commands run */
    int tripped;            /* watchdog tripped and not yet cleared */
    uint64_t last_rx_index; /* index when the console was last heard */
    uint64_t heard_index;   /* the index of "now" on the wall clock, for frames read this turn */
    int have_last;          /* last command's tag and answer, for resends */
    uint16_t last_tag;
    uint8_t last_cmd;
    proto_ack last_ack;
    uint16_t fault_count;
    uint8_t last_fault;
    int clamp_active;
    int stopping; /* SET_FREQ 0 given: running on at stop_from_hz to a zero crossing */
    double stop_from_hz, prev_phase;
    uint64_t clamp_quiet;     /* samples since the clamp last bit */
    int sim_failed;           /* this simulation's written term went non-finite: reported,
                                drive off, nothing streamed until a new simulation
                                (SET_TEST or HELLO makes one) */
    double fail_line, fail_t; /* the MODEL fault's value and limit */
    double avg[2], offset[2]; /* displacement, force: running mean and tare */
    proto_samples batch;
    uint64_t hb_period; /* samples between heartbeats */
    double t_start;     /* wall clock at index_start */
    uint64_t index_start;
    /* thread */
    pthread_t thread;
    int started;
    atomic_int quit; /* rig_free asks a started thread to stop */
    pthread_mutex_t mu;
    rig_stats st;
};

rig_opts rig_opts_default(void)
{
    rig_opts o;
    memset(&o, 0, sizeof o);
    o.params = params_nominal();
    o.effects = effects_none();
    o.seed = 1;
    o.rate_hz = RIG_RATE_DEFAULT;
    o.noise = 1;
    o.trace_fd = -1;
    return o;
}

static double mono_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void desc_init(rig *r)
{
    proto_desc *d = &r->desc;
    memset(d, 0, sizeof *d);
    d->version = PROTO_VERSION;
    d->max_batch = RIG_BATCH;
    d->tests = 0x0F | 1u << TEST_TRANSMISSIBILITY; /* stiffness, actuator, tuning, plunger, transmissibility */
    d->caps = PROTO_CAP_ACCEL | PROTO_CAP_SOS | PROTO_CAP_SHAKER | PROTO_CAP_FORCE_E | PROTO_CAP_ANC;
    d->nchannels = (uint8_t)proto_channels_for(d->caps);
    d->sos_max = SIM_SOS_MAX < PROTO_SOS_MAX ? SIM_SOS_MAX : PROTO_SOS_MAX;
    d->rate_hz = (uint32_t)lround(r->o.rate_hz);
    memcpy(d->fw, "mountlab-vrig 1", 16);
    d->scale[0] = RIG_RANGE_A / 32767.0;
    d->scale[1] = RIG_RANGE_MM / 32767.0;
    d->scale[2] = RIG_RANGE_N / 32767.0;
    d->scale[3] = RIG_RANGE_MS2 / 32767.0;
    d->coil_limit_a = RIG_COIL_A;
    d->gap_current_a = RIG_GAP_A;
    d->travel_mm = RIG_TRAVEL_MM;
    d->freq_max_hz = RIG_FREQ_MAX_HZ;
    d->plunger_travel_mm = RIG_PLUNGER_MM;
}

/* --- output ----------------------------------------------------------------- */

static void send_frame(rig *r, proto_frame *f)
{
    uint8_t w[PROTO_MAX_WIRE];
    size_t n;
    f->seq = r->tx_seq++; /* a dropped frame still uses its number: the console counts it */
    if (proto_encode(f, w, sizeof w, &n) != PROTO_OK)
        return;
    if (r->txn + n > TXQ_CAP) {
        r->st.frames_dropped++;
        return;
    }
    memcpy(r->txq + r->txn, w, n);
    r->txn += n;
    r->st.frames_tx++;
}

/* Send the samples collected so far as a (possibly short) SAMPLES frame. */
static void flush_batch(rig *r)
{
    if (r->batch.count == 0)
        return;
    proto_frame f = {.id = PROTO_SAMPLES};
    f.u.samples = r->batch;
    send_frame(r, &f);
    r->batch.count = 0;
}

static void raise_fault(rig *r, proto_fault_code code, int active, double value, double limit)
{
    proto_frame f = {.id = PROTO_FAULT};
    if (active) {
        r->fault_count++;
        r->last_fault = (uint8_t)code;
    }
    f.u.fault = (proto_fault){(uint8_t)code, (uint8_t)active, r->fault_count, (uint32_t)r->index, value, limit};
    send_frame(r, &f);
}

static void send_heartbeat(rig *r)
{
    proto_frame f = {.id = PROTO_HEARTBEAT};
    const sim_drive *d = &r->cfg.drive;
    f.u.hb.uptime_ms = (uint32_t)(r->index * 1000 / r->desc.rate_hz);
    f.u.hb.flags =
        (uint8_t)((r->streaming ? PROTO_HB_STREAMING : 0) |
                  (d->bias_a > 0 || d->osc_a > 0 || d->disp_mm > 0 || d->force_n > 0 ? PROTO_HB_DRIVE : 0) |
                  (r->tripped ? PROTO_HB_TRIPPED : 0));
    f.u.hb.last_fault = r->last_fault;
    f.u.hb.fault_count = r->fault_count;
    f.u.hb.sample_index = (uint32_t)r->index;
    send_frame(r, &f);
}

/* --- adaptive cancellation ------------------------------------------------------ */

/* The interlocks' limit on the cancellation's amplitude |W|, A: the
 * oscillating part of the coil current below the bias, bias + oscillation
 * below the gap-closing current and within the rating (with whatever
 * oscillation the test drives already counted), 2% inside each. */
static double anc_limit(const rig *r)
{
    const sim_drive *d = &r->cfg.drive;
    mount_test t = r->cfg.drive.test; /* the oscillation set-point is driven only where the test drives the coil */
    double osc = t == TEST_ACTUATOR || t == TEST_PLUNGER ? d->osc_a : 0;
    double w = d->bias_a - osc;
    w = fmin(w, RIG_GAP_A - d->bias_a - osc);
    w = fmin(w, RIG_COIL_A - d->bias_a - osc);
    return 0.98 * w;
}

static void send_anc_status(rig *r)
{
    proto_frame f = {.id = PROTO_ANC_STATUS};
    f.u.anc = (proto_anc_status){(uint8_t)r->anc.state, (uint8_t)r->anc.why, (uint32_t)r->index,
                                 r->anc.w_re,           r->anc.w_im,         r->anc.env_re,
                                 r->anc.env_im,         r->anc.c.w_max_a,    anc_start_amp(&r->anc)};
    send_frame(r, &f);
}

/* One trace line per change of the cancellation's state: what the rig did
 * and the coil current it drove meanwhile (the proof that no interlock was
 * crossed is in these numbers and in the streamed current). */
static void trace_anc(rig *r)
{
    if (r->o.trace_fd >= 0) {
        char line[200];
        double w = sqrt(r->anc.w_re * r->anc.w_re + r->anc.w_im * r->anc.w_im);
        int n =
            snprintf(line, sizeof line, "ANC %s %s |W| %.6g A limit %.6g A |F_T| %.6g N current %.6g..%.6g A\n",
                     anc_state_name(r->anc.state), anc_why_name(r->anc.why), w, r->anc.c.w_max_a,
                     anc_error_amp(&r->anc), r->anc_imin, r->anc_imax);
        if (n > 0 && write(r->o.trace_fd, line, (size_t)n < sizeof line ? (size_t)n : sizeof line - 1) < 0)
            n = 0; /* a trace that cannot be written must not stop the rig */
    }
    r->anc_imin = INFINITY;
    r->anc_imax = -INFINITY;
}

static void anc_off(rig *r)
{
    if (!r->anc_on)
        return;
    anc_stop(&r->anc);
    sim_set_current_offset(r->s, 0);
    if (r->anc.state != r->anc_last) {
        r->anc_last = r->anc.state;
        send_anc_status(r);
        trace_anc(r);
    }
}

/* SET_ANC: start (or retune) and stop. */
static proto_status apply_anc(rig *r, const proto_anc *a, double *detail, double *compared)
{
    if (!a->on) {
        anc_off(r);
        return PROTO_ST_OK;
    }
    if (!isfinite(a->tau_s) || !(a->tau_s > 0) || !isfinite(a->s_re) || !isfinite(a->s_im) ||
        !(a->s_re * a->s_re + a->s_im * a->s_im > 0))
        return PROTO_ST_BADARG;
    double w = anc_limit(r);
    if (!(w > 0))
        return *compared = r->cfg.drive.bias_a, *detail = 0, PROTO_ST_INTERLOCK; /* no room under the bias */
    int adapting = r->anc_on && r->anc.state != ANC_OFF && r->anc.state != ANC_DIVERGED;
    if (adapting) { /* the frequency moved: a new estimate, W kept */
        r->anc.c.tau_s = a->tau_s;
        r->anc.c.w_max_a = w;
        anc_retune(&r->anc, a->s_re, a->s_im);
        return PROTO_ST_OK;
    }
    anc_config c = {r->o.rate_hz, a->tau_s, a->s_re, a->s_im, w, 3.0, 1.0};
    if (anc_init(&r->anc, &c) != 0)
        return PROTO_ST_BADARG;
    anc_start(&r->anc);
    r->anc_on = 1;
    r->anc_last = ANC_OFF;
    r->anc_imin = INFINITY;
    r->anc_imax = -INFINITY;
    return PROTO_ST_OK;
}

/* --- commands ------------------------------------------------------------------ */

/* The drive the simulation runs: the set-points, except that frequency 0
 * means no excitation at all.  The oscillation and shaker amplitudes are
 * kept (a later SET_FREQ applies them) but not driven: a sine at 0 Hz is a
 * frozen phase, a DC offset of up to the amplitude on the coil.  The stop
 * itself waits for the sine's next zero crossing (r->stopping: within half a
 * period), so neither stopping nor starting again is a step in current or
 * displacement. */
static void apply_drive(rig *r)
{
    sim_drive d = r->cfg.drive;
    if (r->stopping)
        d.freq_hz = r->stop_from_hz;
    else if (d.freq_hz == 0)
        d.osc_a = d.disp_mm = d.force_n = 0;
    sim_set_drive(r->s, &d);
}

/* Called after every sample while stopping: at a zero crossing of the
 * excitation's sine (its phase passing 0 or pi) the stop takes effect. */
static void stop_at_zero(rig *r)
{
    double ph = sim_phase(r->s);
    int crossed = ph < r->prev_phase || (r->prev_phase < M_PI && ph >= M_PI);
    r->prev_phase = ph;
    if (crossed) {
        r->stopping = 0;
        apply_drive(r);
    }
}

static int drive_on(const rig *r)
{
    const sim_drive *d = &r->cfg.drive;
    return d->bias_a > 0 || d->osc_a > 0 || d->disp_mm > 0 || d->force_n > 0;
}

static void anc_off(rig *r);

static void drive_off(rig *r)
{
    anc_off(r);
    r->cfg.drive.bias_a = r->cfg.drive.osc_a = r->cfg.drive.disp_mm = r->cfg.drive.force_n = 0;
    r->stopping = 0; /* at once: nothing to be smooth about */
    apply_drive(r);
}

static int rebuild_sim(rig *r, mount_test t)
{
    sim_config c = r->cfg;
    c.drive.test = t;
    /* the clocked effects keep the rig's clock: the next sample is index r->index */
    c.clock0_s = ((double)r->index - 1) * r->dt;
    sim *s;
    if (sim_new(&s, &c, r->dt, NULL) != ML_OK)
        return -1;
    sim_warm_start(s);
    sim_free(r->s);
    r->s = s;
    r->cfg = c;
    r->stopping = 0; /* a new simulation: its own phase */
    r->sim_failed = 0;
    apply_drive(r);
    return 0;
}

/* Check and apply one command; returns its status, *detail the limit and
 * *compared the quantity checked against it (refusals by a limit). */
static proto_status apply(rig *r, const proto_cmd *c, double *detail, double *compared)
{
    sim_drive d = r->cfg.drive;
    double v = c->u.value;
    *detail = 0;
    *compared = NAN;
    switch (c->id) {
    case PROTO_SET_TEST:
        if (c->u.test >= 8 || !mount_test_on_rig((mount_test)c->u.test) || !(r->desc.tests & (1u << c->u.test)))
            return PROTO_ST_UNSUPPORTED;
        if ((c->u.test != r->cfg.drive.test || r->sim_failed) && rebuild_sim(r, (mount_test)c->u.test) != 0)
            return PROTO_ST_RANGE;
        if (r->anc_on) { /* which oscillation is driven follows the test */
            r->anc.c.w_max_a = anc_limit(r);
            if (!(r->anc.c.w_max_a > 0))
                anc_off(r);
        }
        return PROTO_ST_OK;
    /* Each refusal by a limit sets *compared to the quantity the rule
     * compared (bias + oscillation for the gap and the rating), which the
     * FAULT frame reports beside the limit. */
    case PROTO_SET_BIAS:
        if (!isfinite(v) || v < 0)
            return PROTO_ST_BADARG;
        if (v > RIG_COIL_A)
            return *compared = v, *detail = RIG_COIL_A, PROTO_ST_RANGE;
        if (d.osc_a > 0 && d.osc_a >= v)
            return *compared = v, *detail = d.osc_a, PROTO_ST_INTERLOCK; /* bias must exceed osc */
        if (v + d.osc_a >= RIG_GAP_A)
            return *compared = v + d.osc_a, *detail = RIG_GAP_A, PROTO_ST_INTERLOCK;
        d.bias_a = v;
        break;
    case PROTO_SET_OSC:
        if (!isfinite(v) || v < 0)
            return PROTO_ST_BADARG;
        if (d.bias_a + v > RIG_COIL_A)
            return *compared = d.bias_a + v, *detail = RIG_COIL_A, PROTO_ST_RANGE;
        if (v > 0 && v >= d.bias_a)
            return *compared = v, *detail = d.bias_a, PROTO_ST_INTERLOCK;
        if (d.bias_a + v >= RIG_GAP_A)
            return *compared = d.bias_a + v, *detail = RIG_GAP_A, PROTO_ST_INTERLOCK;
        d.osc_a = v;
        break;
    case PROTO_SET_FREQ:
        if (!isfinite(v) || v < 0)
            return PROTO_ST_BADARG;
        if (v > RIG_FREQ_MAX_HZ)
            return *compared = v, *detail = RIG_FREQ_MAX_HZ, PROTO_ST_RANGE;
        d.freq_hz = v;
        break;
    case PROTO_SET_SHAKER:
        if (!isfinite(v) || v < 0)
            return PROTO_ST_BADARG;
        if (v > RIG_TRAVEL_MM)
            return *compared = v, *detail = RIG_TRAVEL_MM, PROTO_ST_RANGE;
        d.disp_mm = v;
        break;
    case PROTO_SET_FORCE:
        if (!isfinite(v) || v < 0)
            return PROTO_ST_BADARG;
        if (v > RIG_EXCITER_N)
            return *compared = v, *detail = RIG_EXCITER_N, PROTO_ST_RANGE;
        d.force_n = v;
        break;
    case PROTO_SET_SOS: {
        const proto_sos *q = &c->u.sos;
        if (q->nsec > r->desc.sos_max)
            return *detail = r->desc.sos_max, PROTO_ST_BADARG;
        sim_ctrl_sos so = {.nsec = q->nsec, .gain = q->gain};
        if (!isfinite(q->gain))
            return PROTO_ST_BADARG;
        for (int k = 0; k < q->nsec; k++)
            for (int j = 0; j < 3; j++) {
                if (!isfinite(q->b[k][j]) || !isfinite(q->a[k][j]) || (j == 0 && q->a[k][0] != 1.0))
                    return PROTO_ST_BADARG;
                so.b[k][j] = q->b[k][j];
                so.a[k][j] = q->a[k][j];
            }
        r->cfg.sos = so;
        sim_set_sos(r->s, &so);
        return PROTO_ST_OK;
    }
    case PROTO_STREAM:
        /* Idempotent, as firmware must be: a STREAM 1 while streaming (the
         * console sends one with every program) changes nothing.  Resetting
         * the batch here threw away up to RIG_BATCH - 1 samples whose index
         * was already spent, which the console counted as lost.  A stop
         * sends the short batch it holds, before the ACK, so every sample
         * up to the stop arrives. */
        if (c->u.on && r->sim_failed) { /* nothing good to stream: say why again */
            raise_fault(r, PROTO_FAULT_MODEL, 1, r->fail_line, r->fail_t);
            return PROTO_ST_OK;
        }
        if (c->u.on && !r->streaming)
            r->batch.count = 0;
        else if (!c->u.on && r->streaming)
            flush_batch(r);
        r->streaming = c->u.on != 0;
        return PROTO_ST_OK;
    case PROTO_ZERO:
        r->offset[0] = r->avg[0];
        r->offset[1] = r->avg[1];
        return PROTO_ST_OK;
    case PROTO_SAFE:
        drive_off(r);
        return PROTO_ST_OK;
    case PROTO_SET_ANC:
        return apply_anc(r, &c->u.anc, detail, compared);
    default:
        return PROTO_ST_UNSUPPORTED;
    }
    if (c->id == PROTO_SET_FREQ) {
        double running = r->stopping ? r->stop_from_hz : r->cfg.drive.freq_hz;
        r->stopping = v == 0 && running > 0 && (d.osc_a > 0 || d.disp_mm > 0 || d.force_n > 0);
        r->stop_from_hz = running;
        r->prev_phase = sim_phase(r->s);
    }
    r->cfg.drive = d;
    apply_drive(r);
    if (r->anc_on && (c->id == PROTO_SET_BIAS || c->id == PROTO_SET_OSC)) {
        r->anc.c.w_max_a = anc_limit(r); /* the disc follows the set-points */
        if (!(r->anc.c.w_max_a > 0))
            anc_off(r);
    }
    if (c->id == PROTO_SET_FREQ && v == 0) {
        anc_off(r); /* no excitation, nothing to cancel */
    }
    if (c->id == PROTO_SET_FREQ && v == 0)
        *detail = d.osc_a; /* says so: this oscillation amplitude is held, not driven, A */
    return PROTO_ST_OK;
}

/* One line of the trace: the command as the rig decoded it (%.9g: a float
 * off the wire prints exactly) and how it answered. */
static void trace_command(const rig *r, const proto_cmd *c, proto_status st)
{
    if (r->o.trace_fd < 0)
        return;
    const proto_msg_desc *md = proto_msg_find(c->id);
    char line[160];
    int n;
    switch (c->id) {
    case PROTO_SET_BIAS:
    case PROTO_SET_OSC:
    case PROTO_SET_FREQ:
    case PROTO_SET_SHAKER:
    case PROTO_SET_FORCE:
        n = snprintf(line, sizeof line, "%s %.9g %s\n", md ? md->name : "?", c->u.value, proto_status_str(st));
        break;
    case PROTO_SET_TEST:
        n = snprintf(line, sizeof line, "%s %s %s\n", md ? md->name : "?", mount_test_name((mount_test)c->u.test),
                     proto_status_str(st));
        break;
    case PROTO_STREAM:
        n = snprintf(line, sizeof line, "%s %d %s\n", md ? md->name : "?", c->u.on ? 1 : 0, proto_status_str(st));
        break;
    default:
        n = snprintf(line, sizeof line, "%s - %s\n", md ? md->name : "?", proto_status_str(st));
    }
    if (n > 0 && write(r->o.trace_fd, line, (size_t)n < sizeof line ? (size_t)n : sizeof line - 1) < 0)
        return; /* a trace that cannot be written must not stop the rig */
}

static void handle_command(rig *r, const proto_cmd *c, int stale)
{
    proto_frame f = {.id = PROTO_ACK};
    if (r->have_last && c->tag == r->last_tag && c->id == r->last_cmd) {
        f.u.ack = r->last_ack; /* a resend: our ACK was lost; answer again, do not redo */
        send_frame(r, &f);
        return;
    }
    if (stale) {
        r->st.stale++; /* an old frame again, not the last command: never executed twice */
        return;
    }
    if (!r->hello) {
        /* Power-up: nothing runs before a console's HELLO, and the refusal
         * tells a console that thought it had a session that the rig reset. */
        r->st.refused++;
        f.u.ack = (proto_ack){c->tag, c->id, PROTO_ST_NO_HELLO, (uint32_t)r->index, 0};
        send_frame(r, &f);
        return;
    }
    double detail, compared;
    r->st.commands++;
    proto_status st = apply(r, c, &detail, &compared);
    trace_command(r, c, st);
    f.u.ack = (proto_ack){c->tag, c->id, (uint8_t)st, (uint32_t)r->index, detail};
    r->have_last = 1;
    r->last_tag = c->tag;
    r->last_cmd = c->id;
    r->last_ack = f.u.ack;
    send_frame(r, &f);
    if (st != PROTO_ST_OK) {
        r->st.refused++;
        if (st == PROTO_ST_INTERLOCK || (st == PROTO_ST_RANGE && isfinite(compared)))
            raise_fault(r, PROTO_FAULT_INTERLOCK, 1, compared, detail);
    }
}

static void handle_frame(rig *r, const proto_frame *f)
{
    r->st.frames_rx++;
    /* heard now: at the index the wall clock is at, not the one the rig has
       computed up to (after a stall of its own it catches up, and the
       console's frames waiting meanwhile were sent during that time) */
    r->last_rx_index = r->heard_index > r->index ? r->heard_index : r->index;
    if (r->tripped) {
        r->tripped = 0;
        raise_fault(r, PROTO_FAULT_WATCHDOG, 0, 0, PROTO_WATCHDOG_S);
    }
    const proto_msg_desc *md = proto_msg_find(f->id);
    if (f->id == PROTO_HELLO) {
        /* A HELLO starts a session whatever its seq (a restarted console
         * counts from 0 again): the console's count starts here. */
        uint32_t gap;
        r->rxseq.started = 0;
        proto_seq_check(&r->rxseq, f->seq, &gap);
        proto_frame d = {.id = PROTO_DESCRIPTOR};
        drive_off(r);
        r->streaming = 0;
        r->batch.count = 0; /* a new session: the old one's partial batch is nobody's */
        r->hello = 1;
        r->have_last = 0;
        if (r->cfg.drive.test != TEST_STIFFNESS || r->sim_failed) /* a new console: a fresh simulation */
            rebuild_sim(r, TEST_STIFFNESS);
        d.u.desc = r->desc;
        send_frame(r, &d);
        return;
    }
    uint32_t gap;
    int stale = !proto_seq_check(&r->rxseq, f->seq, &gap);
    if (md && md->is_command && (md->dir & PROTO_DIR_C2R))
        handle_command(r, &f->u.cmd, stale);
    else if (stale)
        r->st.stale++;
    /* HEARTBEAT: being heard is all it is for */
}

/* --- samples -------------------------------------------------------------------- */

static int16_t adc(double v, double scale)
{
    double c = nearbyint(v / scale);
    if (c > 32767)
        c = 32767;
    if (c < -32767)
        c = -32767;
    return (int16_t)c;
}

/* Armed from power-up, not from the first HELLO: whatever is driving or
 * streaming stops when no console has been heard for PROTO_WATCHDOG_S.  With
 * nothing to stop (the state at power-up) there is nothing to trip. */
static void watchdog(rig *r)
{
    if (r->tripped || !(drive_on(r) || r->streaming))
        return;
    if (r->index <= r->last_rx_index)
        return;
    double silent = (double)(r->index - r->last_rx_index) / r->o.rate_hz;
    if (silent > PROTO_WATCHDOG_S) {
        drive_off(r);
        r->tripped = 1;
        r->st.watchdog_trips++;
        raise_fault(r, PROTO_FAULT_WATCHDOG, 1, silent, PROTO_WATCHDOG_S);
    }
}

/* A written effect's term that is not finite (core/sim's sim_status): the
 * rig says so once (a MODEL fault: the file's line, the simulated time;
 * the whole message in the trace) and turns its drive and stream off, so
 * the console never receives the zeros the failed simulation reads. */
static void sim_failure(rig *r)
{
    ml_err e = {0};
    if (r->sim_failed || sim_status(r->s, &e) == ML_OK)
        return;
    r->sim_failed = 1;
    flush_batch(r); /* the samples before the failure are good */
    drive_off(r);
    r->streaming = 0;
    double line = NAN, t = (double)r->index * r->dt;
    const char *colon = strchr(e.msg, ':');
    if (colon) /* "FILE:LINE: ..." */
        line = strtod(colon + 1, NULL);
    r->fail_line = line, r->fail_t = t;
    raise_fault(r, PROTO_FAULT_MODEL, 1, line, t);
    if (r->o.trace_fd >= 0) {
        char msg[ML_ERR_MSG + 32];
        int n = snprintf(msg, sizeof msg, "FAULT model %s\n", e.msg);
        if (n > 0 && write(r->o.trace_fd, msg, (size_t)n < sizeof msg ? (size_t)n : sizeof msg - 1) < 0) {
            /* the trace is for people; the FAULT frame is the report */
        }
    }
}

static void one_sample(rig *r)
{
    watchdog(r);
    sim_sample o;
    int adapt = r->anc_on && r->anc.state != ANC_OFF && r->anc.state != ANC_DIVERGED;
    if (adapt) { /* the cancellation's current, held over this sample */
        double ph = sim_phase(r->s);
        sim_set_current_offset(r->s, anc_output(&r->anc, cos(ph), sin(ph)));
    }
    sim_step(r->s, &o);
    sim_failure(r);
    if (r->anc_on) {
        double ph = sim_phase(r->s), nz = r->o.noise ? 0.05 * rng_normal(&r->noise_anc) : 0;
        anc_update(&r->anc, o.force_n - r->offset[1] + nz, cos(ph), sin(ph));
        r->anc_imin = fmin(r->anc_imin, o.current_a);
        r->anc_imax = fmax(r->anc_imax, o.current_a);
        if (r->anc.state != r->anc_last) {
            if (r->anc.state == ANC_DIVERGED)
                sim_set_current_offset(r->s, 0);
            r->anc_last = r->anc.state;
            send_anc_status(r);
            trace_anc(r);
        }
    }
    if (r->stopping)
        stop_at_zero(r);
    r->st.samples++;
    const sim_drive *d = &r->cfg.drive;
    int clamped = o.current_a >= RIG_COIL_A * (1 - 1e-12) || (o.current_a <= 0 && d->bias_a > 0);
    if (clamped) {
        r->clamp_quiet = 0;
        if (!r->clamp_active) {
            r->clamp_active = 1;
            raise_fault(r, PROTO_FAULT_CLAMP, 1, o.current_a, RIG_COIL_A);
        }
    } else if (r->clamp_active && ++r->clamp_quiet > r->hb_period) {
        r->clamp_active = 0;
        raise_fault(r, PROTO_FAULT_CLAMP, 0, o.current_a, RIG_COIL_A);
    }
    if (fabs(o.x_s) > RIG_PLUNGER_MM && drive_on(r)) {
        drive_off(r);
        raise_fault(r, PROTO_FAULT_TRAVEL, 1, o.x_s, RIG_PLUNGER_MM);
    }
    double a = 1.0 / (0.05 * r->o.rate_hz); /* 50 ms running mean for ZERO */
    r->avg[0] += a * (o.disp_mm - r->avg[0]);
    r->avg[1] += a * (o.force_n - r->avg[1]);
    if (r->streaming && !r->sim_failed) {
        double nz = r->o.noise ? 1.0 : 0.0;
        proto_samples *b = &r->batch;
        if (b->count == 0)
            b->first_index = (uint32_t)r->index;
        int16_t *v = b->v[b->count++];
        v[0] = adc(o.current_a + nz * 1e-3 * rng_normal(&r->noise), r->desc.scale[0]);
        v[1] = adc(o.disp_mm - r->offset[0] + nz * 2e-4 * rng_normal(&r->noise), r->desc.scale[1]);
        v[2] = adc(o.force_n - r->offset[1] + nz * 0.05 * rng_normal(&r->noise), r->desc.scale[2]);
        v[3] = adc(o.accel_ms2 + nz * 0.05 * rng_normal(&r->noise), r->desc.scale[3]);
        v[4] = adc(o.fe_n + nz * 0.05 * rng_normal(&r->noise_fe), r->desc.scale[2]); /* F_e: the force scale */
        b->nchannels = r->desc.nchannels;
        if (b->count == RIG_BATCH)
            flush_batch(r);
    }
    r->index++;
    if (r->index % r->hb_period == 0) {
        send_heartbeat(r);
        if (r->anc_on && r->anc.state != ANC_OFF)
            send_anc_status(r);
    }
}

/* --- life cycle ------------------------------------------------------------------- */

static ml_status rig_init(rig *r, const rig_opts *o, ml_err *e)
{
    memset(r, 0, sizeof *r);
    r->o = o ? *o : rig_opts_default();
    r->master = r->keep = -1;
    if (!(r->o.rate_hz >= 1000 && r->o.rate_hz <= 50000))
        return ml_err_set(e, ML_EINVAL, "rig sample rate %g Hz is outside 1000..50000", r->o.rate_hz);
    r->dt = 1.0 / r->o.rate_hz;
    r->hb_period = (uint64_t)llround(PROTO_HEARTBEAT_S * r->o.rate_hz);
    desc_init(r);
    r->cfg = sim_config_default();
    r->cfg.p = r->o.params;
    r->cfg.eff = r->o.effects;
    r->cfg.drive.test = TEST_STIFFNESS;
    r->cfg.drive.bias_a = 0;
    r->cfg.current_limit_a = RIG_COIL_A;
    r->cfg.clock0_s = -r->dt; /* sample index i is at i/rate, as the link stamps it */
    if (sim_new(&r->s, &r->cfg, r->dt, e) != ML_OK)
        return ml_err_prefix(e, "virtual rig: ");
    sim_warm_start(r->s);
    rng_seed(&r->noise, r->o.seed);
    rng_seed(&r->noise_fe, r->o.seed ^ 0x5ee0f0e5ull);
    rng_seed(&r->noise_anc, r->o.seed ^ 0xa9c0a9c0ull);
    proto_decoder_init(&r->dec);
    pthread_mutex_init(&r->mu, NULL);
    return ML_OK;
}

ml_status rig_new(rig **out, const rig_opts *o, ml_err *e)
{
    rig *r = malloc(sizeof *r);
    if (!r)
        return ml_err_set(e, ML_ENOMEM, "virtual rig: out of memory");
    ml_status st = rig_init(r, o, e);
    if (st == ML_OK)
        st = pty_open_pair(&r->master, &r->keep, r->path, sizeof r->path, e);
    if (st != ML_OK) {
        sim_free(r->s);
        free(r);
        return st;
    }
    *out = r;
    return ML_OK;
}

const char *rig_port(const rig *r) { return r->path; }

static void read_input(rig *r)
{
    uint8_t buf[4096];
    for (;;) {
        ssize_t n = pty_read(r->master, buf, sizeof buf, NULL);
        if (n <= 0)
            return;
        for (ssize_t i = 0; i < n; i++) {
            proto_frame f;
            if (proto_decoder_push(&r->dec, buf[i], &f) == PROTO_OK)
                handle_frame(r, &f);
        }
    }
}

static void flush_tx(rig *r)
{
    size_t done = 0;
    while (done < r->txn) {
        ssize_t n = pty_write(r->master, r->txq + done, r->txn - done, NULL);
        if (n <= 0)
            break;
        done += (size_t)n;
    }
    memmove(r->txq, r->txq + done, r->txn - done);
    r->txn -= done;
}

/* One turn: input, then the samples that are due, then output. */
static void turn(rig *r)
{
    double now = mono_s();
    uint64_t due = r->index_start + (uint64_t)((now - r->t_start) * r->o.rate_hz);
    r->heard_index = due;
    read_input(r);
    uint64_t lag_max = (uint64_t)(RIG_MAX_LAG_S * r->o.rate_hz);
    if (due > r->index + lag_max) {
        /* the machine stalled us: skip ahead rather than fall ever further behind */
        uint64_t skip = due - r->index - RIG_BATCH;
        flush_batch(r); /* what was made is sent; only the skipped samples are lost */
        r->index += skip;
        if (r->last_rx_index < r->index)
            r->last_rx_index += skip; /* our stall is not the console's silence */
        r->st.overrun_samples += skip;
        raise_fault(r, PROTO_FAULT_OVERRUN, 1, (double)skip, (double)lag_max);
    }
    while (r->index < due)
        one_sample(r);
    flush_tx(r);
    r->st.crc_errors = r->dec.crc_errors;
    r->st.bad_frames = r->dec.bad_frames;
}

ml_status rig_run(rig *r, volatile sig_atomic_t *stop, ml_err *e)
{
    (void)e;
    r->t_start = mono_s();
    r->index_start = r->index;
    while (!*stop && !atomic_load(&r->quit)) {
        pthread_mutex_lock(&r->mu);
        turn(r);
        uint64_t next = r->index + RIG_BATCH;
        double wait = r->t_start + (double)(next - r->index_start) / r->o.rate_hz - mono_s();
        int txpend = r->txn > 0;
        pthread_mutex_unlock(&r->mu);
        int ms = wait <= 0 ? 0 : (int)ceil(wait * 1e3);
        if (ms > 10)
            ms = 10;
        struct pollfd p = {r->master, (short)(POLLIN | (txpend ? POLLOUT : 0)), 0};
        if (poll(&p, 1, ms) < 0 && errno != EINTR)
            return ml_err_set(e, ML_EIO, "virtual rig: poll: %s", strerror(errno));
    }
    return ML_OK;
}

static void *rig_thread(void *arg)
{
    rig *r = arg;
    static volatile sig_atomic_t never;
    rig_run(r, &never, NULL);
    return NULL;
}

ml_status rig_start(rig *r, ml_err *e)
{
    atomic_store(&r->quit, 0);
    if (pthread_create(&r->thread, NULL, rig_thread, r) != 0)
        return ml_err_set(e, ML_EIO, "virtual rig: cannot start its thread");
    r->started = 1;
    return ML_OK;
}

void rig_free(rig *r)
{
    if (!r)
        return;
    if (r->started) {
        atomic_store(&r->quit, 1);
        pthread_join(r->thread, NULL);
    }
    pty_close(r->keep);
    pty_close(r->master);
    sim_free(r->s);
    pthread_mutex_destroy(&r->mu);
    free(r);
}

void rig_get_stats(rig *r, rig_stats *out)
{
    pthread_mutex_lock(&r->mu);
    *out = r->st;
    pthread_mutex_unlock(&r->mu);
}

/* --- without a port (drivers/rig_internal.h) ------------------------------------ */

ml_status rig_new_offline(rig **out, const rig_opts *o, ml_err *e)
{
    *out = NULL;
    rig *r = malloc(sizeof *r);
    if (!r)
        return ml_err_set(e, ML_ENOMEM, "virtual rig: out of memory");
    ml_status st = rig_init(r, o, e);
    if (st != ML_OK) {
        sim_free(r->s);
        free(r);
        return st;
    }
    *out = r;
    return ML_OK;
}

void rig_offline_anc(const rig *r, proto_anc_status *out)
{
    *out = (proto_anc_status){(uint8_t)r->anc.state, (uint8_t)r->anc.why, (uint32_t)r->index,
                              r->anc.w_re,           r->anc.w_im,         r->anc.env_re,
                              r->anc.env_im,         r->anc.c.w_max_a,    anc_start_amp(&r->anc)};
}

proto_status rig_offline_apply(rig *r, const proto_cmd *c)
{
    double detail, compared;
    return apply(r, c, &detail, &compared);
}

void rig_offline_run(rig *r, uint64_t nsamples)
{
    r->streaming = 1;
    for (uint64_t k = 0; k < nsamples; k++) {
        r->last_rx_index = r->index; /* no port, no silence: the caller is the console */
        one_sample(r);
        if (r->txn > TXQ_CAP / 2)
            r->txn = 0; /* no port: the bytes are made, then discarded */
    }
}
