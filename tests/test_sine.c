/*
 * test_sine.c - the multi-harmonic sine fit against analytic answers.
 *
 * Guards: exact recovery of noiseless signals (integer and non-integer
 * cycles, large timestamps, uneven sampling); efficiency (the scatter of the
 * fitted quadratures, amplitude and phase against the Cramer-Rao bound
 * 2 sigma^2/N); honesty (the reported standard errors match the observed
 * scatter, for the fit and for a ratio of two channels); THD; refusals.
 */
#include <complex.h>
#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/rng.h"
#include "core/sine.h"

#define NMAX 4096

typedef struct sig {
    double off;
    double complex ph[SINE_MAX_HARM]; /* Y e^{j phi} of y = Y sin(k w t + phi) */
} sig;

static double sig_eval(const sig *s, double f, double t)
{
    double v = s->off;
    for (int k = 1; k <= SINE_MAX_HARM; k++) {
        double complex p = s->ph[k - 1];
        v += cabs(p) * sin(2 * M_PI * k * f * t + carg(p));
    }
    return v;
}

static void make(const sig *s, double f, double t0, double dt, size_t n, double *t, double *y, rng *r,
                 double sigma)
{
    for (size_t i = 0; i < n; i++) {
        t[i] = t0 + (double)i * dt;
        y[i] = sig_eval(s, f, t[i]) + (r ? sigma * rng_normal(r) : 0.0);
    }
}

static const sig rich = {
    .off = 0.73,
    .ph = {120.0 * 0.6 + 120.0 * 0.8 * I, -3.0 + 1.5 * I, 0.8 - 0.2 * I, 0.05 * I, -0.3},
};

static void check_exact(double f, double t0, double dt, size_t n)
{
    static double t[NMAX], y[NMAX];
    make(&rich, f, t0, dt, n, t, y, NULL, 0);
    sine_fit fit;
    ml_err e = {0};
    assert_int_equal(sine_fit_channel(t, y, n, f, 5, &fit, &e), ML_OK);
    assert_true(fabs(fit.offset - rich.off) < 1e-12 * 150);
    /* A timestamp carries |t|*DBL_EPSILON of absolute error, which is
     * k*w*|t|*eps of phase on harmonic k: that, not the fit, bounds the
     * absolute phase of a late step (both here and in the generator). */
    const double tmax = fabs(t[n - 1]);
    for (int k = 0; k < 5; k++) {
        double tol = 150 * (1e-12 + 4 * DBL_EPSILON * 2 * M_PI * (k + 1) * f * tmax);
        assert_true(cabs(fit.ph[k] - rich.ph[k]) < tol);
    }
    assert_true(fit.sigma < 1e-11 + 150 * 4 * DBL_EPSILON * 2 * M_PI * 5 * f * tmax);
    assert_int_equal(fit.n, n);
}

/* Noiseless: every harmonic and the offset back to 1e-12 of the largest amplitude. */
static void test_exact_integer_cycles(void **st)
{
    (void)st;
    check_exact(10.0, 0.0, 1e-3, 1000);
}

static void test_exact_noninteger_cycles(void **st)
{
    (void)st;
    check_exact(7.37, 0.0, 1e-3, 1000); /* 7.37 cycles */
    check_exact(5.0, 0.0, 1e-3, 400);   /* 2 cycles, the data's shortest windows */
    check_exact(1.3, 0.0, 1e-3, 1000);  /* 1.3 cycles */
}

/* A step recorded 40 minutes into a session: phases still refer to t = 0. */
static void test_exact_large_timestamps(void **st)
{
    (void)st;
    check_exact(23.1, 2400.123, 1e-3, 1000);
}

/* Uneven sampling (jittered clock). */
static void test_exact_jittered_times(void **st)
{
    (void)st;
    static double t[NMAX], y[NMAX];
    rng r;
    rng_seed(&r, 7);
    for (size_t i = 0; i < 900; i++)
        t[i] = 0.5 + 1e-3 * ((double)i + 0.4 * (rng_uniform(&r) - 0.5));
    for (size_t i = 0; i < 900; i++)
        y[i] = sig_eval(&rich, 13.0, t[i]);
    sine_fit fit;
    assert_int_equal(sine_fit_channel(t, y, 900, 13.0, 5, &fit, NULL), ML_OK);
    for (int k = 0; k < 5; k++)
        assert_true(cabs(fit.ph[k] - rich.ph[k]) < 1e-12 * 150);
}

/* An even grid with a gap (dropped samples) and one late sample: the fast
 * rotation must re-anchor there rather than assume the grid. */
