/*
 * test_identify.c - parameter identification against known truths.
 *
 * Guards: the analytic model and Jacobian (against mount.h's closed forms
 * and central differences); recovery of off-nominal parameters from noisy
 * sweeps with 95% intervals that cover the truth about 95% of the time;
 * the refusal to report what the data cannot identify (A_r and C2 from an
 * eq. 2.13 sweep, the plunger mass from eq. 3.19), said in words; recovery
 * from a start far from the truth (restarts); bounds; bad input; and the
 * whole chain sim -> samples -> phasor -> identify on a simulated sweep.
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
#include "core/identify.h"
#include "core/phasor.h"
#include "core/rng.h"
#include "core/sim.h"
#include "tests/helpers/phasor_testcsv.h"

static const mount_test models[] = {TEST_STIFFNESS, TEST_PASSIVE, TEST_ACTUATOR, TEST_PLUNGER};

/* identify_model is mount.h's closed form, to rounding. */
static void test_model_matches_mount(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    effect_set none = effects_none();
    mount_drive dr = {.bias_a = 1.0};
    for (int m = 0; m < 4; m++)
        for (double f = 1.0; f < 400.0; f *= 1.37) {
            double complex a = identify_model(models[m], &p, f, NULL);
            double complex b = mount_response(&p, &none, models[m], I * 2 * M_PI * f, &dr);
            assert_true(cabs(a - b) <= 1e-12 * cabs(b));
        }
}

/* The analytic derivatives against central differences (relative step 1e-6:
 * truncation ~1e-12, rounding ~1e-10 relative to the value). */
static void test_jacobian_vs_differences(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    p.C1 *= 1.3, p.I_i *= 0.8, p.k_s *= 1.2;
    for (int m = 0; m < 4; m++)
        for (double f = 3.0; f < 200.0; f *= 1.9) {
            double complex d[PARAM_COUNT];
            double complex v = identify_model(models[m], &p, f, d);
            for (int i = 0; i < PARAM_COUNT; i++) {
                mount_params a = p, b = p;
                double x = params_get(&p, i), h = 1e-6 * x;
                params_set(&a, i, x + h);
                params_set(&b, i, x - h);
                double complex fd =
                    (identify_model(models[m], &a, f, NULL) - identify_model(models[m], &b, f, NULL)) / (2 * h);
                /* compare x*d (sensitivity in log-parameter) against |v| */
                assert_true(cabs((d[i] - fd) * x) <= 1e-7 * cabs(v) + 1e-5 * cabs(fd * x));
            }
        }
}

/* A sweep of n log-spaced points, 5..80 Hz, of model `test` at truth, with
 * Gaussian noise of se on Re and Im. */
static void sweep(mount_test test, const mount_params *truth, int n, double se, rng *r, identify_point *pts)
{
    for (int i = 0; i < n; i++) {
        double f = 5.0 * pow(16.0, i / (double)(n - 1));
        double complex h = identify_model(test, truth, f, NULL);
        pts[i] = (identify_point){test, f, h + se * (rng_normal(r) + I * rng_normal(r)), se};
    }
}

static mount_params passive_truth(void)
{
    mount_params t = params_nominal();
    t.K_r *= 1.2, t.B_r *= 0.7, t.C1 *= 1.3, t.C2 *= 0.8, t.I_i *= 1.15, t.R_i *= 0.85;
    return t;
}

static int covers(const identify_result *res, const mount_params *truth, int i)
{
    double v = params_get(truth, i);
    return v >= res->ci_lo[i] && v <= res->ci_hi[i];
}

/* Eq. 4.23, 60 steps: all six passive candidates identified, A_r held; over
 * 40 noise draws each 95% interval covers the truth at least 34 times
 * (binomial: expected 38, sd 1.4), and the reduced chi^2 averages 1. */
