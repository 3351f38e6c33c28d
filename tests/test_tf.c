/*
 * test_tf.c - the controller's text form, its realisations and the discrete
 * filter the rig runs (core/tf.c).
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "core/mount.h"
#include "core/sim.h"
#include "core/tf.h"

static double rel(double complex a, double complex b) { return cabs(a - b) / cabs(b); }

/* Every example of the brief parses to the expected polynomials. */
static void test_parse_examples(void **st)
{
    (void)st;
    ml_err e = {0};
    tf h;
    assert_int_equal(tf_parse(&h, "(s+90)^2/(s*(s+240))", &e), ML_OK);
    assert_int_equal(h.nn, 2);
    assert_int_equal(h.nd, 2);
    assert_true(h.num[0] == 8100 && h.num[1] == 180 && h.num[2] == 1);
    assert_true(h.den[0] == 0 && h.den[1] == 240 && h.den[2] == 1);

    assert_int_equal(tf_parse(&h, "0.3s^2+4s+5000", &e), ML_OK);
    assert_int_equal(h.nd, 0);
    assert_int_equal(h.nn, 2);
    assert_true(h.num[2] == 0.3 && h.num[1] == 4 && h.num[0] == 5000);
    assert_false(tf_is_proper(&h));

    assert_int_equal(tf_parse(&h, "(0.3*s^2 + 4*s + 5000)/(0.3*s^2+4*s+5200)", &e), ML_OK);
    double complex s = I * 2 * M_PI * 40;
    double complex want = (0.3 * s * s + 4 * s + 5000) / (0.3 * s * s + 4 * s + 5200);
    assert_true(rel(tf_eval(&h, s), want) < 1e-15);
    assert_true(h.den[2] == 1.0); /* normalised */

    assert_int_equal(tf_parse(&h, "-2.5", &e), ML_OK);
    assert_true(tf_eval(&h, s) == -2.5);

    assert_int_equal(tf_parse(&h, "1e3/(s+1e3)", &e), ML_OK);
    assert_true(rel(tf_eval(&h, 1000 * I), 1000 / (1000 + 1000 * I)) < 1e-15);

    /* implicit multiplication, unary minus, nested parentheses, blanks */
    assert_int_equal(tf_parse(&h, " 2s (s+1)(s+2) / ((s+3)^3) - -1 ", &e), ML_OK);
    want = 2 * s * (s + 1) * (s + 2) / cpow(s + 3, 3) + 1;
    assert_true(rel(tf_eval(&h, s), want) < 1e-14);
    assert_int_equal(tf_parse(&h, "s/s", &e), ML_OK); /* shared s cancelled */
    assert_int_equal(h.nn, 0);
    assert_int_equal(h.nd, 0);
    assert_true(h.num[0] == 1);
    assert_int_equal(tf_parse(&h, "(s+1)^0", &e), ML_OK);
    assert_true(h.nn == 0 && h.num[0] == 1);
    assert_int_equal(tf_parse(&h, "1/(s+1) + 1/(s+1)", &e), ML_OK); /* same denominator kept */
    assert_int_equal(h.nd, 1);
    assert_int_equal(tf_parse(&h, "2.5E-4*s+.5", &e), ML_OK);
    assert_true(h.num[1] == 2.5e-4 && h.num[0] == 0.5);
}

/* Hostile text: deep nesting is refused (no stack exhaustion), and random
 * strings over the grammar's alphabet either parse to something tf_format
 * writes back identically or are refused with a column.  Seeded, so it is
 * the same run every time. */
