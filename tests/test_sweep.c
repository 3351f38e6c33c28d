/*
 * test_sweep.c - the sweep engine driven by synthetic events alone.
 *
 * A tiny fake rig inside this file acknowledges every command at once and
 * streams samples at 1 kHz (rig time) while host time advances 1 ms per
 * sample; scenarios check what the engine asks for and when.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/sweep.h"

#define RATE 1000.0

typedef struct fake {
    sweep *sw;
    double t; /* rig time of the next sample */
    int nsend[SWEEP_CMD_KIND_COUNT];
    double last[SWEEP_CMD_KIND_COUNT];
    int nsteps, nruns, nevents, nnotes, finished;
    int in_window; /* samples flagged for the current step */
    int step_samples[64];
    double step_freq[64];
    sweep_setpoints run_sp[16];
    char event[8][SWEEP_TEXT_LEN];
    sweep_event_kind event_kind[8];
    double force_amp;    /* force = force_amp * sin(...) */
    int ack_ok;          /* 0: NAK everything */
    int no_acks;         /* 1: acks never come */
    double effect_delay; /* > 0: acks report t_effect = now + this (rig time) */
    double last_effect;  /* the latest t_effect reported */
    double step_t0[64];
} fake;

static void drain(fake *f)
{
    sweep_action a;
    while (sweep_next_action(f->sw, &a)) {
        switch (a.kind) {
        case SWEEP_ACT_SEND:
            f->nsend[a.cmd.kind]++;
            f->last[a.cmd.kind] = a.cmd.value;
            if (!f->no_acks) {
                double te = f->effect_delay > 0 ? f->t + f->effect_delay : NAN;
                if (f->effect_delay > 0)
                    f->last_effect = te;
                sweep_on_ack(f->sw, a.seq, f->ack_ok, te, f->t);
            }
            break;
        case SWEEP_ACT_RUN_BEGIN:
            if (f->nruns < 16)
                f->run_sp[f->nruns] = a.sp;
            f->nruns++;
            break;
        case SWEEP_ACT_STEP:
            if (f->nsteps < 64) {
                f->step_samples[f->nsteps] = f->in_window;
                f->step_freq[f->nsteps] = a.sp.freq_hz;
                f->step_t0[f->nsteps] = a.t0;
            }
            f->nsteps++;
            f->in_window = 0;
            break;
        case SWEEP_ACT_EVENT:
            if (f->nevents < 8) {
                snprintf(f->event[f->nevents], SWEEP_TEXT_LEN, "%s", a.text);
                f->event_kind[f->nevents] = a.event;
            }
            f->nevents++;
            break;
        case SWEEP_ACT_NOTE:
            f->nnotes++;
            break;
        case SWEEP_ACT_FINISHED:
            f->finished++;
            break;
        default:
            break;
        }
    }
}

/* One sample and one tick, 1 ms apart. */
static void step_rig(fake *f)
{
    sweep_sample s = {f->t, 1.0, 0.1 * sin(2 * M_PI * 10 * f->t), f->force_amp * sin(2 * M_PI * 10 * f->t)};
    int in = sweep_on_sample(f->sw, &s);
    if (in == SWEEP_IN_FIRST)
        f->in_window = 0;
    if (in)
        f->in_window++;
    drain(f);
    f->t += 1.0 / RATE;
    sweep_on_tick(f->sw, f->t);
    drain(f);
}

static void run_until_done(fake *f, double max_s)
{
    while (!sweep_finished(f->sw) && f->t < max_s)
        step_rig(f);
}

static sweep_op op_set(const sweep_settings *s)
{
    sweep_op op;
    memset(&op, 0, sizeof op);
    op.kind = SWEEP_OP_SET;
    op.set = *s;
    op.line = 1;
    return op;
}

static void start(fake *f, sweep_program *p)
{
    sweep_config cfg = sweep_config_default();
    f->sw = sweep_new(&cfg, NULL);
    assert_non_null(f->sw);
    assert_int_equal(sweep_start(f->sw, p, f->t, NULL), ML_OK);
    drain(f);
}

