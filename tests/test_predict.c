/*
 * test_predict.c - per-step predictions against closed forms, analytic
 * harmonics and the independent time simulation of sim.c.
 *
 * Scenarios guarded:
 *  - a linear effect set is exactly mount_response(), harmonics zero;
 *  - the harmonic balance's linear part equals mount_response() for every
 *    linear effect (a vanishing R_q, all other effects on): the per-harmonic
 *    linear map of predict.c and mount.c's closed forms agree to 1e-9;
 *  - square_law's 2nd harmonic equals its analytic value
 *    kappa*I^2/2 * j * (F_T per unit magnetic force at 2w), to 1e-9;
 *  - core_saturation's fundamental equals the describing function of mount.c;
 *  - turbulent_track's balance agrees with sim.c's integration (10 kHz, warm
 *    start, 1 s settled, exact DFT over whole cycles) to 1e-6 of the
 *    fundamental, fundamental and 3rd harmonic, in both rig tests;
 *  - bottom_out's time integration agrees with sim.c to 2e-4 of the
 *    fundamental at heavy contact;
 *  - refusals: non-positive frequency; a nonlinear effect with zero amplitude.
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

#include "core/mount.h"
#include "core/predict.h"
#include "core/sim.h"

static effect_set eff_of(const char *spec)
{
    effect_set s = effects_none();
    ml_err e = {0};
    if (spec && effects_parse(&s, spec, &e) != ML_OK)
        fail_msg("%s", e.msg);
    return s;
}

static void predict(const effect_set *eff, mount_test t, double f, double bias, double amp, double complex h[5])
{
    mount_params p = params_nominal();
    predict_point pt = {t, f, bias, amp, 0};
    ml_err e = {0};
    if (predict_point_response(&p, eff, &pt, NULL, h, &e) != ML_OK)
        fail_msg("predict at %g Hz: %s", f, e.msg);
}

static void test_linear_is_mount_response(void **state)
{
    (void)state;
    effect_set eff = eff_of("eddy_lag:tau_e=0.002");
    effects_parse(&eff, "rubber_viscoelastic:k_m=40,tau_m=0.01", NULL);
    effects_parse(&eff, "fixture_compliance:k_f=3000", NULL);
    effects_parse(&eff, "sensor_delay:tau_d=0.0004", NULL);
    effects_parse(&eff, "magnetic_stiffness:k_mag=1.2", NULL);
    mount_params p = params_nominal();
    for (int t = 0; t < 2; t++)
        for (double f = 5; f <= 80; f *= 1.7) {
            double complex h[5];
            mount_test test = t ? TEST_ACTUATOR : TEST_STIFFNESS;
            predict(&eff, test, f, 1.3, 0.3, h);
            mount_drive d = {1.3, 0.3, 0};
            double complex r = mount_response(&p, &eff, test, I * 2 * M_PI * f, &d);
            assert_true(h[0] == r);
            for (int k = 1; k < 5; k++)
                assert_true(h[k] == 0);
        }
}

/* Every linear effect on, plus a turbulent track too weak to matter: the
 * balance machinery (per-harmonic linear map, fixture feedback, delay) must
 * reproduce the closed form. */
static void test_balance_linear_part(void **state)
{
    (void)state;
    effect_set lin = eff_of("eddy_lag:tau_e=0.002");
    effects_parse(&lin, "rubber_viscoelastic:k_m=40,tau_m=0.01", NULL);
    effects_parse(&lin, "fixture_compliance:k_f=3000", NULL);
    effects_parse(&lin, "sensor_delay:tau_d=0.0004", NULL);
    effects_parse(&lin, "magnetic_stiffness:k_mag=1.2", NULL);
    effect_set nl = lin;
    effects_parse(&nl, "turbulent_track:R_q=1e-15", NULL);
    nl.v[EFF_TURBULENT_TRACK][0] = 1e-30; /* below the table's range on purpose: the limit */
    mount_params p = params_nominal();
    for (int t = 0; t < 2; t++)
        for (double f = 5; f <= 80; f *= 1.7) {
            mount_test test = t ? TEST_ACTUATOR : TEST_STIFFNESS;
            double complex h[5];
            predict(&nl, test, f, 1.3, 0.3, h);
            mount_drive d = {1.3, 0.3, 0};
            double complex r = mount_response(&p, &lin, test, I * 2 * M_PI * f, &d);
            assert_true(cabs(h[0] - r) <= 1e-9 * cabs(r));
            for (int k = 1; k < 5; k++)
                assert_true(cabs(h[k]) <= 1e-9 * cabs(r));
        }
}

