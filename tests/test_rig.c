/*
 * test_rig.c - the virtual rig as firmware: what it refuses, what it
 * measures, and how it behaves to a raw protocol client on its pty.
 *
 * The raw client below speaks drivers/proto directly (no link), so these
 * tests see exactly the rig's frames: a resent tag, the interlock table,
 * the sensor noise and ADC steps, the travel trip, the uploaded controller.
 */
#include <math.h>
#include <poll.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "bench/hooks.h"
#include "core/mount.h"
#include "core/sine.h"
#include "drivers/link.h"
#include "drivers/proto.h"
#include "drivers/pty.h"
#include "drivers/rig.h"
#include "drivers/rig_internal.h"

typedef struct client {
    int fd;
    proto_decoder d;
    uint16_t seq;
    uint8_t buf[4096];
    size_t n, pos; /* bytes read and not yet decoded: buf[pos..n) */
} client;

static void c_send(client *c, proto_frame *f)
{
    uint8_t w[PROTO_MAX_WIRE];
    size_t n;
    f->seq = c->seq++;
    assert_int_equal(proto_encode(f, w, sizeof w, &n), PROTO_OK);
    assert_int_equal(pty_write(c->fd, w, n, NULL), (ssize_t)n);
}

/* The next good frame from the rig (waiting up to 3 s); 0 on timeout. */
static int c_next(client *c, proto_frame *out)
{
    for (int turns = 0; turns < 300;) {
        while (c->pos < c->n)
            if (proto_decoder_push(&c->d, c->buf[c->pos++], out) == PROTO_OK)
                return 1;
        ssize_t k = pty_read(c->fd, c->buf, sizeof c->buf, NULL);
        assert_true(k >= 0);
        c->n = (size_t)k;
        c->pos = 0;
        if (k == 0) {
            struct pollfd p = {c->fd, POLLIN, 0};
            poll(&p, 1, 10);
            turns++;
        }
    }
    return 0;
}

/* Wait for the next frame with id `want`; frames before it go to `each`
 * (may be NULL). */
static int c_wait(client *c, uint8_t want, proto_frame *out, void (*each)(const proto_frame *, void *), void *arg)
{
    while (c_next(c, out)) {
        if (out->id == want)
            return 1;
        if (each)
            each(out, arg);
    }
    return 0;
}

static void c_open(client *c, rig *r)
{
    memset(c, 0, sizeof *c);
    ml_err e = {0};
    assert_int_equal(pty_open(rig_port(r), &c->fd, &e), ML_OK);
    proto_decoder_init(&c->d);
    proto_frame f = {.id = PROTO_HELLO, .u.hello_version = PROTO_VERSION}, g;
    c_send(c, &f);
    assert_true(c_wait(c, PROTO_DESCRIPTOR, &g, NULL, NULL));
}

static proto_ack c_cmd(client *c, uint8_t id, uint16_t tag, double v)
{
    proto_frame f = {.id = id}, g;
    f.u.cmd.id = id;
    f.u.cmd.tag = tag;
    if (id == PROTO_SET_TEST || id == PROTO_STREAM)
        f.u.cmd.u.test = (uint8_t)v;
    else
        f.u.cmd.u.value = v;
    c_send(c, &f);
    for (;;) {
        assert_true(c_wait(c, PROTO_ACK, &g, NULL, NULL));
        if (g.u.ack.tag == tag)
            return g.u.ack;
    }
}

static rig *new_rig(int noise, const char *effect)
{
    rig_opts o = rig_opts_default();
    o.noise = noise;
    ml_err e = {0};
    if (effect)
        assert_int_equal(effects_parse(&o.effects, effect, &e), ML_OK);
    rig *r;
    assert_int_equal(rig_new(&r, &o, &e), ML_OK);
    assert_int_equal(rig_start(r, &e), ML_OK);
    return r;
}

/* The interlocks of physics.md and the rig's ranges, one row per refusal
 * (and the acceptances around them), in order on one rig. */
