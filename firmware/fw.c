/*
 * fw.c - the firmware's deciding part: commands, interlocks, watchdog,
 * faults, sine, controller, tare and sample batching (see fw.h).
 *
 * Written for a Cortex-M4F: single-precision float in the sampling path
 * (the FPU has no double), the 32-bit phase accumulator and the sine table
 * in integers, doubles only where a command's value is checked (rare).
 */
#include "firmware/fw.h"

#include <math.h>
#include <string.h>

#include "core/mount.h"
#include "core/sweep.h"

#define LOAD(p) __atomic_load_n((p), __ATOMIC_ACQUIRE)
#define STORE(p, v) __atomic_store_n((p), (v), __ATOMIC_RELEASE)

static void desc_init(fw *f)
{
    proto_desc *d = &f->desc;
    memset(d, 0, sizeof *d);
    d->version = PROTO_VERSION;
    d->max_batch = 25;
    d->tests = 0x0F; /* stiffness, actuator, tuning, plunger */
    d->caps = PROTO_CAP_ACCEL | PROTO_CAP_SOS | PROTO_CAP_SHAKER | PROTO_CAP_ANC;
    if (f->cfg.engine_force) { /* extension: the engine mass, its exciter and F_e */
        d->tests |= 1u << TEST_TRANSMISSIBILITY;
        d->caps |= PROTO_CAP_FORCE_E;
    }
    d->nchannels = (uint8_t)proto_channels_for(d->caps);
    d->sos_max = PROTO_SOS_MAX;
    d->rate_hz = f->cfg.rate_hz;
    memcpy(d->fw, f->cfg.fw_name, PROTO_FW_LEN);
    for (int c = 0; c < PROTO_CHANNELS; c++)
        d->scale[c] = f->cfg.scale[c];
    d->coil_limit_a = MOUNT_COIL_RATING_A;
    d->gap_current_a = SWEEP_IL_GAP_A;
    d->travel_mm = SWEEP_IL_SHAKER_MM;
    d->freq_max_hz = SWEEP_IL_FREQ_MAX_HZ;
    d->plunger_travel_mm = FW_PLUNGER_MM;
}

void fw_init(fw *f, const fw_config *cfg)
{
    memset(f, 0, sizeof *f);
    f->cfg = *cfg;
    desc_init(f);
    proto_decoder_init(&f->dec);
    for (uint32_t k = 0; k <= (1u << FW_SINE_BITS); k++)
        f->sine[k] = sinf((float)(2.0 * M_PI * k / (1u << FW_SINE_BITS)));
    f->test = TEST_STIFFNESS;
    f->hb_period = (uint32_t)(PROTO_HEARTBEAT_S * cfg->rate_hz + 0.5);
    f->wd_samples = (uint32_t)(PROTO_WATCHDOG_S * cfg->rate_hz + 0.5);
    if (f->hb_period == 0)
        f->hb_period = 1;
    /* the tare's running mean: a time constant near 50 ms (as the virtual rig) */
    f->avg_shift = 0;
    while (f->avg_shift < 16 && (1u << (f->avg_shift + 1)) <= (uint32_t)(0.05 * cfg->rate_hz))
        f->avg_shift++;
    f->batch.nchannels = f->desc.nchannels;
}

const proto_desc *fw_desc(const fw *f) { return &f->desc; }

double fw_count_to_unit(const fw *f, int c, int16_t count) { return count * f->cfg.scale[c]; }

/* --- TX ring ------------------------------------------------------------- */

static void send_frame(fw *f, proto_frame *fr)
{
    uint8_t w[PROTO_MAX_WIRE];
    size_t n;
    fr->seq = f->tx_seq++; /* a dropped frame still spends its number: the console counts it */
    if (proto_encode(fr, w, sizeof w, &n) != PROTO_OK)
        return;
    uint32_t head = f->tx_head, tail = LOAD(&f->tx_tail);
    if (n > FW_TX_RING - (head - tail)) {
        f->st.tx_dropped++;
        return;
    }
    uint32_t at = head & (FW_TX_RING - 1), first = FW_TX_RING - at;
    if (first > n)
        first = (uint32_t)n;
    memcpy(f->tx + at, w, first);
    memcpy(f->tx, w + first, n - first);
    STORE(&f->tx_head, head + (uint32_t)n);
    f->st.frames_tx++;
}