static void test_square_law_second_harmonic(void **state)
{
    (void)state;
    double kappa = 4.0, bias = 0.7, amp = 0.4;
    char spec[64];
    snprintf(spec, sizeof spec, "square_law:kappa=%g", kappa);
    effect_set eff = eff_of(spec);
    mount_params p = params_nominal();
    for (double f = 5; f <= 80; f *= 2) {
        double complex h[5];
        predict(&eff, TEST_ACTUATOR, f, bias, amp, h);
        /* fundamental: gain 2*kappa*bias in place of G_s */
        mount_params pk = p;
        pk.G_s = 2 * kappa * bias;
        double complex f1 = mount_c_ftis(&pk, I * 2 * M_PI * f);
        assert_true(cabs(h[0] - f1) <= 1e-9 * cabs(f1));
        /* -kappa*d^2 with d = I sin th has 2nd harmonic +kappa*I^2/2*cos 2th,
         * phasor j*kappa*I^2/2; F_T per unit magnetic force is -ftis/G_s */
        double complex fm2 = I * kappa * amp * amp / 2;
        double complex f2 = -mount_c_ftis(&p, I * 4 * M_PI * f) / p.G_s * fm2 / amp;
        assert_true(cabs(h[1] - f2) <= 1e-9 * cabs(f2));
        assert_true(cabs(h[2]) <= 1e-9 * cabs(h[0]));
    }
}

static void test_saturation_fundamental(void **state)
{
    (void)state;
    effect_set eff = eff_of("core_saturation:i_sat=0.3");
    mount_params p = params_nominal();
    for (double f = 5; f <= 80; f *= 2) {
        double complex h[5];
        predict(&eff, TEST_ACTUATOR, f, 1.0, 0.4, h);
        mount_drive d = {1.0, 0.4, 0};
        double complex r = mount_response(&p, &eff, TEST_ACTUATOR, I * 2 * M_PI * f, &d);
        assert_true(cabs(h[0] - r) <= 1e-9 * cabs(r));
        assert_true(cabs(h[2]) > 1e-3 * cabs(h[0]));   /* odd nonlinearity: a 3rd harmonic */
        assert_true(cabs(h[1]) <= 1e-12 * cabs(h[0])); /* ... and no even ones */
    }
}

/* sim.c's steady state by exact DFT over whole cycles at 10 kHz * f-multiple
 * grid: harmonics 1..5 of the force per input amplitude, input phase 0. */
static void sim_harmonics(const effect_set *eff, mount_test t, double f, double amp, double complex h[5])
{
    sim_config c = sim_config_default();
    c.eff = *eff;
    c.drive.test = t;
    c.drive.bias_a = 1.0;
    c.drive.freq_hz = f;
    if (t == TEST_STIFFNESS)
        c.drive.disp_mm = amp;
    else
        c.drive.osc_a = amp;
    int per = 1000; /* samples per cycle */
    ml_err e = {0};
    sim *s;
    if (sim_new(&s, &c, 1.0 / (f * per), &e) != ML_OK)
        fail_msg("sim_new: %s", e.msg);
    sim_warm_start(s);
    sim_sample o;
    int settle = (int)ceil(1.0 * f);
    for (long k = 0; k < (long)settle * per; k++)
        sim_step(s, &o);
    double complex acc[5] = {0}, in = 0;
    int cycles = 2;
    for (int k = 0; k < cycles * per; k++) {
        sim_step(s, &o);
        double ph = sim_phase(s);
        double x = t == TEST_STIFFNESS ? o.disp_mm : o.current_a - 1.0;
        in += x * I * cexp(-I * ph);
        for (int m = 0; m < 5; m++)
            acc[m] += o.force_n * I * cexp(-I * (m + 1) * ph);
    }
    sim_free(s);
    in *= 2.0 / (cycles * per);
    double complex u = in / cabs(in);
    for (int m = 0; m < 5; m++)
        h[m] = acc[m] * 2.0 / (cycles * per) * cpow(conj(u), m + 1) / cabs(in);
}

