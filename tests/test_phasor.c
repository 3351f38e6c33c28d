/*
 * test_phasor.c - per-step transfer functions, derived quantities, residuals, gap.
 *
 * Guards: the channel choice per test; exact K*, K', K'', |K|, phase, loss
 * factor and damping on noiseless steps; the propagated standard errors
 * against Monte Carlo scatter with noise on both channels; the normalised
 * residual scoring 1 on pure noise; and, on the independent simulator's
 * data (tests/data), the nominal model's gap over fundamentals of about
 * 1.09 and the two hidden effects' gaps of about 234 and 235 (data README).
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/dataset.h"
#include "core/phasor.h"
#include "core/rng.h"
#include "core/sim.h"
#include "tests/helpers/phasor_testcsv.h"

#define N 800

/* One synthetic step: input amplitude xa with phase 0.3, output = K*input
 * plus harmonics hk (per unit input amplitude) and noise. */
static void synth(double f, double xa, double complex K, const double complex *hk, double sx, double sy, rng *r,
                  double *t, double *x, double *y)
{
    const double w = 2 * M_PI * f;
    for (int i = 0; i < N; i++) {
        t[i] = 0.37 + i * 1e-3;
        double complex X = xa * cexp(0.3 * I);
        x[i] = 0.01 + xa * sin(w * t[i] + 0.3) + (r ? sx * rng_normal(r) : 0);
        double complex F = K * X;
        double v = 2.0 + cabs(F) * sin(w * t[i] + carg(F));
        for (int k = 1; k < SINE_MAX_HARM; k++) {
            double complex Hk = hk[k] * X; /* harmonic k+1 over the input fundamental */
            v += cabs(Hk) * sin((k + 1) * w * t[i] + carg(Hk));
        }
        y[i] = v + (r ? sy * rng_normal(r) : 0);
    }
}

static const double complex Kt = 230.0 + 60.0 * I;
static const double complex hk[SINE_MAX_HARM] = {0, 4.0 - 2.0 * I, 1.5 * I, 0, 0.8};

/* Noiseless stiffness step: everything of eqs. 2.14-2.18 exactly. */
static void test_derived_exact(void **st)
{
    (void)st;
    static double t[N], x[N], y[N];
    const double f = 23.0;
    synth(f, 0.05, Kt, hk, 0, 0, NULL, t, x, y);
    phasor_step ps;
    ml_err e = {0};
    assert_int_equal(phasor_analyse_arrays(TEST_STIFFNESS, f, 1.0, t, x, y, NULL, N, 5, &ps, &e), ML_OK);
    const double tol = 1e-9;
    assert_true(cabs(ps.h[0].v - Kt) < tol * cabs(Kt));
    for (int k = 1; k < 5; k++)
        assert_true(cabs(ps.h[k].v - hk[k]) < tol * cabs(Kt));
    assert_true(fabs(ps.in_amp - 0.05) < 1e-12);
    assert_true(fabs(ps.k_re.v - 230.0) < tol * 300);
    assert_true(fabs(ps.k_im.v - 60.0) < tol * 300);
    assert_true(fabs(ps.mag.v - cabs(Kt)) < tol * 300);
    assert_true(fabs(ps.phase_deg.v - atan2(60, 230) * 180 / M_PI) < 1e-7);
    assert_true(fabs(ps.loss.v - 60.0 / 230.0) < 1e-9);
    assert_true(fabs(ps.damping.v - 60.0 / (2 * M_PI * f)) < 1e-9);
    /* THD of the force: harmonics' amplitudes over the fundamental's. */
    double thd = sqrt(pow(cabs(hk[1]), 2) + pow(cabs(hk[2]), 2) + pow(cabs(hk[4]), 2)) / cabs(Kt);
    assert_true(fabs(ps.thd - thd) < 1e-9);
}

/* Standard errors from both channels against the scatter of 1500 noisy
 * repetitions (variance sampling error ~4%: the windows are 1.15x). */