static void test_passive_recovery_coverage(void **st)
{
    (void)st;
    mount_params truth = passive_truth(), start = params_nominal();
    identify_point pts[60];
    rng r;
    rng_seed(&r, 42);
    int cover[PARAM_COUNT] = {0};
    double chi = 0, gap = 0;
    const int reps = 40;
    for (int k = 0; k < reps; k++) {
        sweep(TEST_STIFFNESS, &truth, 60, 0.1, &r, pts);
        identify_result res;
        ml_err e = {0};
        assert_int_equal(identify_fit(pts, 60, IDENTIFY_PASSIVE, &start, &res, &e), ML_OK);
        assert_int_equal(res.nfit, 6);
        assert_int_equal(res.role[params_find("A_r")], IDENTIFY_FIXED);
        assert_non_null(strstr(res.why[params_find("A_r")], "A_r^2/C1"));
        for (int i = 0; i < PARAM_COUNT; i++)
            if (res.role[i] == IDENTIFY_FITTED)
                cover[i] += covers(&res, &truth, i);
        chi += res.chi2_red;
        gap += res.gap;
        assert_true(res.gap_before > 100.0);
    }
    const char *names[] = {"K_r", "B_r", "C1", "C2", "I_i", "R_i"};
    for (int k = 0; k < 6; k++) {
        int i = params_find(names[k]);
        if (cover[i] < 34)
            fail_msg("%s covered %d/%d", names[k], cover[i], reps);
    }
    assert_true(fabs(chi / reps - 1.0) < 0.1);
    assert_true(fabs(gap / reps - 1.0) < 0.08);
}

/* The five combinations eq. 2.13 identifies (physics.md). */
static void combos(const mount_params *p, double c[5])
{
    c[0] = p->K_r + p->A_r * p->A_r / p->C1;
    c[1] = p->B_r;
    c[2] = p->A_r * p->A_r / (p->C1 * p->C1 * p->I_i);
    c[3] = p->R_i / p->I_i;
    c[4] = (1.0 / p->C1 + 1.0 / p->C2) / p->I_i;
}

/* Eq. 2.13: C2 cannot be told apart once A_r is held: it is fixed, with a
 * reason that names what it trades off against, and the five identifiable
 * combinations come out right all the same. */
static void test_passive_eq213_fixes_c2(void **st)
{
    (void)st;
    mount_params truth = passive_truth(), start = params_nominal();
    identify_point pts[60];
    rng r;
    rng_seed(&r, 7);
    sweep(TEST_PASSIVE, &truth, 60, 0.1, &r, pts);
    identify_result res;
    ml_err e = {0};
    assert_int_equal(identify_fit(pts, 60, IDENTIFY_PASSIVE, &start, &res, &e), ML_OK);
    const int c2 = params_find("C2");
    assert_int_equal(res.role[c2], IDENTIFY_FIXED);
    assert_non_null(strstr(res.why[c2], "not identifiable"));
    assert_true(res.p.C2 == start.C2);
    assert_int_equal(res.nfit, 5);
    assert_true(res.gap < 1.3);
    double a[5], b[5];
    combos(&truth, a);
    combos(&res.p, b);
    for (int k = 0; k < 5; k++)
        if (fabs(b[k] / a[k] - 1.0) > 0.01)
            fail_msg("combination %d: %g against %g", k, b[k], a[k]);
}

/* Eq. 4.24 from two actuator sweeps: G_s, b_s, k_s, m_s all recovered. */
static void test_solenoid_actuator(void **st)
{
    (void)st;
    mount_params truth = params_nominal(), start = params_nominal();
    truth.G_s *= 1.2, truth.b_s *= 1.5, truth.k_s *= 0.8, truth.m_s *= 1.1;
    identify_point pts[64];
    rng r;
    rng_seed(&r, 11);
    sweep(TEST_ACTUATOR, &truth, 32, 0.02, &r, pts);
    sweep(TEST_ACTUATOR, &truth, 32, 0.02, &r, pts + 32);
    identify_result res;
    ml_err e = {0};
    assert_int_equal(identify_fit(pts, 64, IDENTIFY_SOLENOID, &start, &res, &e), ML_OK);
    const char *names[] = {"G_s", "b_s", "k_s", "m_s"};
    for (int k = 0; k < 4; k++) {
        int i = params_find(names[k]);
        assert_int_equal(res.role[i], IDENTIFY_FITTED);
        double z = log(params_get(&res.p, i) / params_get(&truth, i)) / res.sd_log[i];
        if (fabs(z) > 4.0)
            fail_msg("%s off by %.1f sd", names[k], z);
    }
    /* Nothing else moved. */
    assert_true(res.p.C1 == start.C1 && res.p.K_r == start.K_r);
    assert_true(res.gap < 1.3);
}