static void test_interlock_table(void **st)
{
    (void)st;
    rig *r = new_rig(0, NULL);
    client c;
    c_open(&c, r);
    static const struct {
        uint8_t id;
        double v;
        proto_status want;
        double detail;
    } rows[] = {
        {PROTO_SET_OSC, 0.2, PROTO_ST_INTERLOCK, 0}, /* no bias yet: osc >= bias */
        {PROTO_SET_BIAS, -0.1, PROTO_ST_BADARG, 0},
        {PROTO_SET_BIAS, 2.7, PROTO_ST_RANGE, RIG_COIL_A},    /* coil rating */
        {PROTO_SET_BIAS, 2.2, PROTO_ST_INTERLOCK, RIG_GAP_A}, /* at the gap current */
        {PROTO_SET_BIAS, 1.0, PROTO_ST_OK, 0},
        {PROTO_SET_OSC, 1.0, PROTO_ST_INTERLOCK, 1.0}, /* osc == bias */
        {PROTO_SET_OSC, 0.6, PROTO_ST_OK, 0},
        {PROTO_SET_BIAS, 0.5, PROTO_ST_INTERLOCK, 0.6},       /* bias may not drop under osc */
        {PROTO_SET_BIAS, 1.5, PROTO_ST_INTERLOCK, RIG_GAP_A}, /* 1.5 + 0.6 >= 2.0 */
        {PROTO_SET_BIAS, 1.3, PROTO_ST_OK, 0},
        {PROTO_SET_SHAKER, 2.5, PROTO_ST_RANGE, RIG_TRAVEL_MM},
        {PROTO_SET_SHAKER, 0.5, PROTO_ST_OK, 0},
        {PROTO_SET_FREQ, 600, PROTO_ST_RANGE, RIG_FREQ_MAX_HZ},
        {PROTO_SET_FREQ, INFINITY, PROTO_ST_BADARG, 0},
        {PROTO_SET_FREQ, 25, PROTO_ST_OK, 0},
        {PROTO_SET_TEST, 4, PROTO_ST_UNSUPPORTED, 0}, /* passive is model-only */
        {PROTO_SET_TEST, TEST_PLUNGER, PROTO_ST_OK, 0},
    };
    for (size_t i = 0; i < sizeof rows / sizeof rows[0]; i++) {
        proto_ack a = c_cmd(&c, rows[i].id, (uint16_t)(100 + i), rows[i].v);
        if (a.status != rows[i].want)
            fprintf(stderr, "row %zu: status %d, want %d\n", i, a.status, rows[i].want);
        assert_int_equal(a.status, rows[i].want);
        assert_int_equal(a.cmd, rows[i].id);
        if (rows[i].detail != 0)
            assert_true(fabs(a.detail - rows[i].detail) < 1e-12);
    }
    rig_stats rs;
    rig_get_stats(r, &rs);
    assert_int_equal(rs.refused, 11);
    pty_close(c.fd);
    rig_free(r);
}

/* A command resent with the same tag (its ACK was lost) is answered again
 * and not executed twice: the second SET_BIAS 2.0 under tag 7 is the resend
 * of SET_BIAS 1.0, so the bias stays 1.0 A (seen in the current samples). */
static void handle_samples(const proto_frame *f, void *arg)
{
    double *acc = arg; /* [sum, n] of current, A */
    if (f->id != PROTO_SAMPLES)
        return;
    for (int k = 0; k < f->u.samples.count; k++) {
        acc[0] += f->u.samples.v[k][0] * (RIG_RANGE_A / 32767.0);
        acc[1] += 1;
    }
}

static void test_resent_tag_not_executed_twice(void **st)
{
    (void)st;
    rig *r = new_rig(0, NULL);
    client c;
    c_open(&c, r);
    proto_ack a = c_cmd(&c, PROTO_SET_BIAS, 7, 1.0);
    assert_int_equal(a.status, PROTO_ST_OK);
    proto_ack b = c_cmd(&c, PROTO_SET_BIAS, 7, 2.0);
    assert_int_equal(b.status, PROTO_ST_OK);
    assert_int_equal(b.sample_index, a.sample_index); /* the same answer, replayed */
    a = c_cmd(&c, PROTO_STREAM, 8, 1);
    double acc[2] = {0, 0};
    proto_frame g;
    for (int i = 0; i < 20; i++)
        assert_true(c_wait(&c, PROTO_SAMPLES, &g, handle_samples, acc)), handle_samples(&g, acc);
    assert_true(acc[1] > 100);
    assert_true(fabs(acc[0] / acc[1] - 1.0) < 1e-3);
    rig_stats rs;
    rig_get_stats(r, &rs);
    assert_int_equal(rs.commands, 2); /* SET_BIAS once, STREAM once */
    pty_close(c.fd);
    rig_free(r);
}

/* Sensor noise and ADC: an idle rig (nothing moving) streams pure noise;
 * its standard deviations match the data README's 0.05 N, 2e-4 mm, 1e-3 A
 * within 10% (thousands of samples: a few % sampling error), and every value
 * sits on its ADC step. */