const uint8_t *fw_tx_peek(const fw *f, uint32_t *n)
{
    uint32_t head = LOAD(&f->tx_head), tail = f->tx_tail;
    uint32_t at = tail & (FW_TX_RING - 1), avail = head - tail;
    if (avail > FW_TX_RING - at)
        avail = FW_TX_RING - at;
    *n = avail;
    return f->tx + at;
}

void fw_tx_take(fw *f, uint32_t n) { STORE(&f->tx_tail, f->tx_tail + n); }

/* --- frames out ------------------------------------------------------------- */

static void flush_batch(fw *f)
{
    if (f->batch.count == 0)
        return;
    proto_frame fr = {.id = PROTO_SAMPLES};
    fr.u.samples = f->batch;
    send_frame(f, &fr);
    f->batch.count = 0;
}

static void raise_fault(fw *f, proto_fault_code code, int active, double value, double limit)
{
    proto_frame fr = {.id = PROTO_FAULT};
    if (active) {
        f->fault_count++;
        f->last_fault = (uint8_t)code;
    }
    fr.u.fault = (proto_fault){(uint8_t)code, (uint8_t)active, f->fault_count, f->index, value, limit};
    send_frame(f, &fr);
}

static int driving(const fw *f) { return f->bias > 0 || f->osc > 0 || f->amp > 0 || f->force > 0; }

/* --- adaptive cancellation (core/anc.h) ------------------------------------ */

static void send_anc_status(fw *f)
{
    proto_frame fr = {.id = PROTO_ANC_STATUS};
    fr.u.anc = (proto_anc_status){(uint8_t)f->anc.state, (uint8_t)f->anc.why, f->index,
                                  f->anc.w_re,           f->anc.w_im,         f->anc.env_re,
                                  f->anc.env_im,         f->anc.c.w_max_a,    anc_start_amp(&f->anc)};
    send_frame(f, &fr);
}

/* The interlocks' room for |W|, A: as the virtual rig (drivers/rig.c). */
static float anc_limit(const fw *f)
{
    /* the oscillation set-point is driven only where the test drives the coil */
    float osc = f->test == TEST_ACTUATOR || f->test == TEST_PLUNGER ? f->osc : 0;
    float w = f->bias - osc, gap = (float)f->desc.gap_current_a - f->bias - osc,
          coil = (float)f->desc.coil_limit_a - f->bias - osc;
    w = gap < w ? gap : w;
    w = coil < w ? coil : w;
    return 0.98f * w;
}

static void anc_off(fw *f)
{
    if (!f->anc_on)
        return;
    anc_stop(&f->anc);
    if (f->anc.state != f->anc_last) {
        f->anc_last = (uint8_t)f->anc.state;
        send_anc_status(f);
    }
}

static void send_heartbeat(fw *f)
{
    proto_frame fr = {.id = PROTO_HEARTBEAT};
    fr.u.hb.uptime_ms = (uint32_t)((uint64_t)f->index * 1000u / f->cfg.rate_hz);
    fr.u.hb.flags = (uint8_t)((f->streaming ? PROTO_HB_STREAMING : 0) | (driving(f) ? PROTO_HB_DRIVE : 0) |
                              (f->tripped ? PROTO_HB_TRIPPED : 0));
    fr.u.hb.last_fault = f->last_fault;
    fr.u.hb.fault_count = f->fault_count;
    fr.u.hb.sample_index = f->index;
    send_frame(f, &fr);
}

/* --- commands --------------------------------------------------------------- */

static void drive_off(fw *f)
{
    f->bias = f->osc = f->amp = f->force = 0;
    anc_off(f);
}

static void controller_reset(fw *f)
{
    memset(f->sos_st, 0, sizeof f->sos_st);
    f->u_hold = 0;
}

static void set_freq(fw *f, double hz)
{
    f->freq = (float)hz;
    if (hz == 0) {
        f->dphase = 0;
        f->phase = 0; /* sin(0) = 0: the oscillation stops at its centre, no DC offset */
    } else {
        f->dphase = (uint32_t)(hz / f->cfg.rate_hz * 4294967296.0 + 0.5);
    }
}

/* A refusal: *value is the quantity compared, *limit what it was compared with. */
typedef struct verdict {
    proto_status st;
    double value, limit;
} verdict;

static verdict refuse(proto_status st, double value, double limit) { return (verdict){st, value, limit}; }

static int coef_ok(double v) { return isfinite(v) && fabs(v) < 1e30; /* fits a float */ }