/* Eq. 3.19 depends on G_s/m, b_s/m, k_s/m only: the bare mass is fixed (the
 * reason names its partners) and the ratios are right. */
static void test_solenoid_plunger_mass_fixed(void **st)
{
    (void)st;
    mount_params truth = params_nominal(), start = params_nominal();
    truth.G_s *= 1.2, truth.b_s *= 1.5, truth.k_s *= 0.8, truth.m_s_bare *= 0.9;
    identify_point pts[40];
    rng r;
    rng_seed(&r, 3);
    sweep(TEST_PLUNGER, &truth, 40, 0.05, &r, pts);
    identify_result res;
    ml_err e = {0};
    assert_int_equal(identify_fit(pts, 40, IDENTIFY_SOLENOID, &start, &res, &e), ML_OK);
    const int im = params_find("m_s_bare");
    assert_int_equal(res.role[im], IDENTIFY_FIXED);
    assert_non_null(strstr(res.why[im], "G_s"));
    const double s = res.p.m_s_bare / truth.m_s_bare;
    assert_true(fabs(res.p.G_s / (truth.G_s * s) - 1.0) < 0.01);
    assert_true(fabs(res.p.k_s / (truth.k_s * s) - 1.0) < 0.01);
    assert_true(fabs(res.p.b_s / (truth.b_s * s) - 1.0) < 0.01);
}

/* Stiffness and actuator sweeps of a mount off in both halves: each
 * half-fit, holding the other half at nominal, is biased and misfits; the
 * joint fit gets all ten back. */
static void test_joint_fit(void **st)
{
    (void)st;
    mount_params truth = passive_truth(), start = params_nominal();
    truth.G_s *= 1.2, truth.b_s *= 1.5, truth.k_s *= 0.8, truth.m_s *= 1.1;
    identify_point pts[80];
    rng r;
    rng_seed(&r, 21);
    sweep(TEST_STIFFNESS, &truth, 40, 0.1, &r, pts);
    sweep(TEST_ACTUATOR, &truth, 40, 0.02, &r, pts + 40);
    identify_result res;
    ml_err e = {0};
    assert_int_equal(identify_fit(pts, 80, IDENTIFY_PASSIVE, &start, &res, &e), ML_OK);
    assert_true(res.gap > 3.0); /* the plunger held wrong shows */
    assert_int_equal(identify_fit(pts, 80, IDENTIFY_ALL, &start, &res, &e), ML_OK);
    assert_int_equal(res.nfit, 10);
    assert_true(res.gap < 1.3);
    for (int i = 0; i < PARAM_COUNT; i++)
        if (res.role[i] == IDENTIFY_FITTED) {
            double z = log(params_get(&res.p, i) / params_get(&truth, i)) / res.sd_log[i];
            if (fabs(z) > 4.0)
                fail_msg("%s off by %.1f sd", params_table[i].name, z);
        }
}

/* A start far from the truth: the resonance is 30% off in frequency. */
static void test_far_start_restarts(void **st)
{
    (void)st;
    mount_params truth = params_nominal(), start = params_nominal();
    truth.K_r *= 1.44, truth.B_r *= 0.49, truth.C1 *= 1.69, truth.C2 *= 0.64, truth.I_i *= 1.32, truth.R_i *= 0.72;
    identify_point pts[60];
    rng r;
    rng_seed(&r, 5);
    sweep(TEST_STIFFNESS, &truth, 60, 0.1, &r, pts);
    identify_result res;
    ml_err e = {0};
    assert_int_equal(identify_fit(pts, 60, IDENTIFY_PASSIVE, &start, &res, &e), ML_OK);
    assert_true(res.gap < 1.3);
    assert_true(fabs(res.p.K_r / truth.K_r - 1.0) < 1e-3);
    assert_true(fabs(res.p.I_i / truth.I_i - 1.0) < 0.05);
}