static void test_noise_levels_and_quantisation(void **st)
{
    (void)st;
    ml_link *l;
    ml_err e = {0};
    link_opts o = link_opts_default();
    o.seed = 42;
    assert_int_equal(link_open(&l, "sim", &o, &e), ML_OK);
    proto_cmd on = link_cmd_stream(1);
    assert_int_equal(link_command(l, &on, 3, NULL, &e), ML_OK);
    static link_sample s[20000];
    size_t n = 0;
    double t0 = link_now();
    while (n < 8000 && link_now() - t0 < 10) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, 1, 10);
        link_poll(l, link_now(), NULL);
        n += link_read_samples(l, s + n, 20000 - n);
    }
    assert_true(n >= 8000);
    const proto_desc *d = link_desc(l);
    double sum[3] = {0}, sq[3] = {0};
    for (size_t k = 0; k < n; k++) {
        double v[3] = {s[k].current_a, s[k].disp_mm, s[k].force_n};
        for (int ch = 0; ch < 3; ch++) {
            sum[ch] += v[ch];
            sq[ch] += v[ch] * v[ch];
            double steps = v[ch] / d->scale[ch];
            assert_true(fabs(steps - nearbyint(steps)) < 1e-6);
        }
    }
    const double want[3] = {1e-3, 2e-4, 0.05};
    for (int ch = 0; ch < 3; ch++) {
        double m = sum[ch] / n, sd = sqrt(sq[ch] / n - m * m);
        /* quantisation adds scale^2/12 to the variance */
        double expect = sqrt(want[ch] * want[ch] + d->scale[ch] * d->scale[ch] / 12);
        fprintf(stderr, "# channel %d: sd %.4g, expected %.4g\n", ch, sd, expect);
        assert_true(fabs(sd / expect - 1) < 0.1);
        assert_true(fabs(m) < 5 * expect / sqrt((double)n) + 1e-12);
    }
    link_close(l);
}

/* magnetic_stiffness hidden at its largest (k_mag = 20 N/mm) makes the
 * plunger unstable at 1.8 A bias (k_s - k_mag*i^2 + A_s^2/(C1+C2) < 0): the
 * plunger runs away, the rig trips on plunger travel and turns the drive off. */
static void test_travel_limit_trips(void **st)
{
    (void)st;
    rig *r = new_rig(0, "magnetic_stiffness:k_mag=20");
    client c;
    c_open(&c, r);
    assert_int_equal(c_cmd(&c, PROTO_SET_TEST, 1, TEST_ACTUATOR).status, PROTO_ST_OK);
    assert_int_equal(c_cmd(&c, PROTO_SET_FREQ, 2, 10).status, PROTO_ST_OK);
    assert_int_equal(c_cmd(&c, PROTO_SET_BIAS, 3, 1.8).status, PROTO_ST_OK);
    assert_int_equal(c_cmd(&c, PROTO_SET_OSC, 4, 0.1).status, PROTO_ST_OK);
    proto_frame f;
    int travel = 0;
    for (int i = 0; i < 5 && !travel; i++) {
        if (!c_wait(&c, PROTO_FAULT, &f, NULL, NULL))
            break;
        if (f.u.fault.code == PROTO_FAULT_TRAVEL) {
            travel = 1;
            assert_true(fabs(f.u.fault.value) > RIG_PLUNGER_MM);
            assert_true(f.u.fault.limit == RIG_PLUNGER_MM);
        }
    }
    assert_true(travel);
    proto_frame hb;
    assert_true(c_wait(&c, PROTO_HEARTBEAT, &hb, NULL, NULL));
    assert_true(c_wait(&c, PROTO_HEARTBEAT, &hb, NULL, NULL));
    assert_int_equal(hb.u.hb.flags & PROTO_HB_DRIVE, 0); /* drive off */
    assert_int_equal(hb.u.hb.last_fault, PROTO_FAULT_TRAVEL);
    pty_close(c.fd);
    rig_free(r);
}

/* The tuning test runs the uploaded controller: a pure gain H = g (one
 * pass-through biquad) makes the current i = bias + g*x, so the current's
 * fundamental is g times the displacement's. */