/* Plan expansion: log spacing ends exact, geometric ratio constant. */
static void test_freq_spacing(void **st)
{
    (void)st;
    double f[16];
    assert_int_equal(sweep_freq_spacing(5, 80, 16, 1, f, NULL), ML_OK);
    assert_true(f[0] == 5 && f[15] == 80);
    for (int i = 1; i < 16; i++)
        assert_true(fabs(f[i] / f[i - 1] - pow(16, 1.0 / 15)) < 1e-12);
    assert_int_equal(sweep_freq_spacing(10, 40, 4, 0, f, NULL), ML_OK);
    assert_true(f[1] == 20 && f[2] == 30);
    assert_int_equal(sweep_freq_spacing(0, 40, 4, 1, f, NULL), ML_ERANGE);
    assert_int_equal(sweep_freq_spacing(1, 40, 0, 1, f, NULL), ML_ERANGE);
}

/* Window = max(0.4 s, 6 cycles), as the shared data. */
static void test_window(void **st)
{
    (void)st;
    sweep_interlock il = sweep_interlock_default();
    sweep_settings s = sweep_settings_default(&il);
    assert_true(fabs(sweep_window_s(&s, 5) - 1.2) < 1e-12);
    assert_true(fabs(sweep_window_s(&s, 80) - 0.4) < 1e-12);
}

/* Interlocks: every rule refuses, the shared data's worst case passes. */
static void test_interlocks(void **st)
{
    (void)st;
    sweep_interlock il = sweep_interlock_default();
    ml_err e = {0};
    assert_int_equal(sweep_interlock_check(&il, 1.5, 0.4, 0, 80, &e), ML_OK);
    assert_int_equal(sweep_interlock_check(&il, 0.5, 0.5, 0, 10, &e), ML_EINTERLOCK);
    assert_non_null(strstr(e.msg, "not below the bias"));
    assert_int_equal(sweep_interlock_check(&il, 1.8, 0.3, 0, 10, &e), ML_EINTERLOCK);
    assert_non_null(strstr(e.msg, "gap-closing"));
    il.gap_close_a = 5; /* the rating still holds */
    assert_int_equal(sweep_interlock_check(&il, 2.7, 0, 0, 10, &e), ML_EINTERLOCK);
    assert_non_null(strstr(e.msg, "rating"));
    il = sweep_interlock_default();
    assert_int_equal(sweep_interlock_check(&il, 1, 0, 2.5, 10, &e), ML_EINTERLOCK);
    assert_int_equal(sweep_interlock_check(&il, 1, 0, 0.1, 1000, &e), ML_EINTERLOCK);
    assert_int_equal(sweep_interlock_check(&il, -1, 0, 0, 0, &e), ML_EINTERLOCK);
    assert_int_equal(sweep_interlock_check(&il, 0, 0, 0, 0, &e), ML_OK);
}

/* Nested axes: 3 biases x 2 oscs = 6 runs (the shared data's actuator
 * sweeps), bias outer, osc inner; each run steps every frequency; windows
 * hold max(0.4 s, 6 cycles) of samples; at the end the rig is at rest. */
static void test_nested_axes(void **st)
{
    (void)st;
    fake f = {.ack_ok = 1};
    sweep_program p = {.rest_at_end = 1};
    sweep_op op;
    memset(&op, 0, sizeof op);
    op.kind = SWEEP_OP_SWEEP;
    op.line = 2;
    op.plan.test = TEST_ACTUATOR;
    op.plan.nfreq = 2;
    op.plan.freq_hz[0] = 5;
    op.plan.freq_hz[1] = 40;
    op.plan.nbias = 3;
    op.plan.bias_a[0] = 0.5, op.plan.bias_a[1] = 1.0, op.plan.bias_a[2] = 1.5;
    op.plan.nosc = 2;
    op.plan.osc_a[0] = 0.2, op.plan.osc_a[1] = 0.4;
    assert_int_equal(sweep_program_add(&p, &op, NULL), ML_OK);
    assert_int_equal(sweep_program_steps(&p), 12);
    start(&f, &p);
    run_until_done(&f, 60);
    assert_true(sweep_finished(f.sw));
    assert_int_equal(sweep_status(f.sw, NULL), ML_OK);
    assert_int_equal(f.nruns, 6);
    assert_int_equal(f.nsteps, 12);
    assert_true(f.run_sp[0].bias_a == 0.5 && f.run_sp[0].osc_a == 0.2);
    assert_true(f.run_sp[1].bias_a == 0.5 && f.run_sp[1].osc_a == 0.4);
    assert_true(f.run_sp[5].bias_a == 1.5 && f.run_sp[5].osc_a == 0.4);
    assert_true(f.run_sp[0].amp_mm == 0); /* shaker blocked in an actuator test */
    /* 5 Hz: 6 cycles = 1.2 s = 1200 samples; 40 Hz: 0.4 s = 400 (+-1 rounding of t) */
    assert_true(abs(f.step_samples[0] - 1200) <= 1);
    assert_true(abs(f.step_samples[1] - 400) <= 1);
    assert_true(f.step_freq[0] == 5 && f.step_freq[1] == 40);
    /* duration: 6 runs x (0.5 + 1.2 + 0.5 + 0.4) s = 15.6 s of rig time, plus ack turns */
    assert_true(f.t > 15.6 && f.t < 16.5);
    /* rest: SAFE sent, stream off last */
    assert_true(f.nsend[SWEEP_CMD_SAFE] >= 1);
    assert_true(f.last[SWEEP_CMD_STREAM] == 0);
    assert_int_equal(f.finished, 1);
    sweep_free(f.sw);
    sweep_program_free(&p);
}