/* Points of other tests are ignored; none left, too few, or a bad se: refused. */
static void test_refusals(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    identify_point pts[60];
    rng r;
    rng_seed(&r, 1);
    sweep(TEST_ACTUATOR, &p, 60, 0.05, &r, pts);
    identify_result res;
    ml_err e = {0};
    assert_int_equal(identify_fit(pts, 60, IDENTIFY_PASSIVE, &p, &res, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "no stiffness steps"));
    sweep(TEST_STIFFNESS, &p, 3, 0.05, &r, pts);
    assert_int_equal(identify_fit(pts, 3, IDENTIFY_PASSIVE, &p, &res, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "values for 6 parameters"));
    sweep(TEST_STIFFNESS, &p, 60, 0.05, &r, pts);
    pts[17].se = 0;
    assert_int_equal(identify_fit(pts, 60, IDENTIFY_PASSIVE, &p, &res, &e), ML_EINVAL);
    mount_params bad = p;
    bad.C1 = -1;
    pts[17].se = 0.05;
    assert_int_equal(identify_fit(pts, 60, IDENTIFY_PASSIVE, &bad, &res, &e), ML_ERANGE);
}

/* The whole chain: the nonlinear simulation with off-nominal parameters
 * records noisy samples (the data README's noise), the per-step analysis
 * makes phasors, identification gets the parameters back within their
 * intervals (4 sd, one draw) and a gap of about 1. */
static void test_sim_chain(void **st)
{
    (void)st;
    sim_config c = sim_config_default();
    c.p.K_r *= 1.1, c.p.C1 *= 0.85, c.p.I_i *= 1.2, c.p.R_i *= 1.3, c.p.B_r *= 1.4;
    c.drive.test = TEST_STIFFNESS;
    c.drive.bias_a = 1.0;
    c.drive.disp_mm = 0.25;
    dataset *d;
    assert_int_equal(ds_new(&d, NULL), ML_OK);
    ds_run *run = ds_add_run(d, 1, TEST_STIFFNESS);
    rng r;
    rng_seed(&r, 77);
    const int nsteps = 24;
    ml_err e = {0};
    for (int k = 0; k < nsteps; k++) {
        double f = 5.0 * pow(16.0, k / (double)(nsteps - 1));
        c.drive.freq_hz = f;
        sim *s;
        assert_int_equal(sim_new(&s, &c, 1e-3, &e), ML_OK);
        sim_warm_start(s);
        ds_step *stp = ds_add_step(run, k + 1, f, 1.0, 0.0, 0.25);
        int n = (int)fmax(400, 6000.0 / f);
        for (int i = 0; i < n; i++) {
            sim_sample o;
            sim_step(s, &o);
            assert_int_equal(ds_add_sample(d, stp, o.t, o.current_a + 1e-3 * rng_normal(&r),
                                           o.disp_mm + 2e-4 * rng_normal(&r), o.force_n + 0.05 * rng_normal(&r),
                                           NULL),
                             ML_OK);
        }
        sim_free(s);
    }
    phasor_step ps[24];
    for (int k = 0; k < nsteps; k++)
        assert_int_equal(phasor_analyse(d, run, &run->steps[k], 3, &ps[k], &e), ML_OK);
    identify_result res;
    mount_params start = params_nominal();
    assert_int_equal(identify_steps(ps, nsteps, IDENTIFY_PASSIVE, &start, &res, &e), ML_OK);
    print_message("sim chain: gap %.3f -> %.3f, %d fitted\n", res.gap_before, res.gap, res.nfit);
    assert_true(res.gap < 1.5);
    const char *names[] = {"K_r", "B_r", "C1", "I_i", "R_i"};
    for (int k = 0; k < 5; k++) {
        int i = params_find(names[k]);
        assert_int_equal(res.role[i], IDENTIFY_FITTED);
        double z = log(params_get(&res.p, i) / params_get(&c.p, i)) / res.sd_log[i];
        if (fabs(z) > 4.0)
            fail_msg("%s: %g against %g (%.1f sd)", names[k], params_get(&res.p, i), params_get(&c.p, i), z);
    }
    ds_free(d);
}