static verdict apply_sos(fw *f, const proto_sos *q)
{
    if (q->nsec > f->desc.sos_max)
        return refuse(PROTO_ST_BADARG, q->nsec, f->desc.sos_max);
    if (!coef_ok(q->gain))
        return refuse(PROTO_ST_BADARG, q->gain, 0);
    for (int k = 0; k < q->nsec; k++)
        for (int j = 0; j < 3; j++)
            if (!coef_ok(q->b[k][j]) || !coef_ok(q->a[k][j]) || (j == 0 && q->a[k][0] != 1.0))
                return refuse(PROTO_ST_BADARG, 0, 0);
    f->nsec = q->nsec;
    f->gain = (float)q->gain;
    for (int k = 0; k < q->nsec; k++)
        for (int j = 0; j < 3; j++) {
            f->b[k][j] = (float)q->b[k][j];
            f->a[k][j] = (float)q->a[k][j];
        }
    controller_reset(f);
    return refuse(PROTO_ST_OK, 0, 0);
}

/* Check and apply one command (double: the console's value, bit-exact). */
static verdict apply(fw *f, const proto_cmd *c)
{
    /* the interlocks judge the value the firmware will run: rounded to float */
    double v = c->u.value;
    if (isfinite(v) && fabs(v) < 1e30)
        v = (double)(float)v;
    const double bias = f->bias, osc = f->osc;
    const double coil = f->desc.coil_limit_a, gap = f->desc.gap_current_a;
    switch (c->id) {
    case PROTO_SET_TEST:
        if (c->u.test >= 8 || !(f->desc.tests & (1u << c->u.test))) /* the bits name only rig tests */
            return refuse(PROTO_ST_UNSUPPORTED, c->u.test, 0);
        if (c->u.test != f->test)
            controller_reset(f);
        f->test = c->u.test;
        break;
    case PROTO_SET_BIAS:
        if (!isfinite(v) || v < 0)
            return refuse(PROTO_ST_BADARG, v, 0);
        if (v + osc > coil)
            return refuse(PROTO_ST_RANGE, v + osc, coil);
        if (osc > 0 && osc >= v)
            return refuse(PROTO_ST_INTERLOCK, v, osc); /* the bias must stay above the oscillation */
        if (v + osc >= gap)
            return refuse(PROTO_ST_INTERLOCK, v + osc, gap);
        f->bias = (float)v;
        break;
    case PROTO_SET_OSC:
        if (!isfinite(v) || v < 0)
            return refuse(PROTO_ST_BADARG, v, 0);
        if (bias + v > coil)
            return refuse(PROTO_ST_RANGE, bias + v, coil);
        if (v > 0 && v >= bias)
            return refuse(PROTO_ST_INTERLOCK, v, bias);
        if (bias + v >= gap)
            return refuse(PROTO_ST_INTERLOCK, bias + v, gap);
        f->osc = (float)v;
        break;
    case PROTO_SET_FREQ:
        if (!isfinite(v) || v < 0)
            return refuse(PROTO_ST_BADARG, v, 0);
        if (v > f->desc.freq_max_hz)
            return refuse(PROTO_ST_RANGE, v, f->desc.freq_max_hz);
        set_freq(f, v);
        break;
    case PROTO_SET_SHAKER:
        if (!isfinite(v) || v < 0)
            return refuse(PROTO_ST_BADARG, v, 0);
        if (v > f->desc.travel_mm)
            return refuse(PROTO_ST_RANGE, v, f->desc.travel_mm);
        f->amp = (float)v;
        break;
    case PROTO_SET_FORCE:
        if (!(f->desc.tests & (1u << TEST_TRANSMISSIBILITY)))
            return refuse(PROTO_ST_UNSUPPORTED, 0, 0);
        if (!isfinite(v) || v < 0)
            return refuse(PROTO_ST_BADARG, v, 0);
        if (v > SWEEP_IL_EXCITER_N)
            return refuse(PROTO_ST_RANGE, v, SWEEP_IL_EXCITER_N);
        f->force = (float)v;
        break;
    case PROTO_SET_ANC: {
        const proto_anc *q = &c->u.anc;
        if (!q->on) {
            anc_off(f);
            break;
        }
        if (!isfinite(q->tau_s) || !(q->tau_s > 0) || !coef_ok(q->s_re) || !coef_ok(q->s_im) ||
            !(q->s_re * q->s_re + q->s_im * q->s_im > 0))
            return refuse(PROTO_ST_BADARG, 0, 0);
        float w = anc_limit(f);
        if (!(w > 0))
            return refuse(PROTO_ST_INTERLOCK, f->bias, 0);
        if (f->anc_on && f->anc.state != ANC_OFF && f->anc.state != ANC_DIVERGED) { /* retune, W kept */
            f->anc.c.tau_s = (float)q->tau_s;
            f->anc.c.w_max_a = w;
            anc_retune(&f->anc, (float)q->s_re, (float)q->s_im);
            break;
        }
        anc_config ac = {(float)f->cfg.rate_hz, (float)q->tau_s, (float)q->s_re, (float)q->s_im, w, 3.0f, 1.0f};
        if (anc_init(&f->anc, &ac) != 0)
            return refuse(PROTO_ST_BADARG, 0, 0);
        anc_start(&f->anc);
        f->anc_on = 1;
        f->anc_last = ANC_OFF;
        break;
    }
    case PROTO_SET_SOS:
        return apply_sos(f, &c->u.sos);
    case PROTO_STREAM:
        /* idempotent; a stop first sends the short batch it holds */
        if (c->u.on && !f->streaming) {
            f->batch.count = 0;
            f->cycles_max = 0;
        } else if (!c->u.on && f->streaming)
            flush_batch(f);
        f->streaming = c->u.on != 0;
        break;
    case PROTO_ZERO:
        f->tare[0] = f->avg_q8[0] >> 8;
        f->tare[1] = f->avg_q8[1] >> 8;
        break;
    case PROTO_SAFE:
        drive_off(f);
        break;
    default:
        return refuse(PROTO_ST_UNSUPPORTED, 0, 0);
    }
    return refuse(PROTO_ST_OK, 0, 0);
}