/* Lowering the bias under a running oscillation must lower the oscillation
 * first, or the rig would briefly see osc >= bias. */
static void test_command_order_safe(void **st)
{
    (void)st;
    sweep_interlock il = sweep_interlock_default();
    sweep_settings s = sweep_settings_default(&il);
    sweep_program p = {0};
    s.sp.test = TEST_ACTUATOR;
    s.sp.bias_a = 1.5, s.sp.osc_a = 0.4;
    sweep_op a = op_set(&s);
    s.sp.bias_a = 0.3, s.sp.osc_a = 0.2;
    sweep_op b = op_set(&s);
    sweep_program_add(&p, &a, NULL);
    sweep_program_add(&p, &b, NULL);
    sweep_config cfg = sweep_config_default();
    sweep *sw = sweep_new(&cfg, NULL);
    sweep_start(sw, &p, 0, NULL);
    double bias = 0, osc = 0;
    sweep_action act;
    int guard = 0;
    while (!sweep_finished(sw) && guard++ < 100) {
        while (sweep_next_action(sw, &act)) {
            if (act.kind != SWEEP_ACT_SEND)
                continue;
            if (act.cmd.kind == SWEEP_CMD_BIAS)
                bias = act.cmd.value;
            if (act.cmd.kind == SWEEP_CMD_OSC)
                osc = act.cmd.value;
            assert_true(osc == 0 || osc < bias);
            sweep_on_ack(sw, act.seq, 1, NAN, 0);
        }
    }
    assert_true(sweep_finished(sw));
    assert_true(bias == 0.3 && osc == 0.2);
    sweep_free(sw);
    sweep_program_free(&p);
}

static sweep_program stiffness_program(double settle)
{
    sweep_interlock il = sweep_interlock_default();
    sweep_settings s = sweep_settings_default(&il);
    s.sp.bias_a = 1.0;
    s.sp.amp_mm = 0.25;
    s.settle_s = settle;
    sweep_program p = {.rest_at_end = 1};
    sweep_op a = op_set(&s);
    sweep_program_add(&p, &a, NULL);
    sweep_op op;
    memset(&op, 0, sizeof op);
    op.kind = SWEEP_OP_SWEEP;
    op.line = 2;
    op.plan.test = TEST_STIFFNESS;
    op.plan.nfreq = 4;
    sweep_freq_spacing(10, 80, 4, 1, op.plan.freq_hz, NULL);
    sweep_program_add(&p, &op, NULL);
    return p;
}

/* A force limit with action zero trips mid-sweep: the program stops with
 * ML_ELIMIT, the coil is zeroed (SAFE), the trip is an event naming it. */