static void test_parse_hostile(void **st)
{
    (void)st;
    static char deep[20001];
    ml_err e = {0};
    tf h;
    memset(deep, '(', 20000);
    deep[20000] = 0;
    assert_int_equal(tf_parse(&h, deep, &e), ML_ERANGE);
    assert_non_null(strstr(e.msg, "nested deeper"));
    memset(deep, '-', 20000);
    assert_int_equal(tf_parse(&h, deep, &e), ML_ERANGE);
    memset(deep, '(', 64);
    strcpy(deep + 64, "s");
    memset(deep + 65, ')', 64);
    deep[129] = 0;
    assert_int_equal(tf_parse(&h, deep, &e), ML_OK); /* 64 levels are fine */

    static const char alpha[] = "s0123456789.+-*/^()  e";
    unsigned long long x = 88172645463325252ull;
    int accepted = 0;
    for (int it = 0; it < 100000; it++) {
        char buf[40];
        x ^= x << 13, x ^= x >> 7, x ^= x << 17;
        int len = (int)(x % 24);
        for (int k = 0; k < len; k++) {
            x ^= x << 13, x ^= x >> 7, x ^= x << 17;
            buf[k] = alpha[x % (sizeof alpha - 1)];
        }
        buf[len] = 0;
        ml_err pe = {0};
        if (tf_parse(&h, buf, &pe) == ML_OK) {
            accepted++;
            char out[1024];
            tf b;
            tf_format(&h, out, sizeof out);
            if (tf_parse(&b, out, &pe) != ML_OK)
                fail_msg("'%s' parsed, but its formatted form '%s' does not: %s", buf, out, pe.msg);
            assert_true(b.nn == h.nn && b.nd == h.nd);
        } else if (!strstr(pe.msg, "H(s)")) {
            fail_msg("'%s' refused without naming H(s): %s", buf, pe.msg);
        }
    }
    assert_true(accepted > 100); /* the generator does reach valid text */
}

typedef struct bad_case {
    const char *text;
    ml_status code;
    const char *msg; /* a substring the message must hold */
} bad_case;