static void test_se_monte_carlo(void **st)
{
    (void)st;
    static double t[N], x[N], y[N];
    const double f = 17.3, sx = 2e-4, sy = 0.05, xa = 0.05;
    rng r;
    rng_seed(&r, 2024);
    const int trials = 1500;
    double s_h = 0, s_se = 0, s_n2 = 0, m_mag = 0, m_mag2 = 0, s_mag = 0, m_ph = 0, m_ph2 = 0, s_ph = 0, m_l = 0,
           m_l2 = 0, s_l = 0, s_h2 = 0, s_se2 = 0;
    for (int i = 0; i < trials; i++) {
        synth(f, xa, Kt, hk, sx, sy, &r, t, x, y);
        phasor_step ps;
        assert_int_equal(phasor_analyse_arrays(TEST_STIFFNESS, f, 1.0, t, x, y, NULL, N, 5, &ps, NULL), ML_OK);
        s_h += pow(cabs(ps.h[0].v - Kt), 2);
        s_se += ps.h[0].se * ps.h[0].se;
        s_h2 += pow(cabs(ps.h[1].v - hk[1]), 2);
        s_se2 += ps.h[1].se * ps.h[1].se;
        s_n2 += phasor_nres2(ps.h[0].v, ps.h[0].se, Kt);
        m_mag += ps.mag.v, m_mag2 += ps.mag.v * ps.mag.v, s_mag += ps.mag.se * ps.mag.se;
        m_ph += ps.phase_deg.v, m_ph2 += ps.phase_deg.v * ps.phase_deg.v;
        s_ph += ps.phase_deg.se * ps.phase_deg.se;
        m_l += ps.loss.v, m_l2 += ps.loss.v * ps.loss.v, s_l += ps.loss.se * ps.loss.se;
    }
    const double n = trials;
#define WITHIN(a, b, fac) ((a) / (b) < (fac) && (a) / (b) > 1.0 / (fac))
    assert_true(WITHIN(s_h / n, 2 * s_se / n, 1.15));
    assert_true(WITHIN(s_h2 / n, 2 * s_se2 / n, 1.15));
    assert_true(fabs(s_n2 / n - 1.0) < 0.1);
    assert_true(WITHIN(m_mag2 / n - pow(m_mag / n, 2), s_mag / n, 1.15));
    assert_true(WITHIN(m_ph2 / n - pow(m_ph / n, 2), s_ph / n, 1.15));
    assert_true(WITHIN(m_l2 / n - pow(m_l / n, 2), s_l / n, 1.15));
    /* The displacement noise matters here: the force alone would under-report. */
    const double se_force_only2 = 2 * sy * sy / N / (xa * xa);
    assert_true(s_se / n > 1.3 * se_force_only2 / 2);
}

/* Normalised residual and gap: 1 per pure-noise term; harmonic admission. */
static void test_gap_pure_noise(void **st)
{
    (void)st;
    static double t[N], x[N], y[N];
    static phasor_step steps[200];
    rng r;
    rng_seed(&r, 5);
    for (int i = 0; i < 200; i++) {
        double f = 5.0 + i * 0.3;
        synth(f, 0.05, Kt, hk, 2e-4, 0.05, &r, t, x, y);
        assert_int_equal(phasor_analyse_arrays(TEST_STIFFNESS, f, 1.0, t, x, y, NULL, N, 5, &steps[i], NULL),
                         ML_OK);
        steps[i].has_pred = 1;
        memcpy(steps[i].pred, hk, sizeof hk);
        steps[i].pred[0] = Kt;
    }
    size_t m;
    double g = phasor_gap(steps, 200, 1, &m);
    assert_int_equal(m, 200);
    assert_true(fabs(g - 1.0) < 0.15); /* chi2(400)/400: sd of g ~0.035 */
    /* Harmonics 2, 3 and 5 are resolved (>= 4 se), the 4th (zero) is not. */
    g = phasor_gap(steps, 200, 5, &m);
    assert_int_equal(m, 800);
    assert_true(fabs(g - 1.0) < 0.15);
    /* A 1% model error is ~10 noise units at this SNR: the gap sees it. */
    for (int i = 0; i < 200; i++)
        steps[i].pred[0] *= 1.01;
    assert_true(phasor_gap(steps, 200, 1, NULL) > 5.0);
    assert_true(isnan(phasor_gap(steps, 0, 1, NULL)));
    assert_true(isinf(phasor_nres2(1.0, 0.0, 0.0)));
    assert_true(phasor_nres2(1.0, 0.0, 1.0) == 0.0);
}