static void test_uploaded_controller_runs(void **st)
{
    (void)st;
    ml_link *l;
    ml_err e = {0};
    assert_int_equal(link_open(&l, "sim", NULL, &e), ML_OK);
    sim_ctrl_sos so = {.nsec = 1, .gain = 0.5, .b = {{1, 0, 0}}, .a = {{1, 0, 0}}};
    proto_cmd cmds[] = {link_cmd_test(TEST_TUNING),          link_cmd_sos(&so),
                        link_cmd_value(PROTO_SET_BIAS, 1.0), link_cmd_value(PROTO_SET_SHAKER, 0.2),
                        link_cmd_value(PROTO_SET_FREQ, 20),  link_cmd_stream(1)};
    link_ack a;
    for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++)
        assert_int_equal(link_command(l, &cmds[i], 3, &a, &e), ML_OK);
    static link_sample s[12000];
    static double t[12000], x[12000], cur[12000];
    size_t n = 0;
    double t0 = link_now();
    while (n < 6000 && link_now() - t0 < 10) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, 1, 10);
        link_poll(l, link_now(), NULL);
        n += link_read_samples(l, s + n, 12000 - n);
    }
    assert_true(n >= 6000);
    for (size_t k = 0; k < n; k++) {
        t[k] = s[k].t;
        x[k] = s[k].disp_mm;
        cur[k] = s[k].current_a;
    }
    sine_fit fx, fi;
    assert_int_equal(sine_fit_channel(t, x, n, 20, 1, &fx, &e), ML_OK);
    assert_int_equal(sine_fit_channel(t, cur, n, 20, 1, &fi, &e), ML_OK);
    double complex g = fi.ph[0] / fx.ph[0];
    fprintf(stderr, "# controller gain seen: %.4f A/mm at %.2f deg\n", cabs(g), carg(g) * 180 / M_PI);
    assert_true(fabs(cabs(g) - 0.5) < 0.01);
    /* one sample of hold (ZOH) at 20 Hz: about 0.7 degrees of lag at most */
    assert_true(fabs(carg(g)) * 180 / M_PI < 2);
    assert_true(fabs(fi.offset - 1.0) < 0.01);
    link_close(l);
}

/* Collect n samples of a test from the built-in rig ("sim", effects from
 * link_opts) after the given set-points; fits the fundamental of force over
 * displacement (stiffness) or over current (actuator). */
static double complex measure(const char *effect, mount_test t, double bias, double osc, double disp, double f_hz)
{
    ml_link *l;
    ml_err e = {0};
    link_opts o = link_opts_default();
    if (effect)
        assert_int_equal(effects_parse(&o.effects, effect, &e), ML_OK);
    assert_int_equal(link_open(&l, "sim", &o, &e), ML_OK);
    proto_cmd cmds[] = {link_cmd_test(t),
                        link_cmd_value(PROTO_SET_BIAS, bias),
                        link_cmd_value(PROTO_SET_OSC, osc),
                        link_cmd_value(PROTO_SET_SHAKER, disp),
                        link_cmd_value(PROTO_SET_FREQ, f_hz),
                        link_cmd_stream(1)};
    for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++)
        assert_int_equal(link_command(l, &cmds[i], 3, NULL, &e), ML_OK);
    static link_sample s[15000];
    static double tt[15000], in[15000], fo[15000];
    size_t n = 0;
    double t0 = link_now();
    /* the set-points' transient (the fluid's slow modes) has gone after 0.5 s:
     * fit the second after that */
    while (n < 15000 && link_now() - t0 < 10) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, 1, 10);
        link_poll(l, link_now(), NULL);
        n += link_read_samples(l, s + n, 15000 - n);
    }
    assert_true(n >= 15000);
    link_close(l);
    size_t m = 0;
    for (size_t k = 5000; k < n; k++, m++) {
        tt[m] = s[k].t;
        in[m] = t == TEST_STIFFNESS ? s[k].disp_mm : s[k].current_a;
        fo[m] = s[k].force_n;
    }
    n = m;
    sine_fit fi, ff;
    assert_int_equal(sine_fit_channel(tt, in, n, f_hz, 3, &fi, &e), ML_OK);
    assert_int_equal(sine_fit_channel(tt, fo, n, f_hz, 3, &ff, &e), ML_OK);
    return sine_ratio(&ff, 0, &fi, NULL);
}

/* The rig's shaker path: dynamic stiffness at 0.25 mm, 15 Hz against eq.
 * 4.23 (mount_c_ftxe): 1% in magnitude, 1 degree (noise: 0.05 N on ~45 N). */
static void test_stiffness_matches_closed_form(void **st)
{
    (void)st;
    double complex k = measure(NULL, TEST_STIFFNESS, 1.0, 0, 0.25, 15);
    mount_params p = params_nominal();
    double complex want = mount_c_ftxe(&p, I * 2 * M_PI * 15);
    fprintf(stderr, "# K at 15 Hz: %.2f N/mm at %.2f deg, model %.2f at %.2f\n", cabs(k), carg(k) * 180 / M_PI,
            cabs(want), carg(want) * 180 / M_PI);
    assert_true(fabs(cabs(k) / cabs(want) - 1) < 0.01);
    assert_true(fabs(carg(k / want)) * 180 / M_PI < 1);
}

