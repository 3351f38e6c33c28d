/*
 * sweep.c - the sweep engine's state machine and the interlock table.
 *
 * Everything here is a reaction to one event: a sample, an ack, a tick or an
 * operator's word.  Each reaction updates the state and queues actions; the
 * shell drains the queue after every call.  The engine keeps what it last
 * commanded (`rig`) apart from what the program's settings say (`now`), so a
 * sweep's axes can move the rig without forgetting the script's set-points,
 * and so only what changed is sent.
 */
#include "core/sweep.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- interlocks ------------------------------------------------------ */

sweep_interlock sweep_interlock_default(void)
{
    sweep_interlock il = {
        .coil_rating_a = MOUNT_COIL_RATING_A,
        .gap_close_a = SWEEP_IL_GAP_A,
        .shaker_max_mm = SWEEP_IL_SHAKER_MM,
        .freq_min_hz = SWEEP_IL_FREQ_MIN_HZ,
        .freq_max_hz = SWEEP_IL_FREQ_MAX_HZ,
        .exciter_max_n = SWEEP_IL_EXCITER_N,
    };
    return il;
}

ml_status sweep_interlock_check_force(const sweep_interlock *il, double bias_a, double dyn_a, double amp_mm,
                                      double force_n, double freq_hz, ml_err *e)
{
    if (!(force_n >= 0))
        return ml_err_set(e, ML_EINTERLOCK, "negative engine-force amplitude %g N", force_n);
    if (force_n > il->exciter_max_n)
        return ml_err_set(e, ML_EINTERLOCK, "engine-force amplitude %g N exceeds the exciter's rating %g N",
                          force_n, il->exciter_max_n);
    return sweep_interlock_check(il, bias_a, dyn_a, amp_mm, freq_hz, e);
}

ml_status sweep_interlock_check(const sweep_interlock *il, double bias_a, double dyn_a, double amp_mm,
                                double freq_hz, ml_err *e)
{
    if (!(bias_a >= 0) || !(dyn_a >= 0) || !(amp_mm >= 0))
        return ml_err_set(e, ML_EINTERLOCK, "negative set-point (bias %g A, oscillation %g A, amplitude %g mm)",
                          bias_a, dyn_a, amp_mm);
    if (dyn_a > 0 && dyn_a >= bias_a)
        return ml_err_set(e, ML_EINTERLOCK, "oscillating current %g A is not below the bias %g A (thesis 3.4)",
                          dyn_a, bias_a);
    double peak = bias_a + dyn_a;
    if (peak > il->coil_rating_a)
        return ml_err_set(e, ML_EINTERLOCK, "peak current %g A exceeds the coil's continuous rating %g A", peak,
                          il->coil_rating_a);
    if (peak >= il->gap_close_a)
        return ml_err_set(e, ML_EINTERLOCK,
                          "bias + oscillation %g A is not below the gap-closing current %g A (thesis 3.4)", peak,
                          il->gap_close_a);
    if (amp_mm > il->shaker_max_mm)
        return ml_err_set(e, ML_EINTERLOCK, "shaker amplitude %g mm exceeds the stroke limit %g mm", amp_mm,
                          il->shaker_max_mm);
    if (freq_hz != 0 && !(freq_hz >= il->freq_min_hz && freq_hz <= il->freq_max_hz))
        return ml_err_set(e, ML_EINTERLOCK, "frequency %g Hz outside the rig's range %g..%g Hz", freq_hz,
                          il->freq_min_hz, il->freq_max_hz);
    return ML_OK;
}

/* ---- names ----------------------------------------------------------- */

static const char *const channel_names[SWEEP_CH_COUNT] = {"force", "disp", "current"};
static const char *const channel_units[SWEEP_CH_COUNT] = {"N", "mm", "A"};
static const char *const action_names[SWEEP_LIM_ACTION_COUNT] = {"warn", "hold", "stop", "zero"};
static const char *const cmd_names[SWEEP_CMD_KIND_COUNT] = {
    "test", "bias", "osc", "amp", "freq", "controller", "stream", "tare", "safe", "force", "adapt"};
static const char *const state_names[SWEEP_STATE_COUNT] = {"idle",    "config", "settle",    "record",
                                                           "waiting", "held",   "finishing", "done"};
static const char *const level_names[] = {"info", "warn", "alarm"};

static int find_name(const char *const *names, int n, const char *s)
{
    for (int i = 0; i < n; i++)
        if (strcmp(names[i], s) == 0)
            return i;
    return -1;
}

const char *sweep_channel_name(sweep_channel c) { return (unsigned)c < SWEEP_CH_COUNT ? channel_names[c] : "?"; }
const char *sweep_channel_unit(sweep_channel c) { return (unsigned)c < SWEEP_CH_COUNT ? channel_units[c] : "?"; }
int sweep_channel_parse(const char *s) { return find_name(channel_names, SWEEP_CH_COUNT, s); }
const char *sweep_limit_action_name(sweep_limit_action a)
{
    return (unsigned)a < SWEEP_LIM_ACTION_COUNT ? action_names[a] : "?";
}
int sweep_limit_action_parse(const char *s) { return find_name(action_names, SWEEP_LIM_ACTION_COUNT, s); }
const char *sweep_cmd_name(sweep_cmd_kind k) { return (unsigned)k < SWEEP_CMD_KIND_COUNT ? cmd_names[k] : "?"; }
const char *sweep_state_name(sweep_state s) { return (unsigned)s < SWEEP_STATE_COUNT ? state_names[s] : "?"; }
const char *sweep_level_name(sweep_level l) { return (unsigned)l <= SWEEP_ALARM ? level_names[l] : "?"; }