/* Channel choice per test, from a dataset; refusals. */
static void test_dataset_channels(void **st)
{
    (void)st;
    dataset *d;
    assert_int_equal(ds_new(&d, NULL), ML_OK);
    d->nextra = 1;
    strcpy(d->extra_name[0], "accel_ms2");
    ds_run *ra = ds_add_run(d, 1, TEST_ACTUATOR);
    ds_step *sa = ds_add_step(ra, 1, 20.0, 1.0, 0.4, 0.0);
    ds_run *rp = ds_add_run(d, 2, TEST_PLUNGER);
    ra = &d->runs[0];
    sa = &ra->steps[0];
    ds_step *sp = ds_add_step(rp, 1, 20.0, 1.0, 0.4, 0.0);
    const double w = 2 * M_PI * 20.0;
    for (int i = 0; i < 500; i++) {
        double tt = i * 1e-3, cur = 1.0 + 0.4 * sin(w * tt);
        double acc = 3.0 * 0.4 * sin(w * tt + 1.0);
        assert_int_equal(ds_add_sample(d, sa, tt, cur, 1e-9 * sin(7 * tt), 8.0 * 0.4 * sin(w * tt - 0.5), &acc),
                         ML_OK);
        assert_int_equal(ds_add_sample(d, sp, tt, cur, 0, 0, &acc), ML_OK);
    }
    phasor_step ps;
    ml_err e = {0};
    assert_int_equal(phasor_analyse(d, ra, sa, 3, &ps, &e), ML_OK);
    assert_true(cabs(ps.h[0].v - 8.0 * cexp(-0.5 * I)) < 1e-9); /* F/I, N/A */
    assert_true(fabs(ps.in_amp - 0.4) < 1e-12);
    assert_int_equal(phasor_analyse(d, rp, sp, 3, &ps, &e), ML_OK);
    assert_true(cabs(ps.h[0].v - 3.0 * cexp(1.0 * I)) < 1e-9); /* accel/I */
    /* Without the accel channel a plunger step is refused, naming the channel. */
    strcpy(d->extra_name[0], "other");
    assert_int_equal(phasor_analyse(d, rp, sp, 3, &ps, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "accel_ms2"));
    /* A stiffness step whose displacement is zero (shaker blocked) is refused. */
    ra->test = TEST_STIFFNESS;
    assert_int_equal(phasor_analyse(d, ra, sa, 3, &ps, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "noise"));
    ds_free(d);
}

/* Tuning: the measured current law is kept and used in the prediction. */
static void test_tuning_ctrl(void **st)
{
    (void)st;
    static double t[N], x[N], y[N], c[N];
    const double f = 40.0, w = 2 * M_PI * f;
    const double complex h = 0.8 * cexp(-0.6 * I); /* A/mm */
    mount_params p = params_nominal();
    effect_set none = effects_none();
    mount_drive dr = {.bias_a = 1.0, .amp = 0.05, .h = h};
    const double complex K = mount_response(&p, &none, TEST_TUNING, I * w, &dr);
    for (int i = 0; i < N; i++) {
        t[i] = i * 1e-3;
        x[i] = 0.05 * sin(w * t[i]);
        c[i] = 1.0 + 0.05 * cabs(h) * sin(w * t[i] + carg(h));
        y[i] = 0.05 * cabs(K) * sin(w * t[i] + carg(K));
    }
    phasor_step ps;
    assert_int_equal(phasor_analyse_arrays(TEST_TUNING, f, 1.0, t, x, y, c, N, 1, &ps, NULL), ML_OK);
    assert_true(cabs(ps.ctrl.v - h) < 1e-10);
    phasor_predict(&ps, &p, &none);
    assert_true(cabs(ps.pred[0] - K) < 1e-9 * cabs(K));
    assert_true(cabs(ps.h[0].v - ps.pred[0]) < 1e-9 * cabs(K));
}

/* The harmonic convention against physics: square_law makes
 * F_mag = -kappa (i^2 - i_b^2), whose second harmonic +j kappa I^2/2 (cos 2wt)
 * reaches the load cell through the same linear path as the fundamental,
 * F_T/F_mag = -C_ftis/G_s with G_s = 2 kappa i_b.  So h[1] (the force's 2nd
 * harmonic per ampere of the current's fundamental) must be
 * -j C_ftis(2jw) I / (4 i_b), and h[0] = C_ftis(jw): checked on the nonlinear
 * time simulation (sim.h), an independent path to the same equations. */