/* An effect hidden through link_opts reaches the rig's simulation:
 * eddy_lag tau_e = 2 ms lags the actuator's force by what mount_response
 * predicts at 60 Hz (about 37 degrees more than nominal): within 1 degree
 * and 1% in magnitude. */
static void test_hidden_effect_shows(void **st)
{
    (void)st;
    double complex h = measure("eddy_lag:tau_e=0.002", TEST_ACTUATOR, 1.0, 0.4, 0, 60);
    mount_params p = params_nominal();
    effect_set eff = effects_none();
    ml_err e = {0};
    assert_int_equal(effects_parse(&eff, "eddy_lag:tau_e=0.002", &e), ML_OK);
    mount_drive d = {1.0, 0.4, 0};
    double complex want = mount_response(&p, &eff, TEST_ACTUATOR, I * 2 * M_PI * 60, &d);
    double complex nominal = mount_c_ftis(&p, I * 2 * M_PI * 60);
    fprintf(stderr, "# eddy_lag: %.2f N/A at %.2f deg; model %.2f at %.2f; nominal phase %.2f\n", cabs(h),
            carg(h) * 180 / M_PI, cabs(want), carg(want) * 180 / M_PI, carg(nominal) * 180 / M_PI);
    assert_true(fabs(carg(want / nominal)) * 180 / M_PI > 10); /* the scenario is a visible effect */
    assert_true(fabs(carg(h / want)) * 180 / M_PI < 1);
    assert_true(fabs(cabs(h) / cabs(want) - 1) < 0.01);
}

/* A controller asking for more than the coil can take (0.2 mm at 20 A/mm on
 * 1 A bias: 1 +- 4 A) is clamped to [0, 2.6] A by the rig, which raises
 * PROTO_FAULT_CLAMP; no current sample exceeds the rating (plus noise). */
static void test_current_clamp_fault(void **st)
{
    (void)st;
    ml_link *l;
    ml_err e = {0};
    assert_int_equal(link_open(&l, "sim", NULL, &e), ML_OK);
    sim_ctrl_sos so = {.nsec = 1, .gain = 20, .b = {{1, 0, 0}}, .a = {{1, 0, 0}}};
    proto_cmd cmds[] = {
        link_cmd_test(TEST_TUNING),         link_cmd_sos(&so),  link_cmd_value(PROTO_SET_BIAS, 1.0),
        link_cmd_value(PROTO_SET_FREQ, 20), link_cmd_stream(1), link_cmd_value(PROTO_SET_SHAKER, 0.2)};
    for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++)
        assert_int_equal(link_command(l, &cmds[i], 3, NULL, &e), ML_OK);
    static link_sample s[8000];
    size_t n = 0;
    double t0 = link_now();
    while (n < 5000 && link_now() - t0 < 10) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, 1, 10);
        link_poll(l, link_now(), NULL);
        n += link_read_samples(l, s + n, 8000 - n);
    }
    double imax = -1, imin = 9;
    for (size_t k = 0; k < n; k++) {
        imax = fmax(imax, s[k].current_a);
        imin = fmin(imin, s[k].current_a);
    }
    proto_fault f;
    int clamp = 0;
    while (link_next_fault(l, &f))
        clamp += f.code == PROTO_FAULT_CLAMP && f.active && f.limit == RIG_COIL_A;
    fprintf(stderr, "# clamped current between %.4f and %.4f A\n", imin, imax);
    assert_true(clamp >= 1);
    assert_true(imax < RIG_COIL_A + 0.006 && imax > RIG_COIL_A - 0.006); /* reaches the rating, never beyond */
    assert_true(imin > -0.006 && imin < 0.006);
    link_close(l);
}

/* Issue 24: a current law on the engine force that asks for more than the
 * coil can give (a 100% reduction at 60 N would need amperes) is held by the
 * rig all the same: the current saturates at the rating and at zero, never
 * beyond, the CLAMP fault says so, and F_e streams as the fifth channel. */