/* The independent simulator's nominal data (tests/data): identification
 * gets physics.md's values back from the stiffness runs (passive) and the
 * actuator runs (solenoid), each within 3.3 of its standard errors (one
 * draw of ten parameters: a 99.9% band each; the 95% coverage itself is
 * test_passive_recovery_coverage's business). */
static void test_data_nominal(void **st)
{
    (void)st;
    char path[512];
    ml_err e = {0};
    dataset *d = phasor_testcsv_read_gz(phasor_testcsv_data_path("nominal.csv.gz", path, sizeof path), &e);
    if (!d)
        fail_msg("%s", e.msg);
    size_t n = ds_count_steps(d), m = 0;
    phasor_step *ps = calloc(n, sizeof *ps);
    for (size_t i = 0; i < d->nruns; i++)
        for (size_t j = 0; j < d->runs[i].nsteps; j++)
            assert_int_equal(phasor_analyse(d, &d->runs[i], &d->runs[i].steps[j], 5, &ps[m++], &e), ML_OK);
    mount_params nom = params_nominal(), start = nom;
    start.K_r *= 1.15, start.C1 *= 0.8, start.I_i *= 1.2, start.G_s *= 0.8, start.b_s *= 1.5;
    identify_result res;
    /* Jointly: all ten from the start, both tests at once. */
    assert_int_equal(identify_steps(ps, m, IDENTIFY_ALL, &start, &res, &e), ML_OK);
    print_message("all: %d fitted, gap %.3f\n", res.nfit, res.gap);
    assert_int_equal(res.nfit, 10);
    assert_true(res.gap < 1.2);
    for (int i = 0; i < PARAM_COUNT; i++)
        if (res.role[i] == IDENTIFY_FITTED &&
            fabs(log(params_get(&res.p, i) / params_get(&nom, i))) > 3.3 * res.sd_log[i])
            fail_msg("joint: %s = %g (sd_log %g) misses %g", params_table[i].name, params_get(&res.p, i),
                     res.sd_log[i], params_get(&nom, i));
    for (int w = 0; w < 2; w++) {
        mount_params s0 = start;
        if (w == 0) /* the passive fit holds the solenoid at its values, and vice versa */
            s0.G_s = nom.G_s, s0.b_s = nom.b_s;
        else
            s0.K_r = nom.K_r, s0.C1 = nom.C1, s0.I_i = nom.I_i;
        assert_int_equal(identify_steps(ps, m, w ? IDENTIFY_SOLENOID : IDENTIFY_PASSIVE, &s0, &res, &e), ML_OK);
        print_message("%s: %d fitted, gap %.3f\n", w ? "solenoid" : "passive", res.nfit, res.gap);
        assert_true(res.gap < 1.2);
        for (int i = 0; i < PARAM_COUNT; i++)
            if (res.role[i] == IDENTIFY_FITTED &&
                fabs(log(params_get(&res.p, i) / params_get(&nom, i))) > 3.3 * res.sd_log[i])
                fail_msg("%s = %g (sd_log %g) misses %g", params_table[i].name, params_get(&res.p, i),
                         res.sd_log[i], params_get(&nom, i));
        assert_int_equal(res.nfit, w ? 4 : 6);
    }
    free(ps);
    ds_free(d);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_model_matches_mount),
        cmocka_unit_test(test_jacobian_vs_differences),
        cmocka_unit_test(test_passive_recovery_coverage),
        cmocka_unit_test(test_passive_eq213_fixes_c2),
        cmocka_unit_test(test_solenoid_actuator),
        cmocka_unit_test(test_solenoid_plunger_mass_fixed),
        cmocka_unit_test(test_joint_fit),
        cmocka_unit_test(test_far_start_restarts),
        cmocka_unit_test(test_refusals),
        cmocka_unit_test(test_sim_chain),
        cmocka_unit_test(test_data_nominal),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