static void test_exact_grid_with_gap(void **st)
{
    (void)st;
    static double t[NMAX], y[NMAX];
    size_t n = 0;
    for (size_t i = 0; i < 1000; i++) {
        if (i >= 300 && i < 317)
            continue;
        t[n] = 0.25 + 1e-3 * (double)i + (i == 640 ? 3e-4 : 0.0);
        y[n] = sig_eval(&rich, 17.3, t[n]);
        n++;
    }
    sine_fit fit;
    assert_int_equal(sine_fit_channel(t, y, n, 17.3, 5, &fit, NULL), ML_OK);
    for (int k = 0; k < 5; k++)
        assert_true(cabs(fit.ph[k] - rich.ph[k]) < 1e-12 * 150);
    assert_true(fabs(fit.offset - rich.off) < 1e-12 * 150);
}

/* THD = sqrt(sum |H_k|^2, k >= 2) / |H_1| of the fitted harmonics. */
static void test_thd(void **st)
{
    (void)st;
    static double t[NMAX], y[NMAX];
    sig s = {.off = 0, .ph = {10.0, 0, 0.3 * I, 0.4, 0}};
    make(&s, 17.0, 0, 1e-3, 1000, t, y, NULL, 0);
    sine_fit fit;
    assert_int_equal(sine_fit_channel(t, y, 1000, 17.0, 5, &fit, NULL), ML_OK);
    assert_true(fabs(fit.thd - 0.05) < 1e-12);
    /* Fewer harmonics fitted: only the fitted ones count. */
    assert_int_equal(sine_fit_channel(t, y, 1000, 17.0, 3, &fit, NULL), ML_OK);
    assert_true(fabs(fit.thd - 0.03) < 1e-6);
}

typedef struct mc {
    double mre, mim, vre, vim, vamp, vph, mse2, msig;
} mc;

/* Monte Carlo over trials: observed variances of Re, Im, |.|, arg of the
 * fundamental and the mean reported se^2. */
static mc run_mc(double f, size_t n, double sigma, int trials, uint64_t seed)
{
    static double t[NMAX], y[NMAX];
    sig s = {.off = 1.0, .ph = {2.0 * cexp(0.7 * I), 0.1, 0, 0, 0}};
    rng r;
    rng_seed(&r, seed);
    double sre = 0, sim = 0, sre2 = 0, sim2 = 0, sa = 0, sa2 = 0, sp = 0, sp2 = 0, sse = 0, ssg = 0;
    for (int i = 0; i < trials; i++) {
        make(&s, f, 0.2, 1e-3, n, t, y, &r, sigma);
        sine_fit fit;
        assert_int_equal(sine_fit_channel(t, y, n, f, 5, &fit, NULL), ML_OK);
        double complex d = fit.ph[0] - s.ph[0];
        double a = cabs(fit.ph[0]) - cabs(s.ph[0]);
        double p = carg(fit.ph[0] / s.ph[0]);
        sre += creal(d), sim += cimag(d), sre2 += creal(d) * creal(d), sim2 += cimag(d) * cimag(d);
        sa += a, sa2 += a * a, sp += p, sp2 += p * p;
        sse += fit.se[0] * fit.se[0];
        ssg += fit.sigma;
    }
    mc m;
    double nt = trials;
    m.mre = sre / nt, m.mim = sim / nt;
    m.vre = sre2 / nt - m.mre * m.mre;
    m.vim = sim2 / nt - m.mim * m.mim;
    m.vamp = sa2 / nt - (sa / nt) * (sa / nt);
    m.vph = sp2 / nt - (sp / nt) * (sp / nt);
    m.mse2 = sse / nt;
    m.msig = ssg / nt;
    return m;
}

/* With 2000 trials the relative sampling error of a variance is ~3%, so the
 * 1.2x window is ~6 standard deviations wide: it fails only if the fit is
 * inefficient or its errors dishonest. */
static void check_crb(double f, size_t n)
{
    const double sigma = 0.05, A = 2.0;
    mc m = run_mc(f, n, sigma, 2000, 1234 + n);
    const double crb = 2.0 * sigma * sigma / (double)n;
    assert_true(m.vre < 1.2 * crb && m.vre > crb / 1.2);
    assert_true(m.vim < 1.2 * crb && m.vim > crb / 1.2);
    assert_true(m.vamp < 1.2 * crb && m.vamp > crb / 1.2);
    assert_true(m.vph < 1.2 * crb / (A * A) && m.vph > crb / (A * A) / 1.2);
    /* Unbiased: means within 4 standard errors of zero. */
    assert_true(fabs(m.mre) < 4 * sqrt(crb / 2000) && fabs(m.mim) < 4 * sqrt(crb / 2000));
    /* Reported se^2 (per component) matches the observed per-component scatter. */
    double obs = 0.5 * (m.vre + m.vim);
    assert_true(m.mse2 / obs < 1.1 && m.mse2 / obs > 1 / 1.1);
    assert_true(fabs(m.msig / sigma - 1.0) < 0.02);
}