static void test_transmissibility_law_clamped(void **st)
{
    (void)st;
    ml_link *l;
    ml_err e = {0};
    assert_int_equal(link_open(&l, "sim", NULL, &e), ML_OK);
    sim_ctrl_sos so = {.nsec = 1, .gain = -0.2, .b = {{1, 0, 0}}, .a = {{1, 0, 0}}}; /* -0.2 A/N */
    proto_cmd cmds[] = {link_cmd_test(TEST_TRANSMISSIBILITY), link_cmd_sos(&so),
                        link_cmd_value(PROTO_SET_BIAS, 1.0),  link_cmd_value(PROTO_SET_FORCE, 60),
                        link_cmd_value(PROTO_SET_FREQ, 30),   link_cmd_stream(1)};
    for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++)
        assert_int_equal(link_command(l, &cmds[i], 3, NULL, &e), ML_OK);
    static link_sample s[8000];
    size_t n = 0;
    double t0 = link_now();
    while (n < 5000 && link_now() - t0 < 10) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, 1, 10);
        link_poll(l, link_now(), NULL);
        n += link_read_samples(l, s + n, 8000 - n);
    }
    double imax = -1, imin = 9, femax = 0;
    for (size_t k = 0; k < n; k++) {
        imax = fmax(imax, s[k].current_a);
        imin = fmin(imin, s[k].current_a);
        femax = fmax(femax, fabs(s[k].fe_n));
    }
    proto_fault f;
    int clamp = 0;
    while (link_next_fault(l, &f))
        clamp += f.code == PROTO_FAULT_CLAMP && f.active && f.limit == RIG_COIL_A;
    fprintf(stderr, "# law clamped: current %.4f..%.4f A, |F_e| up to %.2f N\n", imin, imax, femax);
    assert_true(n >= 5000);
    assert_true(clamp >= 1);
    assert_true(imax < RIG_COIL_A + 0.006 && imin > -0.006); /* never beyond the rating, never negative */
    assert_true(femax > 59 && femax < 61.5);                 /* the engine force, on its own channel */
    /* an engine force beyond the exciter's rating is refused */
    proto_cmd over = link_cmd_value(PROTO_SET_FORCE, RIG_EXCITER_N + 1);
    assert_int_equal(link_command(l, &over, 3, NULL, &e), ML_ERANGE);
    link_close(l);
}

/* Issue 14, power-up: before any HELLO the rig executes nothing (each
 * command is answered PROTO_ST_NO_HELLO, not run) and streams nothing; its
 * heartbeats say no drive, no stream.  After the HELLO the same command
 * runs; and the watchdog, armed from power-up, turns a drive off after
 * 0.3 s of console silence. */
static void test_power_up_safe_watchdog_armed(void **st)
{
    (void)st;
    rig *r = new_rig(0, NULL);
    client c;
    memset(&c, 0, sizeof c);
    ml_err e = {0};
    assert_int_equal(pty_open(rig_port(r), &c.fd, &e), ML_OK);
    proto_decoder_init(&c.d);
    proto_ack a = c_cmd(&c, PROTO_SET_BIAS, 1, 1.0);
    assert_int_equal(a.status, PROTO_ST_NO_HELLO);
    a = c_cmd(&c, PROTO_STREAM, 2, 1);
    assert_int_equal(a.status, PROTO_ST_NO_HELLO);
    proto_frame g;
    int hb = 0, samples = 0;
    for (int i = 0; i < 40 && hb < 3; i++) {
        assert_true(c_next(&c, &g));
        samples += g.id == PROTO_SAMPLES;
        if (g.id == PROTO_HEARTBEAT) {
            hb++;
            assert_int_equal(g.u.hb.flags & (PROTO_HB_STREAMING | PROTO_HB_DRIVE), 0);
        }
    }
    assert_int_equal(hb, 3);
    assert_int_equal(samples, 0);
    rig_stats rs;
    rig_get_stats(r, &rs);
    assert_int_equal(rs.commands, 0);
    /* now a session: the same command runs */
    proto_frame h = {.id = PROTO_HELLO, .u.hello_version = PROTO_VERSION};
    c_send(&c, &h);
    assert_true(c_wait(&c, PROTO_DESCRIPTOR, &g, NULL, NULL));
    a = c_cmd(&c, PROTO_SET_BIAS, 3, 1.0);
    assert_int_equal(a.status, PROTO_ST_OK);
    /* silence: the watchdog trips within 0.5 s of rig time and the drive is off */
    int tripped = 0;
    for (int i = 0; i < 200 && !tripped; i++) {
        assert_true(c_next(&c, &g));
        tripped = g.id == PROTO_FAULT && g.u.fault.code == PROTO_FAULT_WATCHDOG && g.u.fault.active;
    }
    assert_true(tripped);
    assert_true(g.u.fault.value > PROTO_WATCHDOG_S && g.u.fault.value < 0.5);
    assert_true(c_wait(&c, PROTO_HEARTBEAT, &g, NULL, NULL));
    assert_int_equal(g.u.hb.flags & PROTO_HB_DRIVE, 0);
    pty_close(c.fd);
    rig_free(r);
}

