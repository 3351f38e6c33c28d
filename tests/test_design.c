/*
 * test_design.c - the controller designers (core/design.c): the designed
 * H(s) achieves what was asked in the model, the fitter recovers a known
 * controller, the interlocks catch an excessive current law.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>
#include <gsl/gsl_poly.h>

#include "core/design.h"
#include "core/mount.h"

#define HZ(f) (I * 2 * M_PI * (f))

/* The fitter recovers eq. 4.33's controller from its own response. */
static void test_fit_recovers_known(void **st)
{
    (void)st;
    ml_err e = {0};
    tf h0, h;
    assert_int_equal(tf_parse(&h0, "(0.3*s^2 + 4*s + 5000)/(0.3*s^2+4*s+5200)", &e), ML_OK);
    double fr[40];
    double complex tg[40];
    for (int k = 0; k < 40; k++) {
        fr[k] = 5 * pow(40.0, k / 39.0);
        tg[k] = tf_eval(&h0, HZ(fr[k]));
    }
    double err;
    assert_int_equal(design_fit(fr, tg, 40, 2, 2, &h, &err, &e), ML_OK);
    assert_true(err < 1e-9);
    for (int i = 0; i <= 2; i++) {
        assert_true(fabs(h.num[i] - h0.num[i]) < 1e-6 * fabs(h0.num[i]));
        assert_true(fabs(h.den[i] - h0.den[i]) < 1e-6 * fabs(h0.den[i]));
    }
    assert_int_equal(design_fit(fr, tg, 4, 2, 2, &h, &err, &e), ML_EINVAL);  /* too few points */
    assert_int_equal(design_fit(fr, tg, 40, 3, 2, &h, &err, &e), ML_EINVAL); /* improper */
}

/* Check the achieved factor on a grid finer than the fit's, independently of
 * the designer's own report. */
static double achieved_stiffness(const mount_params *p, const tf *h, double f1, double f2, double zeta)
{
    double worst = 0;
    for (int k = 0; k <= 300; k++) {
        double f = f1 * pow(f2 / f1, k / 300.0);
        double complex z = mount_tuning(p, HZ(f), tf_eval(h, HZ(f))) / mount_passive(p, HZ(f));
        worst = fmax(worst, cabs(z - zeta) / zeta);
    }
    return worst;
}

static double achieved_tr(const mount_params *p, const tf *h, double f1, double f2, double zeta)
{
    double worst = 0;
    for (int k = 0; k <= 300; k++) {
        double f = f1 * pow(f2 / f1, k / 300.0);
        double complex z =
            mount_transmissibility(p, HZ(f), tf_eval(h, HZ(f))) / mount_transmissibility(p, HZ(f), 0);
        worst = fmax(worst, cabs(z - zeta) / zeta);
    }
    return worst;
}

/* Eq. 4.28: softening to 0.6 over 35-60 Hz (Fig. 4-17's band, 0.05 mm
 * amplitude) and stiffening to 1.4 over 10-30 Hz, each within 5% in the
 * model with a second-over-second H that is stable and within the coil's
 * limits. */
static void test_design_stiffness(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    struct {
        double zeta, f1, f2;
    } cases[] = {{0.6, 35, 60}, {1.4, 10, 30}, {0.8, 20, 45}};
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        ml_err e = {0};
        design_spec s = {cases[i].zeta, cases[i].f1, cases[i].f2, 1.0, 0.05, 0, 0}; /* auto order */
        design_result r;
        assert_int_equal(design_stiffness(&p, &s, &r, &e), ML_OK);
        double got = achieved_stiffness(&p, &r.h, s.f1, s.f2, s.zeta);
        if (!(got < 0.05) || !(r.achieved_err < 0.05))
            fail_msg("zeta_k %g over %g-%g Hz: achieved within %.3g (report %.3g, fit %.3g)", s.zeta, s.f1, s.f2,
                     got, r.achieved_err, r.fit_err);
        assert_true(r.stable);
        assert_true(r.current_ok);
        assert_true(r.peak_osc_a > 0 && r.peak_osc_a < 1.0);
        assert_true(tf_is_proper(&r.h));
        /* no pole parked far outside the band (where nothing constrains it) */
        double z[2 * TF_MAX_DEG], wc = 2 * M_PI * sqrt(s.f1 * s.f2);
        gsl_poly_complex_workspace *w = gsl_poly_complex_workspace_alloc((size_t)r.h.nd + 1);
        assert_int_equal(gsl_poly_complex_solve(r.h.den, (size_t)r.h.nd + 1, w, z), 0);
        gsl_poly_complex_workspace_free(w);
        for (int k = 0; k < r.h.nd; k++) {
            double mag = hypot(z[2 * k], z[2 * k + 1]);
            if (!(z[2 * k] < 0 && mag > wc / 75 && mag < wc * 75))
                fail_msg("zeta_k %g: pole %g%+gj outside [wc/75, 75 wc], wc = %g rad/s", s.zeta, z[2 * k],
                         z[2 * k + 1], wc);
        }
    }
}