static void test_limit_trip_zero(void **st)
{
    (void)st;
    fake f = {.ack_ok = 1, .force_amp = 10};
    sweep_program p = stiffness_program(0.2);
    sweep_limit lim = {SWEEP_CH_FORCE, 50, SWEEP_LIM_ZERO};
    assert_int_equal(sweep_settings_add_limit(&p.ops[0].set, lim, NULL), ML_OK);
    start(&f, &p);
    for (int i = 0; i < 1500; i++)
        step_rig(&f);
    assert_false(sweep_finished(f.sw));
    int safe_before = f.nsend[SWEEP_CMD_SAFE];
    f.force_amp = 80; /* the mount stiffens: the force crosses 50 N */
    run_until_done(&f, 30);
    ml_err e = {0};
    assert_int_equal(sweep_status(f.sw, &e), ML_ELIMIT);
    assert_non_null(strstr(e.msg, "force"));
    assert_true(f.nsend[SWEEP_CMD_SAFE] == safe_before + 1);
    assert_true(f.nsteps < 4);
    int saw = 0;
    for (int i = 0; i < f.nevents && i < 8; i++) {
        saw |= strstr(f.event[i], "limit: force") != NULL;
        /* the kind is the record's, not read from the words ("coil zeroed" is no limit) */
        assert_int_equal(f.event_kind[i] == SWEEP_EV_LIMIT, strncmp(f.event[i], "limit:", 6) == 0);
    }
    assert_true(saw);
    sweep_free(f.sw);
    sweep_program_free(&p);
}

/* Warn only records an event (once per step) and the sweep completes;
 * hold stops the excitation and waits for resume, which restarts the step. */
static void test_limit_warn_and_hold(void **st)
{
    (void)st;
    fake f = {.ack_ok = 1, .force_amp = 80};
    sweep_program p = stiffness_program(0.1);
    sweep_settings_add_limit(&p.ops[0].set, (sweep_limit){SWEEP_CH_FORCE, 50, SWEEP_LIM_WARN}, NULL);
    start(&f, &p);
    run_until_done(&f, 30);
    assert_int_equal(sweep_status(f.sw, NULL), ML_OK);
    assert_int_equal(f.nsteps, 4);
    assert_true(f.nevents >= 4 && f.nevents <= 6);
    for (int i = 0; i < f.nevents && i < 8; i++)
        assert_int_equal(f.event_kind[i], SWEEP_EV_LIMIT); /* every warning is a limit's */
    sweep_free(f.sw);

    fake g = {.ack_ok = 1, .force_amp = 80};
    sweep_settings_add_limit(&p.ops[0].set, (sweep_limit){SWEEP_CH_FORCE, 60, SWEEP_LIM_HOLD}, NULL);
    start(&g, &p);
    for (int i = 0; i < 2000; i++)
        step_rig(&g);
    assert_int_equal(sweep_get_state(g.sw), SWEEP_HELD);
    assert_true(g.last[SWEEP_CMD_FREQ] == 0); /* excitation off */
    g.force_amp = 10;
    sweep_resume(g.sw, g.t);
    drain(&g);
    run_until_done(&g, 40);
    assert_int_equal(sweep_status(g.sw, NULL), ML_OK);
    assert_int_equal(g.nsteps, 4);
    assert_true(abs(g.step_samples[0] - 600) <= 1); /* 10 Hz: 6 cycles; restarted step is whole */
    sweep_free(g.sw);
    sweep_program_free(&p);
}

/* A NAK stops the program (coil zeroed); silence past the ack timeout too. */
static void test_nak_and_timeout(void **st)
{
    (void)st;
    fake f = {.ack_ok = 0};
    sweep_program p = stiffness_program(0.1);
    start(&f, &p);
    run_until_done(&f, 10);
    assert_int_equal(sweep_status(f.sw, NULL), ML_EPROTO);
    sweep_free(f.sw);

    fake g = {.ack_ok = 1, .no_acks = 1};
    start(&g, &p);
    run_until_done(&g, 10);
    ml_err e = {0};
    assert_int_equal(sweep_status(g.sw, &e), ML_ETIMEOUT);
    assert_true(g.t >= 2.0 && g.t < 5.5); /* 2 s for the ack, 2 s more for the rest commands */
    sweep_free(g.sw);
    sweep_program_free(&p);
}

/* Progress: steps count up, time remaining falls to zero and starts near
 * the plan's expected duration. */