/* ---- settings, plans, programs --------------------------------------- */

sweep_settings sweep_settings_default(const sweep_interlock *il)
{
    sweep_settings s;
    memset(&s, 0, sizeof s);
    s.sp.test = TEST_STIFFNESS;
    s.settle_s = 0.5;
    s.dwell_s = 0.4;
    s.dwell_cycles = 6;
    s.nlimits = 1;
    s.limits[0] = (sweep_limit){SWEEP_CH_CURRENT, il->coil_rating_a, SWEEP_LIM_ZERO};
    return s;
}

ml_status sweep_settings_add_limit(sweep_settings *s, sweep_limit l, ml_err *e)
{
    if (!(l.max_abs > 0) || !isfinite(l.max_abs))
        return ml_err_set(e, ML_ERANGE, "limit %g %s is not a positive number", l.max_abs,
                          sweep_channel_unit(l.ch));
    for (int i = 0; i < s->nlimits; i++)
        if (s->limits[i].ch == l.ch && s->limits[i].action == l.action) {
            s->limits[i] = l;
            return ML_OK;
        }
    if (s->nlimits >= SWEEP_MAX_LIMITS)
        return ml_err_set(e, ML_ERANGE, "more than %d abort limits", SWEEP_MAX_LIMITS);
    s->limits[s->nlimits++] = l;
    return ML_OK;
}

double sweep_window_s(const sweep_settings *s, double freq_hz)
{
    double w = s->dwell_s;
    if (freq_hz > 0 && s->dwell_cycles / freq_hz > w)
        w = s->dwell_cycles / freq_hz;
    return w;
}

ml_status sweep_freq_spacing(double from, double to, int n, int log_spacing, double *f, ml_err *e)
{
    if (n < 1 || n > SWEEP_MAX_FREQ)
        return ml_err_set(e, ML_ERANGE, "%d points: the count must be 1..%d", n, SWEEP_MAX_FREQ);
    if (!isfinite(from) || !isfinite(to))
        return ml_err_set(e, ML_ERANGE, "frequency range is not finite");
    if (log_spacing && !(from > 0 && to > 0))
        return ml_err_set(e, ML_ERANGE, "log spacing needs positive ends (%g..%g Hz)", from, to);
    for (int i = 0; i < n; i++) {
        double u = n == 1 ? 0.0 : (double)i / (n - 1);
        f[i] = log_spacing ? from * pow(to / from, u) : from + (to - from) * u;
    }
    f[n - 1] = n == 1 ? from : to; /* exact end point, not pow's rounding */
    return ML_OK;
}

static int axis_n(int n) { return n > 0 ? n : 1; }

/* The inner axis: forces for transmissibility, shaker amplitudes otherwise. */
static int inner_n(const sweep_plan *p) { return axis_n(p->test == TEST_TRANSMISSIBILITY ? p->nforce : p->namp); }

int sweep_plan_runs(const sweep_plan *p) { return axis_n(p->nbias) * axis_n(p->nosc) * inner_n(p); }

ml_status sweep_program_add(sweep_program *p, const sweep_op *op, ml_err *e)
{
    if (p->nops == p->cap) {
        size_t cap = p->cap ? 2 * p->cap : 8;
        sweep_op *ops = realloc(p->ops, cap * sizeof *ops);
        if (!ops)
            return ml_err_set(e, ML_ENOMEM, "out of memory for %zu program lines", cap);
        p->ops = ops;
        p->cap = cap;
    }
    p->ops[p->nops++] = *op;
    return ML_OK;
}

void sweep_program_free(sweep_program *p)
{
    free(p->ops);
    p->ops = NULL;
    p->nops = p->cap = 0;
}

int sweep_program_steps(const sweep_program *p)
{
    int n = 0;
    for (size_t i = 0; i < p->nops; i++) {
        if (p->ops[i].kind == SWEEP_OP_SWEEP)
            n += sweep_plan_runs(&p->ops[i].plan) * p->ops[i].plan.nfreq;
        else if (p->ops[i].kind == SWEEP_OP_STREAM)
            n++;
    }
    return n;
}

static double plan_duration(const sweep_plan *pl, const sweep_settings *s)
{
    double d = 0;
    for (int k = 0; k < pl->nfreq; k++)
        d += s->settle_s + sweep_window_s(s, pl->freq_hz[k]);
    return d * sweep_plan_runs(pl);
}

static double op_duration(const sweep_op *op, const sweep_settings *s)
{
    switch (op->kind) {
    case SWEEP_OP_SWEEP:
        return plan_duration(&op->plan, s);
    case SWEEP_OP_WAIT:
        return op->seconds;
    case SWEEP_OP_STREAM:
        return s->settle_s + op->seconds;
    default:
        return 0;
    }
}