static void test_square_law_second_harmonic(void **st)
{
    (void)st;
    const double f = 20.0, ib = 1.0, amp = 0.4, kappa = 3.2;
    sim_config c = sim_config_default();
    effects_enable(&c.eff, EFF_SQUARE_LAW);
    c.eff.v[EFF_SQUARE_LAW][0] = kappa;
    c.drive.test = TEST_ACTUATOR;
    c.drive.bias_a = ib, c.drive.osc_a = amp, c.drive.freq_hz = f;
    ml_err e = {0};
    sim *s;
    assert_int_equal(sim_new(&s, &c, 1e-4, &e), ML_OK);
    sim_warm_start(s);
    enum { SKIP = 3000, M = 5000 };
    static double t[M], i_a[M], fo[M];
    for (int k = 0; k < SKIP + M; k++) {
        sim_sample o;
        sim_step(s, &o);
        if (k >= SKIP)
            t[k - SKIP] = o.t, i_a[k - SKIP] = o.current_a, fo[k - SKIP] = o.force_n;
    }
    sim_free(s);
    phasor_step ps;
    assert_int_equal(phasor_analyse_arrays(TEST_ACTUATOR, f, ib, t, i_a, fo, NULL, M, 3, &ps, &e), ML_OK);
    mount_params p = params_nominal();
    p.G_s = 2 * kappa * ib;
    const double w = 2 * M_PI * f;
    const double complex h1 = mount_c_ftis(&p, I * w);
    const double complex h2 = -I * mount_c_ftis(&p, 2 * I * w) * amp / (4 * ib);
    print_message("square_law: h1 %.5g%+.5gi (want %.5g%+.5gi), h2 %.5g%+.5gi (want %.5g%+.5gi)\n",
                  creal(ps.h[0].v), cimag(ps.h[0].v), creal(h1), cimag(h1), creal(ps.h[1].v), cimag(ps.h[1].v),
                  creal(h2), cimag(h2));
    assert_true(cabs(ps.h[0].v - h1) < 1e-4 * cabs(h1));
    assert_true(cabs(ps.h[1].v - h2) < 1e-4 * cabs(h2));
    assert_true(fabs(ps.thd - cabs(h2) / cabs(h1)) < 1e-3 * ps.thd);
}

/* The nominal model against the independent simulator's data, over
 * fundamentals: gap with the honest both-channel se and with the output's
 * se alone (the reading that reproduces the data README's figures). */
static void data_gap(const char *file, double *g_both, double *g_out, size_t *nsteps)
{
    char path[512];
    phasor_testcsv_data_path(file, path, sizeof path);
    ml_err e = {0};
    dataset *d = phasor_testcsv_read_gz(path, &e);
    if (!d)
        fail_msg("%s: %s", path, e.msg);
    size_t n = ds_count_steps(d), m = 0;
    phasor_step *ps = calloc(n, sizeof *ps);
    mount_params p = params_nominal();
    effect_set none = effects_none();
    double s_out = 0;
    for (size_t i = 0; i < d->nruns; i++)
        for (size_t j = 0; j < d->runs[i].nsteps; j++) {
            if (phasor_analyse(d, &d->runs[i], &d->runs[i].steps[j], 5, &ps[m], &e) != ML_OK)
                fail_msg("%s", e.msg);
            phasor_predict(&ps[m], &p, &none);
            s_out += phasor_nres2(ps[m].h[0].v, ps[m].h[0].se_out, ps[m].pred[0]);
            m++;
        }
    *g_both = phasor_gap(ps, m, 1, NULL);
    *g_out = sqrt(s_out / (double)m);
    *nsteps = m;
    free(ps);
    ds_free(d);
}

/* README: 1.09.  The data are the nominal model plus noise, so the honest
 * gap is 1 within its sampling spread (288 squared terms: sd ~0.04); the
 * README's 1.09 is reproduced when only the force's noise is counted. */
static void test_data_nominal_gap(void **st)
{
    (void)st;
    size_t n;
    double gb, go;
    data_gap("nominal.csv.gz", &gb, &go, &n);
    assert_int_equal(n, 144);
    print_message("nominal: gap %.4f (both channels), %.4f (output only) over %zu steps\n", gb, go, n);
    assert_true(gb > 0.88 && gb < 1.12);
    assert_true(fabs(go - 1.09) < 0.03);
}

/* README: 234 (eddy_lag) and 235 (turbulent_track), output-only reading. */
static void test_data_effect_gaps(void **st)
{
    (void)st;
    size_t n;
    double gb, go;
    data_gap("eddy_lag.csv.gz", &gb, &go, &n);
    print_message("eddy_lag: gap %.2f (both), %.2f (output only)\n", gb, go);
    assert_true(fabs(go / 234.0 - 1.0) < 0.03);
    assert_true(gb < go && gb > 0.9 * go);
    data_gap("turbulent_track.csv.gz", &gb, &go, &n);
    print_message("turbulent_track: gap %.2f (both), %.2f (output only)\n", gb, go);
    assert_true(fabs(go / 235.0 - 1.0) < 0.03);
    /* It shows in stiffness, where the displacement's noise weighs most. */
    assert_true(gb < go && gb > 100.0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_derived_exact),    cmocka_unit_test(test_se_monte_carlo),
        cmocka_unit_test(test_gap_pure_noise),   cmocka_unit_test(test_dataset_channels),
        cmocka_unit_test(test_tuning_ctrl),      cmocka_unit_test(test_square_law_second_harmonic),
        cmocka_unit_test(test_data_nominal_gap), cmocka_unit_test(test_data_effect_gaps),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