static void test_progress(void **st)
{
    (void)st;
    fake f = {.ack_ok = 1};
    sweep_program p = stiffness_program(0.5);
    sweep_interlock il = sweep_interlock_default();
    sweep_settings s0 = sweep_settings_default(&il);
    double expect = sweep_program_duration(&p, &s0);
    /* 10, 20, 40, 80 Hz: windows 0.6, 0.4, 0.4, 0.4 s, settle 0.5 s each */
    assert_true(fabs(expect - (0.6 + 0.4 * 3 + 4 * 0.5)) < 1e-9);
    start(&f, &p);
    sweep_progress pr;
    sweep_get_progress(f.sw, &pr);
    assert_true(fabs(pr.remaining_s - expect) < 1e-9);
    assert_int_equal(pr.steps_total, 4);
    double last = pr.remaining_s;
    while (!sweep_finished(f.sw) && f.t < 20) {
        step_rig(&f);
        sweep_get_progress(f.sw, &pr);
        assert_true(pr.remaining_s <= last + 1e-9);
        last = pr.remaining_s;
    }
    assert_int_equal(pr.steps_done, 4);
    assert_true(pr.remaining_s == 0);
    sweep_free(f.sw);
    sweep_program_free(&p);
}

/* Operator stop: ML_ECANCEL, excitation off; a wait op counts host time. */
static void test_stop_and_wait(void **st)
{
    (void)st;
    fake f = {.ack_ok = 1};
    sweep_program p = {.rest_at_end = 1};
    sweep_op w;
    memset(&w, 0, sizeof w);
    w.kind = SWEEP_OP_WAIT;
    w.seconds = 1.0;
    sweep_program_add(&p, &w, NULL);
    w.kind = SWEEP_OP_NOTE;
    snprintf(w.text, sizeof w.text, "after the wait");
    sweep_program_add(&p, &w, NULL);
    start(&f, &p);
    run_until_done(&f, 5);
    assert_int_equal(sweep_status(f.sw, NULL), ML_OK);
    assert_true(f.t >= 1.0 && f.t < 1.1);
    assert_int_equal(f.nnotes, 1);
    sweep_free(f.sw);

    fake g = {.ack_ok = 1};
    sweep_program q = stiffness_program(0.1);
    start(&g, &q);
    for (int i = 0; i < 300; i++)
        step_rig(&g);
    sweep_stop(g.sw, g.t);
    drain(&g);
    assert_true(sweep_finished(g.sw));
    assert_int_equal(sweep_status(g.sw, NULL), ML_ECANCEL);
    assert_true(g.last[SWEEP_CMD_FREQ] == 0);
    sweep_free(g.sw);
    sweep_program_free(&p);
    sweep_program_free(&q);
}

/* The settle time runs from the rig time at which the last command took
 * effect (the ack's t_effect), not from when the ack arrived: samples
 * taken before it never count. */
static void test_settle_from_t_effect(void **st)
{
    (void)st;
    fake f = {.ack_ok = 1, .effect_delay = 0.25};
    sweep_program p = stiffness_program(0.3);
    start(&f, &p);
    double effect_of_step1 = NAN;
    while (!sweep_finished(f.sw) && f.t < 20) {
        if (f.nsteps == 0 && sweep_get_state(f.sw) == SWEEP_SETTLE && isnan(effect_of_step1))
            effect_of_step1 = f.last_effect;
        step_rig(&f);
    }
    assert_int_equal(sweep_status(f.sw, NULL), ML_OK);
    assert_false(isnan(effect_of_step1));
    /* window opens at the first sample at or after t_effect + settle */
    assert_true(f.step_t0[0] >= effect_of_step1 + 0.3 - 1e-9);
    assert_true(f.step_t0[0] < effect_of_step1 + 0.3 + 1.5 / RATE);
    sweep_free(f.sw);
    sweep_program_free(&p);
}

/* A step whose samples are suspect is retaken from its settle with a fresh
 * window (SWEEP_IN_FIRST resets the shell's buffer), at most
 * SWEEP_MAX_RETAKES times, each an event. */
