/*
 * test_gmreq.c - Figure 2-15's requirements against constructed and real sweeps.
 *
 * Guards: the 3x criterion of requirements 3 and 4 (pass, fail, the numbers
 * and bands reported, the margin in standard errors), the displacement
 * classes (not applicable), missing bands (no data, or a reference from
 * elsewhere), the qualitative requirements reported as figures only, the
 * refusals, and the nominal data's small-amplitude sweep (tests/data)
 * against the ratio the closed form predicts on the same frequencies.
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/gmreq.h"
#include "tests/helpers/phasor_testcsv.h"

/* A constructed sweep: |K|(f) given by kf, loss factor 0.2, se 0.5 N/mm. */
static size_t make_sweep(phasor_step *s, double f0, double f1, int n, double amp_mm, double (*kf)(double),
                         mount_test test)
{
    for (int i = 0; i < n; i++) {
        memset(&s[i], 0, sizeof s[i]);
        s[i].test = test;
        s[i].freq_hz = f0 * pow(f1 / f0, i / (double)(n - 1));
        s[i].in_amp = amp_mm;
        s[i].mag = (phasor_q){kf(s[i].freq_hz), 0.5};
        s[i].loss = (phasor_q){0.2, 0.01};
    }
    return (size_t)n;
}

static double k_mild(double f) { return f < 20 ? 180.0 : 240.0; }
static double k_steep(double f) { return f < 20 ? 180.0 : (f > 45 && f < 55 ? 600.0 : 300.0); }

static void test_ratio_pass(void **st)
{
    (void)st;
    phasor_step s[16];
    size_t n = make_sweep(s, 5, 80, 16, 0.05, k_mild, TEST_STIFFNESS);
    gmreq_check c[GMREQ_COUNT];
    assert_int_equal(gmreq_evaluate(s, n, 0, c, NULL), ML_OK);
    for (int k = 2; k <= 3; k++) {
        assert_int_equal(c[k].verdict, GMREQ_PASS);
        assert_true(fabs(c[k].ratio - 240.0 / 180.0) < 1e-12);
        assert_true(fabs(c[k].k_low - 180.0) < 1e-12);
        assert_true(c[k].nlow == 4 && c[k].low_lo == 5.0 && c[k].low_hi < 10.0); /* 5, 6.0, 7.2, 8.7 Hz */
        assert_true(c[k].f_high >= 35.0);
        assert_true(c[k].margin_sd > 100.0);
        assert_true(c[k].partial); /* 35-80 Hz of 35-600 (or -400) Hz */
        assert_non_null(strstr(c[k].note, "limit 3"));
    }
    /* The qualitative ones: figures over their band, no verdict. */
    assert_int_equal(c[0].verdict, GMREQ_NOT_MEASURABLE);
    assert_int_equal(c[1].verdict, GMREQ_NOT_MEASURABLE);
    assert_int_equal(c[4].verdict, GMREQ_NOT_MEASURABLE);
    assert_true(c[1].band_lo >= 20 && c[1].band_hi <= 40 && c[1].mag_min == 240.0);
    /* 0.1 mm p-p is not the rough-road class (> 1 mm). */
    assert_int_equal(c[5].verdict, GMREQ_NOT_APPLICABLE);
    assert_int_equal(c[6].verdict, GMREQ_NOT_APPLICABLE);
    assert_true(fabs(c[0].pp_mm - 0.1) < 1e-12);
}

static void test_ratio_fail(void **st)
{
    (void)st;
    phasor_step s[40];
    size_t n = make_sweep(s, 5, 80, 40, 0.04, k_steep, TEST_STIFFNESS);
    gmreq_check c[GMREQ_COUNT];
    assert_int_equal(gmreq_evaluate(s, n, 0, c, NULL), ML_OK);
    assert_int_equal(c[3].verdict, GMREQ_FAIL);
    assert_true(fabs(c[3].ratio - 600.0 / 180.0) < 1e-12);
    assert_true(c[3].f_high > 45 && c[3].f_high < 55);
    assert_true(c[3].margin_sd < -2.0);
    assert_non_null(strstr(c[3].note, "600"));
}

/* A tuning sweep over 35-60 Hz only (thesis Figure 4-17): no low-frequency
 * steps, so no verdict unless a reference is given. */