static void test_turbulent_balance_vs_sim(void **state)
{
    (void)state;
    effect_set eff = eff_of("turbulent_track:R_q=1e-12");
    const struct {
        mount_test t;
        double f, amp;
    } pts[] = {{TEST_STIFFNESS, 20, 0.5}, {TEST_STIFFNESS, 8, 0.25}, {TEST_ACTUATOR, 40, 0.4}};
    for (size_t i = 0; i < sizeof pts / sizeof pts[0]; i++) {
        double complex hb[5], hs[5];
        predict(&eff, pts[i].t, pts[i].f, 1.0, pts[i].amp, hb);
        sim_harmonics(&eff, pts[i].t, pts[i].f, pts[i].amp, hs);
        double scale = cabs(hs[0]);
        print_message("turbulent %s %g Hz: |h1 diff| %.2e |h3 diff| %.2e of |h1| (h3 = %.2e)\n",
                      mount_test_name(pts[i].t), pts[i].f, cabs(hb[0] - hs[0]) / scale,
                      cabs(hb[2] - hs[2]) / scale, cabs(hs[2]) / scale);
        assert_true(cabs(hb[0] - hs[0]) <= 1e-6 * scale);
        assert_true(cabs(hb[2] - hs[2]) <= 1e-6 * scale);
        assert_true(cabs(hs[2]) > 1e-4 * scale); /* the comparison is not trivially of zeros */
    }
}

static void test_bottom_out_vs_sim(void **state)
{
    (void)state;
    effect_set eff = eff_of("bottom_out:x_gap=0.2");
    double complex hp[5], hs[5];
    predict(&eff, TEST_STIFFNESS, 10, 1.0, 0.5, hp);
    sim_harmonics(&eff, TEST_STIFFNESS, 10, 0.5, hs);
    double scale = cabs(hs[0]);
    print_message("bottom_out stiffness 10 Hz: |h1 diff| %.2e |h2 diff| %.2e of |h1| (h2 = %.2e)\n",
                  cabs(hp[0] - hs[0]) / scale, cabs(hp[1] - hs[1]) / scale, cabs(hs[1]) / scale);
    assert_true(cabs(hs[1]) > 1e-3 * scale);
    for (int k = 0; k < 5; k++)
        assert_true(cabs(hp[k] - hs[k]) <= 2e-4 * scale);
    /* far from the stop the effect is exactly absent */
    effect_set far = eff_of("bottom_out:x_gap=4");
    effect_set none = effects_none();
    double complex hf[5], hn[5];
    predict(&far, TEST_ACTUATOR, 30, 1.0, 0.4, hf);
    predict(&none, TEST_ACTUATOR, 30, 1.0, 0.4, hn);
    assert_true(cabs(hf[0] - hn[0]) <= 1e-12 * cabs(hn[0]));
}

/* coulomb_friction: the square wave from the velocity's crossings against
 * sim.c's integration of the tanh; both rig tests, friction a few per cent
 * of the drive (the 3rd harmonic resolved), to 1e-3 of the fundamental.
 * Heavier friction makes the plunger dwell at its turnarounds (stick-slip),
 * which a sign of the velocity cannot describe: docs/diagnose.md. */