/* Issue 14, sequence numbers: a command frame whose seq is not newer than
 * the last one accepted is never executed; if it repeats the last command's
 * tag it is answered again.  A HELLO restarts the count whatever its seq. */
static void test_stale_seq_not_executed(void **st)
{
    (void)st;
    rig *r = new_rig(0, NULL);
    client c;
    c_open(&c, r);
    c.seq = 100;
    proto_ack a = c_cmd(&c, PROTO_SET_BIAS, 10, 1.0); /* seq 100 */
    assert_int_equal(a.status, PROTO_ST_OK);
    c_cmd(&c, PROTO_SET_FREQ, 11, 10); /* seq 101 */
    rig_stats rs;
    rig_get_stats(r, &rs);
    assert_int_equal(rs.commands, 2);
    /* a new tag on a reused seq: not executed, not answered */
    c.seq = 101;
    proto_frame f = {.id = PROTO_SET_BIAS};
    f.u.cmd = (proto_cmd){.id = PROTO_SET_BIAS, .tag = 12, .u.value = 1.5};
    c_send(&c, &f);
    /* the last command again on an old seq: re-ACKed, not executed */
    c.seq = 50;
    f = (proto_frame){.id = PROTO_SET_FREQ};
    f.u.cmd = (proto_cmd){.id = PROTO_SET_FREQ, .tag = 11, .u.value = 10};
    c_send(&c, &f);
    proto_frame g;
    int got12 = 0, got11 = 0;
    for (int i = 0; i < 40 && !got11; i++) {
        assert_true(c_next(&c, &g));
        if (g.id == PROTO_ACK) {
            got12 += g.u.ack.tag == 12;
            got11 += g.u.ack.tag == 11;
        }
    }
    assert_int_equal(got11, 1);
    assert_int_equal(got12, 0);
    rig_get_stats(r, &rs);
    assert_int_equal(rs.commands, 2);
    assert_int_equal(rs.stale, 1);
    /* a console that restarted counts from 0 again: its HELLO is accepted */
    c.seq = 0;
    proto_frame h = {.id = PROTO_HELLO, .u.hello_version = PROTO_VERSION};
    c_send(&c, &h);
    assert_true(c_wait(&c, PROTO_DESCRIPTOR, &g, NULL, NULL));
    a = c_cmd(&c, PROTO_SET_BIAS, 1, 0.5); /* seq 1 */
    assert_int_equal(a.status, PROTO_ST_OK);
    rig_get_stats(r, &rs);
    assert_int_equal(rs.commands, 3);
    pty_close(c.fd);
    rig_free(r);
}

/* Issue 14, SET_FREQ 0 is no excitation: with 0.3 A of oscillation on a
 * 1.0 A bias, the coil current afterwards is the bias and nothing else (it
 * used to freeze the sine's phase: a DC offset of up to 0.3 A); the stop
 * waits for a zero crossing, so the current never steps (no sample-to-sample
 * change beyond the sine's own slope and the noise); the ACK says which
 * amplitude is held, and a new frequency drives it again. */