/* Malformed input is refused, naming the column and what was expected. */
static void test_parse_refusals(void **st)
{
    (void)st;
    static const bad_case cases[] = {
        {"", ML_EPARSE, "empty"},
        {"   ", ML_EPARSE, "empty"},
        {"s+", ML_EPARSE, "column 3: expected a number, 's' or '(' but found the end"},
        {"(s+1", ML_EPARSE, "column 5: expected an operator or ')'"},
        {"s+1)", ML_EPARSE, "column 4: expected an operator (+ - * / ^) or the end but found ')'"},
        {"s^-1", ML_EPARSE, "column 3: expected a non-negative integer exponent"},
        {"s^2.5", ML_EPARSE, "column 4: expected an integer exponent"},
        {"2*x", ML_EPARSE, "column 3: expected a number, 's' or '(' but found 'x'"},
        {"1e999", ML_EPARSE, "column 1: the number '1e999' is not finite"},
        {"s**2", ML_EPARSE, "column 3"},
        {"2e", ML_EPARSE, "column 2"},
        {"1/(s-s)", ML_EINVAL, "column 2: division by zero"},
        {"1/0", ML_EINVAL, "division by zero"},
        {"s^13", ML_ERANGE, "exponent above 12"},
        {"(s+1)^7*(s+1)^7", ML_ERANGE, "degree exceeds 12"},
        {"s\x01", ML_EPARSE, "byte 0x01"},
        {"49ss2e55^7", ML_ERANGE, "overflows"},
        /* found by fuzz_tf: normalising flushed the numerator to zero */
        {"1e-200/(1e200*s)", ML_ERANGE, "underflows"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        ml_err e = {0};
        tf h, keep;
        memset(&h, 0x5a, sizeof h);
        keep = h;
        ml_status got = tf_parse(&h, cases[i].text, &e);
        if (got != cases[i].code || !strstr(e.msg, cases[i].msg))
            fail_msg("'%s': got status %d, message '%s'; wanted %d with '%s'", cases[i].text, got, e.msg,
                     cases[i].code, cases[i].msg);
        assert_memory_equal(&h, &keep, sizeof h); /* unchanged on failure */
    }
}

/* tf_format writes text tf_parse reads back to the same coefficients. */
static void test_format_roundtrip(void **st)
{
    (void)st;
    const char *texts[] = {"(s+90)^2/(s*(s+240))", "-(0.13s^2+2s+5000)/(0.13s^2+2s+5200)", "-2.5", "1e3/(s+1e3)",
                           "(s-3)(s^2-0.1s+7)/(s^3+2s^2+3s+4)"};
    for (size_t i = 0; i < sizeof texts / sizeof texts[0]; i++) {
        ml_err e = {0};
        tf a, b;
        char buf[512];
        assert_int_equal(tf_parse(&a, texts[i], &e), ML_OK);
        int n = tf_format(&a, buf, sizeof buf);
        assert_true(n > 0 && n < (int)sizeof buf);
        if (tf_parse(&b, buf, &e) != ML_OK)
            fail_msg("'%s' formatted as '%s' does not parse: %s", texts[i], buf, e.msg);
        assert_int_equal(a.nn, b.nn);
        assert_int_equal(a.nd, b.nd);
        for (int k = 0; k <= a.nn; k++)
            assert_true(a.num[k] == b.num[k]);
        for (int k = 0; k <= a.nd; k++)
            assert_true(a.den[k] == b.den[k]);
    }
}

/* The realisation reproduces H over 0.1-1000 Hz, also for widely spread
 * poles, and its entries stay of the order of the poles (scaled). */
static void test_to_ss(void **st)
{
    (void)st;
    const char *texts[] = {"(s+90)^2/(s*(s+240))", "(0.3*s^2 + 4*s + 5000)/(0.3*s^2+4*s+5200)", "-2.5",
                           "1e3/(s+1e3)",          "(s+1e3)^3*(s+1)^3/((s+2e3)^3*(s+0.5)^3)",   "7/(s^2+2s+1e6)"};
    for (size_t i = 0; i < sizeof texts / sizeof texts[0]; i++) {
        ml_err e = {0};
        tf h;
        sim_ctrl_ss c;
        assert_int_equal(tf_parse(&h, texts[i], &e), ML_OK);
        assert_int_equal(tf_to_ss(&h, &c, &e), ML_OK);
        for (double f = 0.1; f <= 1000; f *= 1.25) {
            double complex s = I * 2 * M_PI * f;
            double r = rel(tf_ss_eval(&c, s), tf_eval(&h, s));
            if (r > 1e-9)
                fail_msg("%s at %g Hz: realisation off by %g", texts[i], f, r);
        }
        for (int a = 0; a < c.n; a++)
            for (int b = 0; b < c.n; b++)
                assert_true(fabs(c.a[a][b]) < 1e5); /* unscaled companion would hold ~8e9 */
    }
    ml_err e = {0};
    tf h;
    sim_ctrl_ss c;
    assert_int_equal(tf_parse(&h, "s^2/(s+1)", &e), ML_OK);
    assert_int_equal(tf_to_ss(&h, &c, &e), ML_ERANGE);
    assert_non_null(strstr(e.msg, "improper"));
    assert_int_equal(tf_parse(&h, "1/(s+1)^7", &e), ML_OK);
    assert_int_equal(tf_to_ss(&h, &c, &e), ML_ERANGE);
}

/* Tustin with pre-warping matches H exactly at the warp frequency, is close
 * well below Nyquist, and maps s-plane poles to z = (c + p)/(c - p). */
static void test_tustin(void **st)
{
    (void)st;
    const char *texts[] = {"(s+90)^2/(s*(s+240))", "(0.3*s^2 + 4*s + 5000)/(0.3*s^2+4*s+5200)", "1e3/(s+1e3)",
                           "(s-3)(s^2-0.1s+7e4)/((s^2+20s+4e4)*(s+100)*(s^2+300s+9e4))", "-2.5"};
    double fs = 5000;
    for (size_t i = 0; i < sizeof texts / sizeof texts[0]; i++) {
        ml_err e = {0};
        tf h;
        sim_ctrl_sos d;
        assert_int_equal(tf_parse(&h, texts[i], &e), ML_OK);
        for (double fw = 0; fw < 500; fw += 47) {
            assert_int_equal(tf_tustin(&h, fs, fw, &d, &e), ML_OK);
            assert_int_equal(d.nsec, h.nd ? (h.nd + 1) / 2 : 1);
            for (int k = 0; k < d.nsec; k++)
                assert_true(d.a[k][0] == 1.0);
            if (fw > 0) {
                double complex hd = tf_sos_eval(&d, cexp(I * 2 * M_PI * fw / fs));
                double r = rel(hd, tf_eval(&h, I * 2 * M_PI * fw));
                if (r > 1e-9)
                    fail_msg("%s warped at %g Hz: off by %g there", texts[i], fw, r);
            }
            /* the defining property of the bilinear map: H_d(e^{jwT}) = H(j c tan(wT/2)) */
            double c = fw > 0 ? 2 * M_PI * fw / tan(M_PI * fw / fs) : 2 * fs;
            for (double f = 1; f < 2400; f *= 1.7) {
                double complex hd = tf_sos_eval(&d, cexp(I * 2 * M_PI * f / fs));
                double r = rel(hd, tf_eval(&h, I * c * tan(M_PI * f / fs)));
                if (r > 1e-9)
                    fail_msg("%s warped at %g Hz: off by %g at %g Hz", texts[i], fw, r, f);
            }
        }
    }
    /* zero-order hold: the held staircase lags half a sample and droops by sinc */
    ml_err e = {0};
    tf h;
    sim_ctrl_sos d;
    assert_int_equal(tf_parse(&h, "-2.5", &e), ML_OK);
    assert_int_equal(tf_tustin(&h, 1000, 0, &d, &e), ML_OK);
    double f = 100, wT = 2 * M_PI * f / 1000;
    double complex want = -2.5 * sin(wT / 2) / (wT / 2) * cexp(-I * wT / 2);
    assert_true(rel(tf_sos_response(&d, 1000, f), want) < 1e-14);
    /* refusals */
    assert_int_equal(tf_tustin(&h, 1000, 500, &d, &e), ML_EINVAL);
    assert_int_equal(tf_tustin(&h, 0, 0, &d, &e), ML_EINVAL);
    assert_int_equal(tf_parse(&h, "1/(s-2000)", &e), ML_OK);
    assert_int_equal(tf_tustin(&h, 1000, 0, &d, &e), ML_ENUMERIC); /* pole at s = c = 2 fs */
    assert_int_equal(tf_parse(&h, "1/(s+1)^7", &e), ML_OK);
    assert_int_equal(tf_tustin(&h, 1000, 0, &d, &e), ML_ERANGE);
}

/* Running the sections in direct form II transposed on samples of a sine
 * gives, in steady state, the gain tf_sos_eval predicts: the coefficients
 * are what a firmware loop needs, not merely a formula. */
static void test_sos_filter_run(void **st)
{
    (void)st;
    ml_err e = {0};
    tf h;
    sim_ctrl_sos d;
    double fs = 2000, f = 45;
    assert_int_equal(tf_parse(&h, "(s+90)^2/((s+5)*(s+240))*1e3/(s+1e3)", &e), ML_OK);
    assert_int_equal(tf_tustin(&h, fs, f, &d, &e), ML_OK);
    double w[SIM_SOS_MAX][2] = {{0}};
    int n = 40000;
    double complex acc = 0;
    int count = 0;
    for (int k = 0; k < n; k++) {
        double x = sin(2 * M_PI * f * k / fs), y = x * d.gain;
        for (int q = 0; q < d.nsec; q++) {
            double out = d.b[q][0] * y + w[q][0];
            w[q][0] = d.b[q][1] * y - d.a[q][1] * out + w[q][1];
            w[q][1] = d.b[q][2] * y - d.a[q][2] * out;
            y = out;
        }
        if (k >= n - 4000) { /* exactly 90 periods */
            acc += y * cexp(-I * 2 * M_PI * f * k / fs);
            count++;
        }
    }
    double complex meas = acc * 2.0 / count * I; /* phasor of a sine input */
    assert_true(rel(meas, tf_eval(&h, I * 2 * M_PI * f)) < 1e-6);
}

/* What the rig runs is what the prediction uses: the virtual rig's time
 * simulation (sim.h) with the Tustin sections uploaded measures F_T/X_e
 * as the closed form predicts with H replaced by the held controller
 * (tf_sos_response) for the plant's dynamics, and by the sampled staircase
 * (tf_sos_sampled) for the coil's direct force G_s*i, which the force
 * channel, sampled at the controller's ticks, reads without filtering. */
static void test_discrete_controller_in_sim(void **st)
{
    (void)st;
    ml_err e = {0};
    tf h;
    assert_int_equal(tf_parse(&h, "-(s+90)^2/(s*(s+240))", &e), ML_OK);
    double dt = 1.0 / 2000, f = 40;
    sim_config c = sim_config_default();
    c.drive.test = TEST_TUNING;
    c.drive.bias_a = 1.0;
    c.drive.disp_mm = 0.05;
    c.drive.freq_hz = f;
    assert_int_equal(tf_tustin(&h, 1 / dt, f, &c.sos, &e), ML_OK);
    sim *sm;
    assert_int_equal(sim_new(&sm, &c, dt, &e), ML_OK);
    sim_warm_start(sm);
    sim_sample o;
    int per = 50, n = per * 40; /* 40 periods of 50 samples */
    for (int k = 0; k < 20 * per; k++)
        sim_step(sm, &o);
    double complex fx = 0, xx = 0;
    for (int k = 0; k < n; k++) {
        sim_step(sm, &o);
        double complex ph = cexp(-I * 2 * M_PI * f * o.t);
        fx += o.force_n * ph;
        xx += o.disp_mm * ph;
    }
    sim_free(sm);
    double complex meas = fx / xx, sc = I * 2 * M_PI * f;
    double complex hz = tf_sos_response(&c.sos, 1 / dt, f), hs = tf_sos_sampled(&c.sos, 1 / dt, f);
    double complex K = mount_c_ftxe(&c.p, sc), C = mount_c_ftis(&c.p, sc), G = c.p.G_s;
    double complex want = K + (C - G) * hz + G * hs, held = mount_tuning(&c.p, sc, hz);
    double complex cont = mount_tuning(&c.p, sc, tf_eval(&h, sc));
    if (!(cabs(meas - want) < 1e-4 * cabs(want)))
        fail_msg("sim measures %g%+gj, the sampled prediction is %g%+gj (held: %g%+gj, continuous H: %g%+gj)",
                 creal(meas), cimag(meas), creal(want), cimag(want), creal(held), cimag(held), creal(cont),
                 cimag(cont));
    assert_true(cabs(held - meas) < 5e-3 * cabs(meas));      /* the hold alone: within 0.5% */
    assert_true(cabs(cont - meas) > 10 * cabs(meas - want)); /* the continuous H is visibly off */
}

/* The continuous realisation drives the time simulation as H itself: sim.h
 * with tf_to_ss's controller measures the closed form of eq. 4.18. */
static void test_continuous_controller_in_sim(void **st)
{
    (void)st;
    ml_err e = {0};
    tf h;
    assert_int_equal(tf_parse(&h, "-(s+90)^2/((s+2)*(s+240))", &e), ML_OK);
    double dt = 1.0 / 5000, f = 47;
    sim_config c = sim_config_default();
    c.drive.test = TEST_TUNING;
    c.drive.bias_a = 1.0;
    c.drive.disp_mm = 0.05;
    c.drive.freq_hz = f;
    assert_int_equal(tf_to_ss(&h, &c.ctrl, &e), ML_OK);
    sim *sm;
    assert_int_equal(sim_new(&sm, &c, dt, &e), ML_OK);
    sim_warm_start(sm);
    sim_sample o;
    int n = 5000; /* 1 s = 47 periods */
    for (int k = 0; k < 2500; k++)
        sim_step(sm, &o);
    double complex fx = 0, xx = 0;
    for (int k = 0; k < n; k++) {
        sim_step(sm, &o);
        double complex ph = cexp(-I * 2 * M_PI * f * o.t);
        fx += o.force_n * ph;
        xx += o.disp_mm * ph;
    }
    sim_free(sm);
    double complex meas = fx / xx, sc = I * 2 * M_PI * f, want = mount_tuning(&c.p, sc, tf_eval(&h, sc));
    if (!(cabs(meas - want) < 1e-4 * cabs(want)))
        fail_msg("sim measures %g%+gj, eq. 4.18 with H gives %g%+gj", creal(meas), cimag(meas), creal(want),
                 cimag(want));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_parse_examples),
        cmocka_unit_test(test_parse_refusals),
        cmocka_unit_test(test_parse_hostile),
        cmocka_unit_test(test_format_roundtrip),
        cmocka_unit_test(test_to_ss),
        cmocka_unit_test(test_tustin),
        cmocka_unit_test(test_sos_filter_run),
        cmocka_unit_test(test_discrete_controller_in_sim),
        cmocka_unit_test(test_continuous_controller_in_sim),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