double sweep_program_duration(const sweep_program *p, const sweep_settings *start)
{
    sweep_settings s = *start;
    double d = 0;
    for (size_t i = 0; i < p->nops; i++) {
        if (p->ops[i].kind == SWEEP_OP_SET)
            s = p->ops[i].set;
        d += op_duration(&p->ops[i], &s);
    }
    return d;
}

/* ---- the engine ------------------------------------------------------ */

#define QCAP 256
#define MAX_OUT 32

/* What to do once every outstanding command is acknowledged. */
typedef enum after_ack { AFTER_NEXT_OP, AFTER_SETTLE, AFTER_FINISH } after_ack;

struct sweep {
    sweep_config cfg;
    sweep_settings now;  /* the program's settings in effect */
    sweep_setpoints rig; /* what the rig was last told */
    int rig_known;       /* 0 until the rig has been told everything once */
    sweep_program prog;
    int started, rest_at_end;
    sweep_state state, held_from;
    size_t op;
    int in_op; /* the current op has begun */

    /* the sweep op (or stream op) being stepped */
    int ib, io, ia, ifr;
    int run_no, step_no;
    sweep_setpoints step_sp;
    double step_settle, step_win;

    /* outstanding commands */
    uint32_t next_seq;
    uint32_t out[MAX_OUT];
    int nout;
    double out_since;
    after_ack after;

    /* timing */
    double host_now;
    int have_ref, have_effect;
    double t_ref, t0, t_last, t_effect;
    double wait_start, wait_end, wait_left;
    unsigned long long nsamples, nsamples_at_tick;
    double last_progress;
    double step_started; /* host s the step (or its retake) began settling */

    int warned[SWEEP_MAX_LIMITS];
    int retakes; /* of the step in hand */

    ml_status status;
    char msg[ML_ERR_MSG];
    int limit_tripped; /* the program ends because an abort limit tripped */
    int zero_on_finish;

    int steps_done, steps_total;
    double dur_total, dur_done;

    sweep_action q[QCAP];
    size_t qh, qn;
};

sweep_config sweep_config_default(void)
{
    sweep_config c;
    memset(&c, 0, sizeof c);
    c.interlock = sweep_interlock_default();
    c.start = sweep_settings_default(&c.interlock);
    c.ack_timeout_s = 2.0;
    c.stall_s = 3.0;
    return c;
}

sweep *sweep_new(const sweep_config *cfg, ml_err *e)
{
    sweep *sw = calloc(1, sizeof *sw);
    if (!sw) {
        ml_err_set(e, ML_ENOMEM, "out of memory for the sweep engine");
        return NULL;
    }
    sw->cfg = *cfg;
    sw->now = cfg->start;
    sw->rig = cfg->start.sp;
    sw->state = SWEEP_IDLE;
    sw->next_seq = 1;
    return sw;
}

void sweep_free(sweep *sw)
{
    if (!sw)
        return;
    sweep_program_free(&sw->prog);
    free(sw);
}