static void test_crb_integer_cycles(void **st)
{
    (void)st;
    check_crb(10.0, 1000);
}

static void test_crb_noninteger_cycles(void **st)
{
    (void)st;
    check_crb(6.61, 1000);
    check_crb(5.0, 400); /* 2 cycles */
}

/* sine_ratio: the value is the ratio of phasors, and its se the scatter. */
static void test_ratio(void **st)
{
    (void)st;
    static double t[NMAX], x[NMAX], fy[NMAX];
    const double f = 31.0, sx = 2e-4, sf = 0.05;
    sig xs = {.off = 0, .ph = {0.25}};
    const double complex K = 240.0 * cexp(0.4 * I);
    sig fs = {.off = 5, .ph = {K * 0.25, 0.02 * K * 0.25 * I}};
    rng r;
    rng_seed(&r, 99);
    double sd2 = 0, sse2 = 0, sh2 = 0, sseh2 = 0;
    const int trials = 1500;
    for (int i = 0; i < trials; i++) {
        make(&xs, f, 0, 1e-3, 500, t, x, &r, sx);
        make(&fs, f, 0, 1e-3, 500, t, fy, &r, sf);
        sine_fit fx, ff;
        assert_int_equal(sine_fit_channel(t, x, 500, f, 5, &fx, NULL), ML_OK);
        assert_int_equal(sine_fit_channel(t, fy, 500, f, 5, &ff, NULL), ML_OK);
        double se, seh;
        double complex k = sine_ratio(&ff, 0, &fx, &se);
        double complex h = sine_ratio(&ff, 1, &fx, &seh);
        sd2 += pow(cabs(k - K), 2), sse2 += se * se;
        sh2 += pow(cabs(h - 0.02 * K * I), 2), sseh2 += seh * seh;
    }
    /* E|d|^2 = 2 se^2 by the definition of se. */
    double ratio = (sd2 / trials) / (2 * sse2 / trials);
    assert_true(ratio > 1 / 1.12 && ratio < 1.12);
    ratio = (sh2 / trials) / (2 * sseh2 / trials);
    assert_true(ratio > 1 / 1.12 && ratio < 1.12);

    /* Noiseless: the exact ratio. */
    make(&xs, f, 0, 1e-3, 500, t, x, NULL, 0);
    make(&fs, f, 0, 1e-3, 500, t, fy, NULL, 0);
    sine_fit fx, ff;
    assert_int_equal(sine_fit_channel(t, x, 500, f, 2, &fx, NULL), ML_OK);
    assert_int_equal(sine_fit_channel(t, fy, 500, f, 2, &ff, NULL), ML_OK);
    assert_true(cabs(sine_ratio(&ff, 0, &fx, NULL) - K) < 1e-10);
}

static void test_refusals(void **st)
{
    (void)st;
    static double t[NMAX], y[NMAX];
    make(&rich, 10.0, 0, 1e-3, 1000, t, y, NULL, 0);
    sine_fit fit;
    ml_err e = {0};
    assert_int_equal(sine_fit_channel(t, y, 1000, 10.0, 0, &fit, &e), ML_EINVAL);
    assert_int_equal(sine_fit_channel(t, y, 1000, 10.0, 6, &fit, &e), ML_EINVAL);
    assert_int_equal(sine_fit_channel(t, y, 11, 10.0, 5, &fit, &e), ML_EINVAL);
    assert_int_equal(sine_fit_channel(t, y, 1000, 0.0, 1, &fit, &e), ML_EINVAL);
    assert_int_equal(sine_fit_channel(t, y, 1000, NAN, 1, &fit, &e), ML_EINVAL);
    /* Half a cycle. */
    assert_int_equal(sine_fit_channel(t, y, 1000, 0.5, 1, &fit, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "cycles"));
    /* The 5th harmonic of 100 Hz at 1 kHz sampling sits on Nyquist: sin column is zero. */
    assert_int_equal(sine_fit_channel(t, y, 1000, 100.0, 5, &fit, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "singular"));
    /* A NaN sample. */
    y[500] = NAN;
    assert_int_equal(sine_fit_channel(t, y, 1000, 10.0, 1, &fit, &e), ML_EINVAL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_exact_integer_cycles),
        cmocka_unit_test(test_exact_noninteger_cycles),
        cmocka_unit_test(test_exact_large_timestamps),
        cmocka_unit_test(test_exact_jittered_times),
        cmocka_unit_test(test_exact_grid_with_gap),
        cmocka_unit_test(test_thd),
        cmocka_unit_test(test_crb_integer_cycles),
        cmocka_unit_test(test_crb_noninteger_cycles),
        cmocka_unit_test(test_ratio),
        cmocka_unit_test(test_refusals),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