static void test_missing_low_band(void **st)
{
    (void)st;
    phasor_step s[8];
    size_t n = make_sweep(s, 35, 60, 8, 0.05, k_mild, TEST_TUNING);
    gmreq_check c[GMREQ_COUNT];
    assert_int_equal(gmreq_evaluate(s, n, 0, c, NULL), ML_OK);
    assert_int_equal(c[3].verdict, GMREQ_NO_DATA);
    assert_non_null(strstr(c[3].note, "low frequency"));
    assert_int_equal(c[4].verdict, GMREQ_NO_DATA); /* 10-20 Hz */
    assert_int_equal(gmreq_evaluate(s, n, 60.0, c, NULL), ML_OK);
    assert_int_equal(c[3].verdict, GMREQ_FAIL); /* 240 > 3 x 60 */
    assert_true(fabs(c[3].ratio - 4.0) < 1e-12);
}

/* 1 mm p-p: the rough-road requirements apply, the small-amplitude ones do not. */
static void test_large_amplitude_class(void **st)
{
    (void)st;
    phasor_step s[16];
    size_t n = make_sweep(s, 5, 80, 16, 0.5, k_mild, TEST_STIFFNESS);
    gmreq_check c[GMREQ_COUNT];
    assert_int_equal(gmreq_evaluate(s, n, 0, c, NULL), ML_OK);
    for (int k = 0; k < 5; k++)
        assert_int_equal(c[k].verdict, GMREQ_NOT_APPLICABLE);
    assert_int_equal(c[5].verdict, GMREQ_NOT_MEASURABLE);
    assert_int_equal(c[6].verdict, GMREQ_NOT_MEASURABLE);
    assert_true(c[6].band_lo >= 6 && c[6].band_hi <= 40);
}

static void test_refusals(void **st)
{
    (void)st;
    phasor_step s[4] = {0};
    gmreq_check c[GMREQ_COUNT];
    ml_err e = {0};
    assert_int_equal(gmreq_evaluate(s, 0, 0, c, &e), ML_EINVAL);
    make_sweep(s, 5, 80, 4, 0.05, k_mild, TEST_STIFFNESS);
    s[2].test = TEST_ACTUATOR;
    assert_int_equal(gmreq_evaluate(s, 4, 0, c, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "actuator"));
    assert_string_equal(gmreq_verdict_name(GMREQ_NOT_APPLICABLE), "not applicable");
}

/* Run 1 of the nominal data (0.05 mm, 0.1 mm p-p): requirements 3 and 4
 * pass, with the ratio the closed form gives on the same steps (3 se). */
static void test_data_nominal(void **st)
{
    (void)st;
    char path[512];
    ml_err e = {0};
    dataset *d = phasor_testcsv_read_gz(phasor_testcsv_data_path("nominal.csv.gz", path, sizeof path), &e);
    if (!d)
        fail_msg("%s", e.msg);
    const ds_run *r = &d->runs[0];
    assert_int_equal(r->test, TEST_STIFFNESS);
    phasor_step s[16];
    assert_int_equal(r->nsteps, 16);
    mount_params p = params_nominal();
    effect_set none = effects_none();
    double lo = 0, hi = 0;
    int nlo = 0;
    for (size_t j = 0; j < r->nsteps; j++) {
        assert_int_equal(phasor_analyse(d, r, &r->steps[j], 3, &s[j], &e), ML_OK);
        phasor_predict(&s[j], &p, &none);
        double m = cabs(s[j].pred[0]);
        if (s[j].freq_hz <= GMREQ_LOW_HZ)
            lo += m, nlo++;
        if (s[j].freq_hz >= 35 && m > hi)
            hi = m;
    }
    gmreq_check c[GMREQ_COUNT];
    assert_int_equal(gmreq_evaluate(s, 16, 0, c, &e), ML_OK);
    const double want = hi / (lo / nlo);
    print_message("nominal run 1: ratio %.4f +- %.2g (model %.4f)\n", c[3].ratio, c[3].ratio_se, want);
    assert_int_equal(c[2].verdict, GMREQ_PASS);
    assert_int_equal(c[3].verdict, GMREQ_PASS);
    assert_true(fabs(c[3].ratio - want) < 3 * c[3].ratio_se);
    ds_free(d);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_ratio_pass),       cmocka_unit_test(test_ratio_fail),
        cmocka_unit_test(test_missing_low_band), cmocka_unit_test(test_large_amplitude_class),
        cmocka_unit_test(test_refusals),         cmocka_unit_test(test_data_nominal),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