static void finish(sweep *sw, ml_status st, int zero_coil, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

static sweep_action *push(sweep *sw, sweep_action_kind kind)
{
    if (sw->qn == QCAP)
        return NULL; /* cannot happen when the shell drains after every call */
    sweep_action *a = &sw->q[(sw->qh + sw->qn++) % QCAP];
    memset(a, 0, sizeof *a);
    a->kind = kind;
    a->line = sw->op < sw->prog.nops ? sw->prog.ops[sw->op].line : 0;
    return a;
}

static void event(sweep *sw, sweep_event_kind k, sweep_level lv, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static void event(sweep *sw, sweep_event_kind k, sweep_level lv, const char *fmt, ...)
{
    sweep_action *a = push(sw, SWEEP_ACT_EVENT);
    if (!a)
        return;
    a->event = k;
    a->level = lv;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(a->text, sizeof a->text, fmt, ap);
    va_end(ap);
}

static void send(sweep *sw, sweep_cmd_kind k, double v, const char *text)
{
    sweep_action *a = push(sw, SWEEP_ACT_SEND);
    if (!a)
        return;
    a->cmd.kind = k;
    a->cmd.value = v;
    if (text)
        snprintf(a->cmd.text, sizeof a->cmd.text, "%s", text);
    a->seq = sw->next_seq++;
    if (sw->nout == 0)
        sw->out_since = sw->host_now;
    if (sw->nout < MAX_OUT)
        sw->out[sw->nout++] = a->seq;
}

/* Tell the rig `to`, sending only what differs, in an order that never
 * passes through a state the interlocks refuse: what falls first (the
 * oscillation before the bias it must stay below), then the test, bias and
 * controller, then what rises, the frequency last. */
static void send_setpoints(sweep *sw, const sweep_setpoints *to)
{
    sweep_setpoints *r = &sw->rig;
    int all = !sw->rig_known;
    if (all || to->freq_hz != r->freq_hz)
        if (to->freq_hz == 0 || all)
            send(sw, SWEEP_CMD_FREQ, 0, NULL), r->freq_hz = 0;
    if (all || to->osc_a < r->osc_a)
        send(sw, SWEEP_CMD_OSC, to->osc_a, NULL), r->osc_a = to->osc_a;
    if (all || to->amp_mm < r->amp_mm)
        send(sw, SWEEP_CMD_AMP, to->amp_mm, NULL), r->amp_mm = to->amp_mm;
    /* a rig that is told everything has just said HELLO (force 0), and a rig
     * without the transmissibility test never hears of the exciter */
    if (all && to->force_n == 0)
        r->force_n = 0;
    else if (all || to->force_n < r->force_n)
        send(sw, SWEEP_CMD_FORCE, to->force_n, NULL), r->force_n = to->force_n;
    if (all || to->test != r->test)
        send(sw, SWEEP_CMD_TEST, (double)to->test, NULL), r->test = to->test;
    if (all || to->bias_a != r->bias_a)
        send(sw, SWEEP_CMD_BIAS, to->bias_a, NULL), r->bias_a = to->bias_a;
    if (all || strcmp(to->controller, r->controller) != 0) {
        send(sw, SWEEP_CMD_CONTROLLER, 0, to->controller);
        snprintf(r->controller, sizeof r->controller, "%s", to->controller);
    }
    if (to->osc_a > r->osc_a)
        send(sw, SWEEP_CMD_OSC, to->osc_a, NULL), r->osc_a = to->osc_a;
    if (to->amp_mm > r->amp_mm)
        send(sw, SWEEP_CMD_AMP, to->amp_mm, NULL), r->amp_mm = to->amp_mm;
    if (to->force_n > r->force_n)
        send(sw, SWEEP_CMD_FORCE, to->force_n, NULL), r->force_n = to->force_n;
    int freq_moved = to->freq_hz != r->freq_hz;
    if (freq_moved)
        send(sw, SWEEP_CMD_FREQ, to->freq_hz, NULL), r->freq_hz = to->freq_hz;
    if (to->freq_hz == 0) /* no excitation: the rig's cancellation stops with it */
        r->adapt_tau_s = 0;
    /* the cancellation last: after a frequency change it is retuned there */
    int on = to->adapt_tau_s > 0 && to->freq_hz > 0;
    if ((on && (freq_moved || to->adapt_tau_s != r->adapt_tau_s || to->adapt_skew_deg != r->adapt_skew_deg)) ||
        (!on && r->adapt_tau_s > 0)) {
        send(sw, SWEEP_CMD_ADAPT, on ? to->adapt_tau_s : 0, NULL);
        if (sw->qn) { /* the action just queued */
            sweep_action *a = &sw->q[(sw->qh + sw->qn - 1) % QCAP];
            a->cmd.aux[0] = to->freq_hz;
            a->cmd.aux[1] = to->adapt_skew_deg;
            a->cmd.aux[2] = (double)to->test;
        }
        r->adapt_tau_s = on ? to->adapt_tau_s : 0;
        r->adapt_skew_deg = to->adapt_skew_deg;
    }
    sw->rig_known = 1;
}

static void run_ops(sweep *sw);

/* Wait for the acks of what was just sent, then `then`; at once if none. */
static void await(sweep *sw, after_ack then)
{
    sw->after = then;
    sw->state = SWEEP_CONFIG;
    if (sw->nout == 0)
        sweep_on_ack(sw, 0, 1, NAN, sw->host_now);
}

static void excitation_off(sweep *sw)
{
    if (sw->rig.freq_hz != 0 || !sw->rig_known)
        send(sw, SWEEP_CMD_FREQ, 0, NULL), sw->rig.freq_hz = 0;
    sw->rig.adapt_tau_s = 0; /* the rig's cancellation stops with the excitation */
}

static void finish(sweep *sw, ml_status st, int zero_coil, const char *fmt, ...)
{
    if (sw->state == SWEEP_FINISHING || sw->state == SWEEP_DONE)
        return;
    sw->status = st;
    if (fmt) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(sw->msg, sizeof sw->msg, fmt, ap);
        va_end(ap);
    }
    if (st != ML_OK)
        event(sw, sw->limit_tripped ? SWEEP_EV_LIMIT : SWEEP_EV_INFO, SWEEP_ALARM, "%s", sw->msg);
    sw->nout = 0; /* what is outstanding no longer matters; the rest commands do */
    if (sw->rest_at_end || zero_coil) {
        excitation_off(sw);
        send(sw, SWEEP_CMD_SAFE, 0, NULL);
        sw->rig.osc_a = sw->rig.amp_mm = sw->rig.force_n = sw->rig.bias_a = sw->rig.adapt_tau_s = 0;
        sw->now.sp.osc_a = sw->now.sp.amp_mm = sw->now.sp.force_n = sw->now.sp.bias_a = sw->now.sp.freq_hz = 0;
        sw->now.sp.adapt_tau_s = 0;
        if (zero_coil && st != ML_OK)
            event(sw, SWEEP_EV_INFO, SWEEP_ALARM, "coil zeroed");
    } else if (st != ML_OK) {
        excitation_off(sw);
        sw->now.sp.freq_hz = sw->now.sp.adapt_tau_s = 0;
    }
    if (sw->rest_at_end)
        send(sw, SWEEP_CMD_STREAM, 0, NULL);
    sw->after = AFTER_FINISH;
    sw->state = SWEEP_FINISHING;
    if (sw->nout == 0)
        sweep_on_ack(sw, 0, 1, NAN, sw->host_now);
}

static void begin_step(sweep *sw)
{
    const sweep_op *op = &sw->prog.ops[sw->op];
    memset(sw->warned, 0, sizeof sw->warned);
    sw->retakes = 0;
    if (op->kind == SWEEP_OP_STREAM) {
        sw->step_sp = sw->now.sp;
        sw->step_settle = sw->now.settle_s; /* a set freq just before may still ring */
        sw->step_win = op->seconds;
    } else {
        sw->step_sp.freq_hz = op->plan.freq_hz[sw->ifr];
        sw->step_settle = sw->now.settle_s;
        sw->step_win = sweep_window_s(&sw->now, sw->step_sp.freq_hz);
    }
    sw->have_effect = 0;
    send_setpoints(sw, &sw->step_sp);
    await(sw, AFTER_SETTLE);
}

static void begin_run(sweep *sw)
{
    const sweep_op *op = &sw->prog.ops[sw->op];
    sweep_setpoints sp = sw->now.sp;
    if (op->kind == SWEEP_OP_SWEEP) {
        const sweep_plan *pl = &op->plan;
        sp.test = pl->test;
        if (pl->nbias)
            sp.bias_a = pl->bias_a[sw->ib];
        if (pl->nosc)
            sp.osc_a = pl->osc_a[sw->io];
        if (pl->namp && pl->test != TEST_TRANSMISSIBILITY)
            sp.amp_mm = pl->amp_mm[sw->ia];
        if (pl->nforce && pl->test == TEST_TRANSMISSIBILITY)
            sp.force_n = pl->force_n[sw->ia];
        /* a test drives what it drives: the other excitations rest */
        if (sp.test == TEST_STIFFNESS || sp.test == TEST_TUNING)
            sp.osc_a = sp.force_n = 0;
        else if (sp.test == TEST_TRANSMISSIBILITY)
            sp.osc_a = sp.amp_mm = 0;
        else
            sp.amp_mm = sp.force_n = 0;
        sp.freq_hz = pl->freq_hz[0];
    }
    sw->step_sp = sp;
    sw->run_no++;
    sw->step_no = 0;
    sweep_action *a = push(sw, SWEEP_ACT_RUN_BEGIN);
    if (a) {
        a->run_no = sw->run_no;
        a->sp = sp;
    }
    begin_step(sw);
}

/* The op in hand is complete: account for it and go on. */
static void op_done(sweep *sw)
{
    sw->in_op = 0;
    sw->op++;
    run_ops(sw);
}

static void run_ops(sweep *sw)
{
    while (sw->state != SWEEP_FINISHING && sw->state != SWEEP_DONE) {
        if (sw->op >= sw->prog.nops) {
            finish(sw, ML_OK, 0, NULL);
            return;
        }
        const sweep_op *op = &sw->prog.ops[sw->op];
        sw->in_op = 1;
        switch (op->kind) {
        case SWEEP_OP_SET:
            sw->now = op->set;
            send_setpoints(sw, &sw->now.sp);
            if (sw->nout) {
                await(sw, AFTER_NEXT_OP);
                return;
            }
            break;
        case SWEEP_OP_NOTE: {
            sweep_action *a = push(sw, SWEEP_ACT_NOTE);
            if (a)
                snprintf(a->text, sizeof a->text, "%s", op->text);
            break;
        }
        case SWEEP_OP_WAIT:
            sw->state = SWEEP_WAITING;
            sw->wait_start = sw->host_now;
            sw->wait_end = sw->host_now + op->seconds;
            return;
        case SWEEP_OP_SWEEP:
            sw->ib = sw->io = sw->ia = sw->ifr = 0;
            begin_run(sw);
            return;
        case SWEEP_OP_STREAM:
            begin_run(sw);
            return;
        case SWEEP_OP_TARE:
            send(sw, SWEEP_CMD_TARE, 0, NULL);
            await(sw, AFTER_NEXT_OP);
            return;
        case SWEEP_OP_SAFE:
            send(sw, SWEEP_CMD_SAFE, 0, NULL);
            sw->rig.osc_a = sw->rig.amp_mm = sw->rig.force_n = sw->rig.bias_a = sw->rig.freq_hz = 0;
            sw->rig.adapt_tau_s = 0;
            sw->now.sp.osc_a = sw->now.sp.amp_mm = sw->now.sp.force_n = sw->now.sp.bias_a = sw->now.sp.freq_hz = 0;
            sw->now.sp.adapt_tau_s = 0;
            await(sw, AFTER_NEXT_OP);
            return;
        default:
            break;
        }
        sw->in_op = 0;
        sw->op++;
    }
}

/* A step's window closed at rig time t1. */
static void step_done(sweep *sw, double t1)
{
    const sweep_op *op = &sw->prog.ops[sw->op];
    sweep_action *a = push(sw, SWEEP_ACT_STEP);
    sw->step_no++;
    if (a) {
        a->run_no = sw->run_no;
        a->step_no = sw->step_no;
        a->sp = sw->step_sp;
        a->t0 = sw->t0;
        a->t1 = t1;
    }
    sw->steps_done++;
    sw->dur_done += sw->step_settle + sw->step_win;
    if (op->kind == SWEEP_OP_SWEEP && ++sw->ifr < op->plan.nfreq) {
        begin_step(sw);
        return;
    }
    sweep_action *end = push(sw, SWEEP_ACT_RUN_END);
    if (end)
        end->run_no = sw->run_no;
    if (op->kind == SWEEP_OP_SWEEP) {
        const sweep_plan *pl = &op->plan;
        sw->ifr = 0;
        if (++sw->ia >= inner_n(pl)) {
            sw->ia = 0;
            if (++sw->io >= axis_n(pl->nosc)) {
                sw->io = 0;
                if (++sw->ib >= axis_n(pl->nbias))
                    goto all_runs;
            }
        }
        begin_run(sw);
        return;
    }
all_runs:
    /* back to the program's own set-points (usually: excitation off) */
    send_setpoints(sw, &sw->now.sp);
    await(sw, AFTER_NEXT_OP);
}

ml_status sweep_start(sweep *sw, const sweep_program *prog, double now_s, ml_err *e)
{
    if (!sweep_finished(sw))
        return ml_err_set(e, ML_EINVAL, "a program is running");
    if (prog->nops == 0)
        return ml_err_set(e, ML_EINVAL, "empty program");
    sweep_program_free(&sw->prog);
    sw->prog = *prog;
    sw->prog.ops = malloc(prog->nops * sizeof *prog->ops);
    if (!sw->prog.ops) {
        sw->prog.nops = sw->prog.cap = 0;
        return ml_err_set(e, ML_ENOMEM, "out of memory for a program of %zu lines", prog->nops);
    }
    memcpy(sw->prog.ops, prog->ops, prog->nops * sizeof *prog->ops);
    sw->prog.cap = prog->nops;
    sw->rest_at_end = prog->rest_at_end;
    sw->started = 1;
    sw->host_now = now_s;
    sw->last_progress = now_s;
    sw->in_op = 0;
    sw->nout = 0;
    sw->status = ML_OK;
    sw->msg[0] = 0;
    sw->limit_tripped = 0;
    sw->steps_done = 0;
    sw->steps_total = sweep_program_steps(prog);
    sw->dur_total = sweep_program_duration(prog, &sw->now);
    sw->dur_done = 0;
    sw->state = SWEEP_CONFIG;
    send(sw, SWEEP_CMD_STREAM, 1, NULL);
    if (!sw->rig_known) {
        send_setpoints(sw, &sw->now.sp);
    }
    /* the first op runs once the stream is acknowledged (op_done: -1 -> 0) */
    sw->after = AFTER_NEXT_OP;
    sw->op = (size_t)-1;
    return ML_OK;
}

static int running(const sweep *sw)
{
    return sw->state != SWEEP_IDLE && sw->state != SWEEP_FINISHING && sw->state != SWEEP_DONE;
}

static double channel_value(const sweep_sample *s, sweep_channel c)
{
    return c == SWEEP_CH_FORCE ? s->force_n : c == SWEEP_CH_DISP ? s->disp_mm : s->current_a;
}

/* Returns 1 when a limit ended or held the program. */
static int check_limits(sweep *sw, const sweep_sample *s)
{
    for (int i = 0; i < sw->now.nlimits; i++) {
        const sweep_limit *l = &sw->now.limits[i];
        double v = channel_value(s, l->ch);
        if (!(fabs(v) > l->max_abs) && isfinite(v))
            continue;
        const char *ch = sweep_channel_name(l->ch), *u = sweep_channel_unit(l->ch);
        switch (l->action) {
        case SWEEP_LIM_WARN:
            if (!sw->warned[i])
                event(sw, SWEEP_EV_LIMIT, SWEEP_WARN, "limit: %s %g %s beyond %g %s at t=%.4f s (warn)", ch, v, u,
                      l->max_abs, u, s->t);
            sw->warned[i] = 1;
            break;
        case SWEEP_LIM_HOLD:
            if (sw->state == SWEEP_HELD)
                break;
            event(sw, SWEEP_EV_LIMIT, SWEEP_ALARM, "limit: %s %g %s beyond %g %s at t=%.4f s: held", ch, v, u,
                  l->max_abs, u, s->t);
            sweep_hold(sw, sw->host_now);
            return 1;
        case SWEEP_LIM_STOP:
        case SWEEP_LIM_ZERO:
            sw->limit_tripped = 1;
            finish(sw, ML_ELIMIT, l->action == SWEEP_LIM_ZERO,
                   "limit: %s %g %s beyond %g %s at t=%.4f s: sweep stopped", ch, v, u, l->max_abs, u, s->t);
            return 1;
        default:
            break;
        }
    }
    return 0;
}

int sweep_on_sample(sweep *sw, const sweep_sample *s)
{
    sw->nsamples++;
    if (!running(sw))
        return 0;
    sw->t_last = s->t;
    if (check_limits(sw, s))
        return 0;
    if (sw->state == SWEEP_SETTLE) {
        if (sw->have_ref && s->t < sw->t_ref)
            return 0; /* taken before the set-points were in effect */
        if (!sw->have_ref) {
            sw->have_ref = 1;
            sw->t_ref = s->t;
        }
        if (s->t >= sw->t_ref + sw->step_settle) {
            sw->state = SWEEP_RECORD;
            sw->t0 = s->t;
            return SWEEP_IN_FIRST;
        }
        return 0;
    }
    if (sw->state == SWEEP_RECORD) {
        /* the window is [t0, t0 + win); the sample that closes it is not in it */
        if (s->t < sw->t0 + sw->step_win)
            return SWEEP_IN_WINDOW;
        step_done(sw, s->t);
    }
    return 0;
}

static int take_ack(sweep *sw, uint32_t seq)
{
    for (int i = 0; i < sw->nout; i++)
        if (sw->out[i] == seq) {
            sw->out[i] = sw->out[--sw->nout];
            sw->out_since = sw->host_now;
            return 1;
        }
    return 0;
}

void sweep_on_ack(sweep *sw, uint32_t seq, int ok, double t_effect, double now_s)
{
    sw->host_now = now_s;
    if (seq != 0 && !take_ack(sw, seq))
        return; /* stale: sent before an abort */
    if (isfinite(t_effect) && (!sw->have_effect || t_effect > sw->t_effect))
        sw->t_effect = t_effect, sw->have_effect = 1;
    if (!ok) {
        if (sw->state == SWEEP_FINISHING) {
            if (sw->status == ML_OK) {
                sw->status = ML_EPROTO;
                snprintf(sw->msg, sizeof sw->msg, "the rig refused command %u while going to rest", seq);
            }
        } else {
            finish(sw, ML_EPROTO, 1, "the rig refused command %u", seq);
            return;
        }
    }
    if (sw->nout > 0)
        return;
    if (sw->state == SWEEP_FINISHING) {
        sw->state = SWEEP_DONE;
        push(sw, SWEEP_ACT_FINISHED);
        return;
    }
    if (sw->state != SWEEP_CONFIG)
        return; /* held, waiting: acks of the hold's commands */
    switch (sw->after) {
    case AFTER_NEXT_OP:
        op_done(sw);
        break;
    case AFTER_SETTLE:
        sw->state = SWEEP_SETTLE;
        sw->have_ref = sw->have_effect;
        sw->t_ref = sw->t_effect;
        sw->last_progress = now_s;
        sw->step_started = now_s;
        sw->nsamples_at_tick = sw->nsamples;
        break;
    case AFTER_FINISH:
        break;
    }
}

void sweep_on_tick(sweep *sw, double now_s)
{
    sw->host_now = now_s;
    if (sw->nsamples != sw->nsamples_at_tick) {
        sw->nsamples_at_tick = sw->nsamples;
        sw->last_progress = now_s;
    }
    if (sw->state == SWEEP_IDLE || sw->state == SWEEP_DONE)
        return;
    if (sw->nout > 0 && now_s - sw->out_since > sw->cfg.ack_timeout_s) {
        if (sw->state == SWEEP_FINISHING) {
            sw->nout = 0;
            if (sw->status == ML_OK) {
                sw->status = ML_ETIMEOUT;
                snprintf(sw->msg, sizeof sw->msg, "no ack from the rig within %g s while going to rest",
                         sw->cfg.ack_timeout_s);
            }
            sw->state = SWEEP_DONE;
            push(sw, SWEEP_ACT_FINISHED);
            return;
        }
        finish(sw, ML_ETIMEOUT, 1, "no ack from the rig within %g s", sw->cfg.ack_timeout_s);
        return;
    }
    if ((sw->state == SWEEP_SETTLE || sw->state == SWEEP_RECORD) && now_s - sw->last_progress > sw->cfg.stall_s) {
        finish(sw, ML_ELINK, 1, "no samples from the rig for %g s", sw->cfg.stall_s);
        return;
    }
    /* Samples arriving is not enough: their time stamps are the rig's, and a
     * rig whose clock runs slow (or lies about its rate) would keep a window
     * open for ever.  The host's clock bounds every step. */
    if (sw->state == SWEEP_SETTLE || sw->state == SWEEP_RECORD) {
        double bound = sweep_step_bound_s(sw->step_settle, sw->step_win, sw->cfg.stall_s);
        if (now_s - sw->step_started > bound) {
            finish(sw, ML_ETIMEOUT, 1,
                   "step %d at %g Hz: %g s of settling and a %g s window not complete after %.1f s of host time "
                   "(the rig's clock runs slow, or its sample times are wrong)",
                   sw->step_no + 1, sw->step_sp.freq_hz, sw->step_settle, sw->step_win, now_s - sw->step_started);
            return;
        }
    }
    if (sw->state == SWEEP_WAITING && now_s >= sw->wait_end) {
        sw->dur_done += sw->prog.ops[sw->op].seconds;
        sw->state = SWEEP_CONFIG; /* between ops */
        op_done(sw);
    }
}

void sweep_stop(sweep *sw, double now_s)
{
    sw->host_now = now_s;
    if (running(sw))
        finish(sw, ML_ECANCEL, 0, "stopped by the operator");
}

void sweep_hold(sweep *sw, double now_s)
{
    sw->host_now = now_s;
    if (!running(sw) || sw->state == SWEEP_HELD)
        return;
    sw->held_from = sw->state;
    if (sw->state == SWEEP_WAITING)
        sw->wait_left = sw->wait_end - now_s;
    excitation_off(sw);
    sw->state = SWEEP_HELD;
    event(sw, SWEEP_EV_INFO, SWEEP_WARN, "held: excitation off");
}

void sweep_resume(sweep *sw, double now_s)
{
    sw->host_now = now_s;
    if (sw->state != SWEEP_HELD)
        return;
    event(sw, SWEEP_EV_INFO, SWEEP_INFO, "resumed");
    const sweep_op *op = sw->op < sw->prog.nops ? &sw->prog.ops[sw->op] : NULL;
    switch (sw->held_from) {
    case SWEEP_SETTLE:
    case SWEEP_RECORD:
        begin_step(sw); /* the step restarts from its settle */
        return;
    case SWEEP_WAITING:
        send_setpoints(sw, &sw->now.sp);
        sw->state = SWEEP_WAITING;
        sw->wait_end = now_s + sw->wait_left;
        return;
    default: /* held while configuring */
        if (op && (op->kind == SWEEP_OP_SWEEP || op->kind == SWEEP_OP_STREAM) && sw->after == AFTER_SETTLE) {
            begin_step(sw);
            return;
        }
        send_setpoints(sw, &sw->now.sp);
        await(sw, sw->after);
        return;
    }
}

void sweep_fail(sweep *sw, ml_status st, const char *msg, double now_s)
{
    sw->host_now = now_s;
    if (running(sw))
        finish(sw, st, 1, "%s", msg ? msg : ml_status_str(st));
}

void sweep_retake_step(sweep *sw, const char *why, double now_s)
{
    sw->host_now = now_s;
    if (sw->state != SWEEP_SETTLE && sw->state != SWEEP_RECORD)
        return;
    if (sw->retakes >= SWEEP_MAX_RETAKES) {
        if (sw->retakes++ == SWEEP_MAX_RETAKES)
            event(sw, SWEEP_EV_INFO, SWEEP_WARN, "step %d at %g Hz kept despite %s (retaken %d times already)",
                  sw->step_no + 1, sw->step_sp.freq_hz, why, SWEEP_MAX_RETAKES);
        return;
    }
    sw->retakes++;
    event(sw, SWEEP_EV_INFO, SWEEP_WARN, "step %d at %g Hz retaken: %s", sw->step_no + 1, sw->step_sp.freq_hz,
          why);
    sw->state = SWEEP_SETTLE;
    sw->have_ref = 0;
    sw->last_progress = now_s;
    sw->step_started = now_s;
}

void sweep_rig_reset(sweep *sw) { sw->rig_known = 0; }

ml_status sweep_set_run_no(sweep *sw, int last, ml_err *e)
{
    if (!sweep_finished(sw))
        return ml_err_set(e, ML_EINVAL, "a program is running");
    if (last < 0)
        return ml_err_set(e, ML_EINVAL, "run number %d", last);
    sw->run_no = last;
    sw->step_no = 0;
    return ML_OK;
}

double sweep_step_bound_s(double settle_s, double window_s, double stall_s)
{
    return 2 * (settle_s + window_s) + stall_s;
}

int sweep_next_action(sweep *sw, sweep_action *out)
{
    if (sw->qn == 0)
        return 0;
    *out = sw->q[sw->qh];
    sw->qh = (sw->qh + 1) % QCAP;
    sw->qn--;
    return 1;
}

sweep_state sweep_get_state(const sweep *sw) { return sw->state; }

int sweep_finished(const sweep *sw) { return sw->state == SWEEP_IDLE || sw->state == SWEEP_DONE; }

ml_status sweep_status(const sweep *sw, ml_err *e)
{
    if (sw->status != ML_OK)
        return ml_err_set(e, sw->status, "%s", sw->msg);
    return ML_OK;
}

void sweep_get_progress(const sweep *sw, sweep_progress *out)
{
    memset(out, 0, sizeof *out);
    out->state = sw->state;
    out->nops = sw->prog.nops;
    out->op = sw->op < sw->prog.nops ? sw->op : sw->prog.nops;
    out->line = sw->op < sw->prog.nops ? sw->prog.ops[sw->op].line : 0;
    out->run_no = sw->run_no;
    out->step_no = sw->step_no;
    out->steps_done = sw->steps_done;
    out->steps_total = sw->steps_total;
    out->step_freq_hz = sw->step_sp.freq_hz;
    out->now = sw->now;
    double partial = 0;
    if (sw->state == SWEEP_WAITING)
        partial = sw->host_now - sw->wait_start;
    else if ((sw->state == SWEEP_SETTLE || sw->state == SWEEP_RECORD) && sw->have_ref)
        partial = fmin(sw->t_last - sw->t_ref, sw->step_settle + sw->step_win);
    double left = sw->dur_total - sw->dur_done - partial;
    if (sw->state == SWEEP_DONE || sw->state == SWEEP_FINISHING)
        left = 0;
    out->remaining_s = left > 0 ? left : 0;
    out->fraction = sw->dur_total > 0 ? 1.0 - out->remaining_s / sw->dur_total : (sw->state == SWEEP_DONE);
}