static void test_coulomb_vs_sim(void **state)
{
    (void)state;
    const struct {
        const char *spec;
        mount_test t;
        double f, amp;
    } pts[] = {{"coulomb_friction:F_c=0.02", TEST_ACTUATOR, 10, 0.2},
               {"coulomb_friction:F_c=0.04", TEST_ACTUATOR, 40, 0.4},
               {"coulomb_friction:F_c=0.03", TEST_STIFFNESS, 15, 0.05},
               {"coulomb_friction:F_c=0.04", TEST_STIFFNESS, 60, 0.25}};
    for (size_t i = 0; i < sizeof pts / sizeof pts[0]; i++) {
        effect_set eff = eff_of(pts[i].spec);
        double complex hp[5], hs[5], hn[5];
        effect_set none = effects_none();
        predict(&eff, pts[i].t, pts[i].f, 1.0, pts[i].amp, hp);
        predict(&none, pts[i].t, pts[i].f, 1.0, pts[i].amp, hn);
        sim_harmonics(&eff, pts[i].t, pts[i].f, pts[i].amp, hs);
        double scale = cabs(hs[0]);
        print_message("%s %s %g Hz: effect %.2e, |h1 diff| %.2e |h3 diff| %.2e of |h1| (h3 = %.2e)\n", pts[i].spec,
                      mount_test_name(pts[i].t), pts[i].f, cabs(hs[0] - hn[0]) / scale,
                      cabs(hp[0] - hs[0]) / scale, cabs(hp[2] - hs[2]) / scale, cabs(hs[2]) / scale);
        assert_true(cabs(hs[0] - hn[0]) > 2e-3 * scale); /* friction matters here */
        assert_true(cabs(hs[2]) > 1e-4 * scale);
        for (int k = 0; k < 5; k++)
            assert_true(cabs(hp[k] - hs[k]) <= 1e-3 * scale);
    }
}

/* stiffness_drift: the step's K_r is K_r*(1 + rate*t_s); interference is no
 * response at all. */
static void test_clocked_effects(void **state)
{
    (void)state;
    mount_params p = params_nominal(), pk = p;
    effect_set eff = eff_of("stiffness_drift:rate=0.002");
    effects_parse(&eff, "interference:amp=0.5,f_i=50,phase=1", NULL);
    pk.K_r *= 1 + 0.002 * 30;
    predict_point pt = {TEST_STIFFNESS, 12, 1, 0.25, 0, 30};
    double complex h[5];
    ml_err e = {0};
    assert_int_equal(predict_point_response(&p, &eff, &pt, NULL, h, &e), ML_OK);
    effect_set none = effects_none();
    mount_drive d = {1, 0.25, 0, 0};
    double complex r = mount_response(&pk, &none, TEST_STIFFNESS, I * 2 * M_PI * 12, &d);
    assert_true(cabs(h[0] - r) <= 1e-12 * cabs(r));
    d.t_s = 30;
    assert_true(cabs(mount_response(&p, &eff, TEST_STIFFNESS, I * 2 * M_PI * 12, &d) - r) <= 1e-12 * cabs(r));
}

static void test_refusals(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    effect_set eff = eff_of("turbulent_track:R_q=1e-12");
    double complex h[5], out;
    ml_err e = {0};
    predict_point pt = {TEST_STIFFNESS, 0, 1, 0.5, 0};
    assert_int_equal(predict_point_response(&p, &eff, &pt, NULL, h, &e), ML_EINVAL);
    mount_drive d = {1, 0, 0};
    assert_int_equal(predict_response(&p, &eff, TEST_STIFFNESS, 20, &d, &out, &e), ML_EINVAL);
    /* closed form at zero amplitude is the small-signal limit */
    effect_set lin = eff_of("eddy_lag:tau_e=0.001");
    assert_int_equal(predict_response(&p, &lin, TEST_ACTUATOR, 20, &d, &out, &e), ML_OK);
    assert_true(cabs(out - mount_response(&p, &lin, TEST_ACTUATOR, I * 2 * M_PI * 20, &d)) == 0);
    /* and the published function agrees with the per-step one */
    d.amp = 0.5;
    assert_int_equal(predict_response(&p, &eff, TEST_STIFFNESS, 20, &d, &out, &e), ML_OK);
    predict(&eff, TEST_STIFFNESS, 20, 1, 0.5, h);
    assert_true(out == h[0]);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_linear_is_mount_response),
        cmocka_unit_test(test_balance_linear_part),
        cmocka_unit_test(test_square_law_second_harmonic),
        cmocka_unit_test(test_saturation_fundamental),
        cmocka_unit_test(test_turbulent_balance_vs_sim),
        cmocka_unit_test(test_bottom_out_vs_sim),
        cmocka_unit_test(test_coulomb_vs_sim),
        cmocka_unit_test(test_clocked_effects),
        cmocka_unit_test(test_refusals),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