/* What an accepted SET_FREQ 0 says in its ACK's detail: the amplitude of the
 * excitation it suspended (A in actuator/plunger, mm in stiffness/tuning). */
static double suspended(const fw *f)
{
    if (f->test == TEST_ACTUATOR || f->test == TEST_PLUNGER)
        return f->osc;
    if (f->test == TEST_TRANSMISSIBILITY)
        return f->force;
    return f->amp;
}

static void send_ack(fw *f, const proto_ack *a)
{
    proto_frame fr = {.id = PROTO_ACK};
    fr.u.ack = *a;
    send_frame(f, &fr);
}

void fw_note_cycles(fw *f, uint32_t cycles)
{
    if (f->streaming && cycles > f->cycles_max)
        f->cycles_max = cycles;
}

static void handle_command(fw *f, const proto_cmd *c)
{
    if (f->have_last && c->tag == f->last_tag && c->id == f->last_cmd) {
        f->st.reacks++;
        send_ack(f, &f->last_ack); /* a resend: our ACK was lost; answer again, do not redo */
        return;
    }
    int was_osc = c->id == PROTO_SET_FREQ && c->u.value == 0 && f->freq != 0;
    int was_streaming = c->id == PROTO_STREAM && !c->u.on && f->streaming;
    verdict r = apply(f, c);
    if (r.st == PROTO_ST_OK && f->anc_on &&
        (c->id == PROTO_SET_BIAS || c->id == PROTO_SET_OSC || c->id == PROTO_SET_TEST)) {
        f->anc.c.w_max_a = anc_limit(f); /* the disc follows the set-points */
        if (!(f->anc.c.w_max_a > 0))
            anc_off(f);
    }
    if (r.st == PROTO_ST_OK && c->id == PROTO_SET_FREQ && c->u.value == 0)
        anc_off(f); /* no excitation, nothing to cancel */
    /* the drive made at this sample is held until the next, whose readings
     * are the first to show it (the converters read what the last period did) */
    proto_ack a = {c->tag, c->id, (uint8_t)r.st, f->index + 1, r.limit};
    if (r.st == PROTO_ST_OK)
        a.detail = was_osc ? suspended(f) : was_streaming ? (double)f->cycles_max : 0;
    f->have_last = 1;
    f->last_tag = c->tag;
    f->last_cmd = c->id;
    f->last_ack = a;
    send_ack(f, &a);
    if (r.st != PROTO_ST_OK) {
        f->st.refused++;
        if (r.st == PROTO_ST_INTERLOCK || r.st == PROTO_ST_RANGE)
            raise_fault(f, PROTO_FAULT_INTERLOCK, 1, r.value, r.limit);
    }
}

static void heard(fw *f)
{
    f->last_heard = f->index;
    if (f->tripped) {
        f->tripped = 0;
        raise_fault(f, PROTO_FAULT_WATCHDOG, 0, 0, PROTO_WATCHDOG_S);
    }
}