static void test_retake_step(void **st)
{
    (void)st;
    fake f = {.ack_ok = 1};
    sweep_program p = stiffness_program(0.1);
    start(&f, &p);
    while (sweep_get_state(f.sw) != SWEEP_RECORD)
        step_rig(&f);
    for (int i = 0; i < 100; i++)
        step_rig(&f);
    int ev0 = f.nevents;
    sweep_retake_step(f.sw, "test", f.t);
    drain(&f);
    assert_int_equal(sweep_get_state(f.sw), SWEEP_SETTLE);
    assert_int_equal(f.nevents, ev0 + 1);
    assert_non_null(strstr(f.event[ev0], "retaken: test"));
    run_until_done(&f, 20);
    assert_int_equal(sweep_status(f.sw, NULL), ML_OK);
    assert_int_equal(f.nsteps, 4);
    assert_true(abs(f.step_samples[0] - 600) <= 1); /* the whole fresh window only */
    sweep_free(f.sw);

    fake g = {.ack_ok = 1};
    start(&g, &p);
    while (sweep_get_state(g.sw) != SWEEP_RECORD)
        step_rig(&g);
    for (int k = 0; k < SWEEP_MAX_RETAKES + 2; k++) {
        sweep_retake_step(g.sw, "again", g.t);
        drain(&g);
        step_rig(&g);
    }
    assert_int_equal(g.nevents, SWEEP_MAX_RETAKES + 1); /* the last: "kept despite" */
    assert_non_null(strstr(g.event[SWEEP_MAX_RETAKES], "kept despite"));
    run_until_done(&g, 20);
    assert_int_equal(g.nsteps, 4);
    sweep_free(g.sw);
    sweep_program_free(&p);
}

/* No samples while stepping for stall_s: the link is taken as lost. */
static void test_stall(void **st)
{
    (void)st;
    fake f = {.ack_ok = 1};
    sweep_program p = stiffness_program(0.1);
    start(&f, &p);
    for (int i = 0; i < 100; i++)
        step_rig(&f);
    for (int i = 0; i < 4000 && !sweep_finished(f.sw); i++) {
        f.t += 0.001;
        sweep_on_tick(f.sw, f.t);
        drain(&f);
    }
    assert_int_equal(sweep_status(f.sw, NULL), ML_ELINK);
    sweep_free(f.sw);
    sweep_program_free(&p);
}

/* Issue 14: a rig whose sample times hardly advance (it claims ten times
 * the rate it delivers; or 4e9 Hz) kept a window open for ever while its
 * samples kept the stall guard quiet.  The host's clock bounds each step:
 * ML_ETIMEOUT at sweep_step_bound_s after the step began settling. */
static void test_slow_rig_clock_bounded_by_host(void **st)
{
    (void)st;
    fake f = {.ack_ok = 1};
    sweep_program p = stiffness_program(0.1);
    start(&f, &p);
    double h0 = f.t, done_at = -1;
    for (int i = 0; i < 20000 && done_at < 0; i++) {
        double trig = h0 + (f.t - h0) / 10;
        sweep_sample s = {trig, 1.0, 0.1 * sin(2 * M_PI * 10 * trig), 0};
        sweep_on_sample(f.sw, &s);
        drain(&f);
        f.t += 0.001;
        sweep_on_tick(f.sw, f.t);
        drain(&f);
        if (sweep_get_state(f.sw) == SWEEP_FINISHING || sweep_finished(f.sw))
            done_at = f.t - h0;
    }
    ml_err e = {0};
    assert_int_equal(sweep_status(f.sw, &e), ML_ETIMEOUT);
    assert_non_null(strstr(e.msg, "host time"));
    double bound = sweep_step_bound_s(0.1, 0.6, sweep_config_default().stall_s); /* 6 cycles at 10 Hz */
    fprintf(stderr, "# %s (after %.3f s, bound %.3f s)\n", e.msg, done_at, bound);
    assert_true(done_at > bound - 0.01 && done_at < bound + 0.01);
    assert_int_equal(f.nsteps, 0);
    sweep_free(f.sw);
    sweep_program_free(&p);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_freq_spacing),
        cmocka_unit_test(test_window),
        cmocka_unit_test(test_interlocks),
        cmocka_unit_test(test_nested_axes),
        cmocka_unit_test(test_command_order_safe),
        cmocka_unit_test(test_limit_trip_zero),
        cmocka_unit_test(test_limit_warn_and_hold),
        cmocka_unit_test(test_nak_and_timeout),
        cmocka_unit_test(test_progress),
        cmocka_unit_test(test_stop_and_wait),
        cmocka_unit_test(test_stall),
        cmocka_unit_test(test_settle_from_t_effect),
        cmocka_unit_test(test_retake_step),
        cmocka_unit_test(test_slow_rig_clock_bounded_by_host),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