/* A fixed order too low for the band is reported honestly, not refused:
 * second order softening to 0.6 over 35-60 Hz misses by more than 5%, and
 * the report says by how much (to the finer grid's resolution). */
static void test_low_order_reported(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ml_err e = {0};
    design_spec s = {0.6, 35, 60, 1.0, 0.05, 2, 2};
    design_result r;
    assert_int_equal(design_stiffness(&p, &s, &r, &e), ML_OK);
    assert_int_equal(r.h.nd, 2);
    double got = achieved_stiffness(&p, &r.h, s.f1, s.f2, s.zeta);
    assert_true(got > 0.05);
    assert_true(fabs(got - r.achieved_err) < 0.1 * got);
    assert_true(r.stable);
}

/* Eq. 4.32: halving the transmissibility over 20-50 Hz at 50 N of engine
 * force, within 5%. */
static void test_design_transmissibility(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ml_err e = {0};
    design_spec s = {0.5, 20, 50, 1.0, 50, 0, 0};
    design_result r;
    assert_int_equal(design_transmissibility(&p, &s, &r, &e), ML_OK);
    double got = achieved_tr(&p, &r.h, s.f1, s.f2, s.zeta);
    if (!(got < 0.05))
        fail_msg("zeta_Tr 0.5: achieved within %.3g (fit %.3g)", got, r.fit_err);
    assert_true(r.stable);
    assert_true(r.current_ok);
}

/* The interlocks: the same law at ten times the amplitude needs more
 * oscillation than the bias; a high bias breaks the coil rating. */
static void test_current_limits(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ml_err e = {0};
    design_spec s = {0.6, 35, 60, 1.0, 0.5, 2, 2};
    design_result r;
    assert_int_equal(design_stiffness(&p, &s, &r, &e), ML_OK);
    assert_false(r.current_ok);
    assert_non_null(strstr(r.why, "not below the"));
    double peak = r.peak_osc_a;
    assert_int_equal(design_check_current(&r.h, 35, 60, 1.0, 0.5, &e), ML_EINTERLOCK);
    assert_int_equal(design_check_current(&r.h, 35, 60, 2.5, 0.5 * 0.5 / peak, &e), ML_EINTERLOCK);
    assert_non_null(strstr(e.msg, "continuous rating"));
    /* bias + oscillation must stay below the gap-closing current as well
     * (the sweep's interlock table, 2.0 A): 1.5 + 0.5 touches it */
    assert_int_equal(design_check_current(&r.h, 35, 60, 1.5, 0.5 * 0.5 / peak, &e), ML_EINTERLOCK);
    assert_non_null(strstr(e.msg, "air gap"));
    assert_int_equal(design_check_current(&r.h, 35, 60, 1.4, 0.5 * 0.5 / peak, &e), ML_OK);
}

/* Bad specifications are refused, naming the field. */
static void test_bad_specs(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    design_result r;
    design_spec bad[] = {{0, 35, 60, 1, 0.05, 2, 2},   {0.6, 60, 35, 1, 0.05, 2, 2}, {0.6, 0, 60, 1, 0.05, 2, 2},
                         {0.6, 35, 60, 0, 0.05, 2, 2}, {0.6, 35, 60, 1, -1, 2, 2},   {0.6, 35, 60, 1, 0.05, 3, 2},
                         {NAN, 35, 60, 1, 0.05, 2, 2}};
    const char *what[] = {"zeta", "band", "band", "bias", "amplitude", "orders", "zeta"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        ml_err e = {0};
        assert_int_equal(design_stiffness(&p, &bad[i], &r, &e), ML_EINVAL);
        assert_non_null(strstr(e.msg, what[i]));
    }
}

/* The sign of eq. 4.35 (docs/model.md): entered as printed, in physics.md's
 * conventions, (s+90)^2/(s(s+240)) STIFFENS the mount over 35-60 Hz (real
 * part of the dynamic stiffness above the zero-current mount's) although the
 * thesis's Figure 4-17 shows it softening; its negative softens. */
static void test_eq_4_35_sign(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ml_err e = {0};
    tf h;
    assert_int_equal(tf_parse(&h, "(s+90)^2/(s*(s+240))", &e), ML_OK);
    for (double f = 35; f <= 60; f += 2.5) {
        double complex s = HZ(f), hv = tf_eval(&h, s), k0 = mount_c_ftxe(&p, s);
        double up = creal(mount_tuning(&p, s, hv)) - creal(k0), down = creal(mount_tuning(&p, s, -hv)) - creal(k0);
        if (!(up > 5 && down < -5))
            fail_msg("at %g Hz: +H changes Re K by %+.2f N/mm, -H by %+.2f", f, up, down);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fit_recovers_known),
        cmocka_unit_test(test_design_stiffness),
        cmocka_unit_test(test_design_transmissibility),
        cmocka_unit_test(test_current_limits),
        cmocka_unit_test(test_low_order_reported),
        cmocka_unit_test(test_bad_specs),
        cmocka_unit_test(test_eq_4_35_sign),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