static void on_hello(fw *f, uint16_t seq)
{
    heard(f);
    drive_off(f);
    set_freq(f, 0);
    f->streaming = 0;
    f->batch.count = 0; /* a new session: the old one's partial batch is nobody's */
    f->have_last = 0;
    f->test = TEST_STIFFNESS;
    controller_reset(f);
    f->hello = 1;
    f->rxseq.started = 1;
    f->rxseq.next = (uint16_t)(seq + 1);
    proto_frame d = {.id = PROTO_DESCRIPTOR};
    d.u.desc = f->desc;
    send_frame(f, &d);
}

static void handle_mail(fw *f, const fw_mail *m)
{
    f->st.frames_rx++;
    if (m->id == PROTO_HELLO) {
        on_hello(f, m->seq);
        return;
    }
    const proto_msg_desc *md = proto_msg_find(m->id);
    int is_cmd = md && md->is_command && (md->dir & PROTO_DIR_C2R);
    if (!f->hello) {
        f->st.ignored += is_cmd; /* power-on: nothing moves before a HELLO */
        return;
    }
    uint32_t gap;
    if (!proto_seq_check(&f->rxseq, m->seq, &gap)) {
        f->st.stale++;
        if (is_cmd && f->have_last && m->u.cmd.tag == f->last_tag && m->u.cmd.id == f->last_cmd) {
            f->st.reacks++;
            send_ack(f, &f->last_ack);
        }
        return;
    }
    heard(f);
    if (is_cmd)
        handle_command(f, &m->u.cmd);
    /* HEARTBEAT: being heard is all it is for */
}

void fw_rx_byte(fw *f, uint8_t byte)
{
    proto_frame fr;
    if (proto_decoder_push(&f->dec, byte, &fr) != PROTO_OK)
        return;
    const proto_msg_desc *md = proto_msg_find(fr.id);
    if (!md || !(md->dir & PROTO_DIR_C2R))
        return; /* a frame only a rig sends: not for us */
    uint32_t w = f->mail_w, r = LOAD(&f->mail_r);
    if (w - r >= FW_MAILBOX) {
        f->st.mailbox_full++;
        return;
    }
    fw_mail *m = &f->mail[w % FW_MAILBOX];
    m->id = fr.id;
    m->seq = fr.seq;
    if (fr.id == PROTO_HELLO)
        m->u.hello_version = fr.u.hello_version;
    else
        m->u.cmd = fr.u.cmd;
    STORE(&f->mail_w, w + 1);
}

/* --- the sampling step --------------------------------------------------------- */

static void watchdog(fw *f)
{
    if (f->tripped || f->index - f->last_heard <= f->wd_samples)
        return;
    drive_off(f);
    f->tripped = 1;
    f->st.watchdog_trips++;
    raise_fault(f, PROTO_FAULT_WATCHDOG, 1, (double)(f->index - f->last_heard) / f->cfg.rate_hz, PROTO_WATCHDOG_S);
}

static float sine_at(const fw *f, uint32_t ph)
{
    uint32_t k = ph >> (32 - FW_SINE_BITS);
    float fr = (float)(ph & ((1u << (32 - FW_SINE_BITS)) - 1)) * (1.0f / (float)(1u << (32 - FW_SINE_BITS)));
    return f->sine[k] + fr * (f->sine[k + 1] - f->sine[k]);
}

static float sos_run(fw *f, float x)
{
    float y = x * f->gain;
    for (int k = 0; k < f->nsec; k++) {
        float *s = f->sos_st[k], in = y;
        y = f->b[k][0] * in + s[0];
        s[0] = f->b[k][1] * in - f->a[k][1] * y + s[1];
        s[1] = f->b[k][2] * in - f->a[k][2] * y;
    }
    return y;
}

static int16_t sat16(int32_t v) { return (int16_t)(v > 32767 ? 32767 : v < -32767 ? -32767 : v); }

static void overrun(fw *f, uint32_t behind)
{
    uint32_t lag_max = (uint32_t)(FW_LAG_MAX_S * f->cfg.rate_hz);
    if (behind <= lag_max)
        return;
    flush_batch(f); /* what was made is sent; only the skipped samples are lost */
    f->index += behind;
    f->last_heard += behind; /* our stall is not the console's silence */
    f->st.overrun_samples += behind;
    raise_fault(f, PROTO_FAULT_OVERRUN, 1, (double)behind, (double)lag_max);
}