static void test_set_freq_zero_stops_oscillation(void **st)
{
    (void)st;
    ml_link *l;
    ml_err e = {0};
    assert_int_equal(link_open(&l, "sim", NULL, &e), ML_OK);
    proto_cmd cmds[] = {link_cmd_test(TEST_ACTUATOR), link_cmd_value(PROTO_SET_BIAS, 1.0),
                        link_cmd_value(PROTO_SET_OSC, 0.3), link_cmd_value(PROTO_SET_FREQ, 37),
                        link_cmd_stream(1)};
    for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++)
        assert_int_equal(link_command(l, &cmds[i], 3, NULL, &e), ML_OK);
    static link_sample s[20000];
    double t_cmd = 0;
    for (int phase = 0; phase < 3; phase++) {
        for (int stop_at = 0; stop_at < (phase == 1 ? 3 : 1); stop_at++) {
            link_read_samples(l, s, 20000); /* what came before */
            if (phase == 1) {
                /* stop at a few phases of the sine: never an offset */
                link_ack a;
                proto_cmd z = link_cmd_value(PROTO_SET_FREQ, 0);
                assert_int_equal(link_command(l, &z, 3, &a, &e), ML_OK);
                assert_true(a.detail == 0.3);
                t_cmd = a.t_effect;
            } else if (phase == 2) {
                proto_cmd f = link_cmd_value(PROTO_SET_FREQ, 37);
                assert_int_equal(link_command(l, &f, 3, NULL, &e), ML_OK);
            }
            size_t n = 0;
            double t0 = link_now();
            while (n < 3000 + 2000 * (size_t)stop_at && link_now() - t0 < 10) {
                struct pollfd p = {link_fd(l), POLLIN, 0};
                poll(&p, 1, 10);
                link_poll(l, link_now(), NULL);
                n += link_read_samples(l, s + n, 20000 - n);
            }
            assert_true(n >= 3000);
            double lo_i = 9, hi_i = -9, step = 0;
            for (size_t k = 1; k < n; k++) {
                step = fmax(step, fabs(s[k].current_a - s[k - 1].current_a));
                if (phase == 1 ? s[k].t < t_cmd + 0.1 : k < 1000)
                    continue; /* 0.1 s after the command */
                lo_i = fmin(lo_i, s[k].current_a);
                hi_i = fmax(hi_i, s[k].current_a);
            }
            fprintf(stderr, "# phase %d: current %.4f .. %.4f A, largest step %.4f A\n", phase, lo_i, hi_i, step);
            /* the sine's slope per sample (0.3 A x 2 pi 37 Hz / 10 kHz = 0.007 A),
               once more for the stop and the restart (each within one sample of
               a zero crossing), plus noise (1e-3 A rms each side) and an ADC
               count; an abrupt stop steps by up to the 0.3 A amplitude */
            assert_true(step < 2 * 0.007 + 0.008 + 0.0002);
            if (phase == 1) {
                assert_true(lo_i > 1.0 - 0.01 && hi_i < 1.0 + 0.01);
            } else {
                assert_true(hi_i > 1.25 && lo_i < 0.75); /* the 0.3 A oscillation */
            }
        }
    }
    link_close(l);
}

/* The headroom hook (bench/hooks.h) runs the rig's whole per-sample work
 * without a port and reports a positive headroom (simulated seconds per wall
 * second); a rate the rig refuses is refused there too. */
static void test_headroom_hook(void **st)
{
    (void)st;
    ml_err e = {0};
    rig_opts o = rig_opts_default();
    double h = -1;
    assert_int_equal(bench_rig_headroom(&o, 0.2, &h, &e), ML_OK);
    fprintf(stderr, "# rig headroom: %.1f x real time\n", h);
    assert_true(h > 0);
    o.rate_hz = 10;
    assert_int_equal(bench_rig_headroom(&o, 0.2, &h, &e), ML_EINVAL);
    assert_int_equal(e.code, ML_EINVAL);
}

/* The port-less rig (drivers/rig_internal.h) executes what it is told and
 * refuses what its interlocks refuse, as over the wire. */
static void test_offline_rig(void **st)
{
    (void)st;
    ml_err e = {0};
    rig *r;
    assert_int_equal(rig_new_offline(&r, NULL, &e), ML_OK);
    proto_cmd bias = {.id = PROTO_SET_BIAS, .u.value = 1.0};
    assert_int_equal(rig_offline_apply(r, &bias), PROTO_ST_OK);
    proto_cmd over = {.id = PROTO_SET_BIAS, .u.value = RIG_COIL_A + 1};
    assert_true(rig_offline_apply(r, &over) != PROTO_ST_OK);
    rig_offline_run(r, 1000);
    rig_stats rs;
    rig_get_stats(r, &rs);
    assert_int_equal(rs.samples, 1000);
    rig_free(r);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_interlock_table),
        cmocka_unit_test(test_resent_tag_not_executed_twice),
        cmocka_unit_test(test_noise_levels_and_quantisation),
        cmocka_unit_test(test_travel_limit_trips),
        cmocka_unit_test(test_uploaded_controller_runs),
        cmocka_unit_test(test_stiffness_matches_closed_form),
        cmocka_unit_test(test_hidden_effect_shows),
        cmocka_unit_test(test_current_clamp_fault),
        cmocka_unit_test(test_transmissibility_law_clamped),
        cmocka_unit_test(test_power_up_safe_watchdog_armed),
        cmocka_unit_test(test_stale_seq_not_executed),
        cmocka_unit_test(test_set_freq_zero_stops_oscillation),
        cmocka_unit_test(test_headroom_hook),
        cmocka_unit_test(test_offline_rig),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