static void clamp_check(fw *f, float want, float *i)
{
    const float coil = (float)f->desc.coil_limit_a;
    int clamped = want > coil || want < 0;
    if (clamped) {
        *i = want > coil ? coil : 0;
        f->clamp_quiet = 0;
        if (!f->clamp_active) {
            f->clamp_active = 1;
            f->st.clamps++;
            raise_fault(f, PROTO_FAULT_CLAMP, 1, want, want > coil ? coil : 0);
        }
    } else if (f->clamp_active && ++f->clamp_quiet > f->hb_period) {
        f->clamp_active = 0;
        raise_fault(f, PROTO_FAULT_CLAMP, 0, want, coil);
    }
}

void fw_sample(fw *f, const fw_in *in, fw_out *out, uint32_t behind)
{
    overrun(f, behind);
    /* a sample made up after a stall of our own (more than 10 ms behind) is
     * no time in which the console could have been heard */
    if (behind > f->cfg.rate_hz / 100u)
        f->last_heard++;
    for (int k = 0; k < FW_MAILBOX; k++) {
        uint32_t r = f->mail_r;
        if (r == LOAD(&f->mail_w))
            break;
        handle_mail(f, &f->mail[r % FW_MAILBOX]);
        STORE(&f->mail_r, r + 1);
    }
    watchdog(f);
    if (fabsf(in->plunger_mm) > (float)f->desc.plunger_travel_mm && driving(f)) {
        drive_off(f);
        raise_fault(f, PROTO_FAULT_TRAVEL, 1, in->plunger_mm, f->desc.plunger_travel_mm);
    }
    /* tare: running means of the raw displacement and force counts */
    for (int c = 0; c < 2; c++)
        f->avg_q8[c] += (((int32_t)in->ch[c + 1] * 256) - f->avg_q8[c]) >> f->avg_shift;
    int16_t x_cnt = sat16(in->ch[1] - f->tare[0]), f_cnt = sat16(in->ch[2] - f->tare[1]);

    const int shaker_test = f->test == TEST_STIFFNESS || f->test == TEST_TUNING;
    const int engine_test = f->test == TEST_TRANSMISSIBILITY;
    const int fe_ch = f->desc.nchannels - 1; /* F_e, last, when the board has it */
    float u = 0, fe = f->cfg.engine_force ? (float)in->ch[fe_ch] * (float)f->cfg.scale[2] : 0;
    if (f->test == TEST_TUNING && f->nsec > 0)
        u = sos_run(f, (float)x_cnt * (float)f->cfg.scale[1]);
    else if (engine_test && f->nsec > 0) /* the thesis's current law I_s/F_e on the sensed F_e */
        u = sos_run(f, fe);
    float s = sine_at(f, f->phase);
    if (f->anc_on) { /* the reading is of the period that ends at this phase */
        float cs = sine_at(f, f->phase + 0x40000000u);
        anc_update(&f->anc, (float)f_cnt * (float)f->cfg.scale[2], cs, s);
        if (f->anc.state != ANC_OFF && f->anc.state != ANC_DIVERGED)
            u += anc_output(&f->anc, cs, s);
        if (f->anc.state != f->anc_last) {
            f->anc_last = (uint8_t)f->anc.state;
            send_anc_status(f);
        }
    }
    f->u_hold = u;
    float want = f->bias + u + (shaker_test || engine_test ? 0 : f->osc * s), i = want;
    clamp_check(f, want, &i);
    *out = (fw_out){.coil_a = i,
                    .shaker_mm = shaker_test ? f->amp * s : 0,
                    .bias_a = f->bias,
                    .ctrl_a = u,
                    .osc_a = shaker_test || engine_test ? 0 : f->osc,
                    .amp_mm = shaker_test ? f->amp : 0,
                    .force_n = engine_test ? f->force : 0,
                    .phase = f->phase,
                    .dphase = f->dphase,
                    .test = f->test};
    f->phase += f->dphase;

    if (f->streaming) {
        proto_samples *b = &f->batch;
        if (b->count == 0)
            b->first_index = f->index;
        int16_t *v = b->v[b->count++];
        v[0] = in->ch[0];
        v[1] = x_cnt;
        v[2] = f_cnt;
        v[3] = in->ch[3];
        if (f->cfg.engine_force)
            v[fe_ch] = in->ch[fe_ch];
        if (b->count == f->desc.max_batch)
            flush_batch(f);
    }
    f->index++;
    out->next_index = f->index;
    if (f->index % f->hb_period == 0) {
        send_heartbeat(f);
        if (f->anc_on && f->anc.state != ANC_OFF)
            send_anc_status(f);
    }
}
