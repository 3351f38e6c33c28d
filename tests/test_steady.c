/*
 * test_steady.c - the time-domain predictor (core/steady.c) against harmonic
 * balance and the closed forms, and written effects against the compiled
 * catalogue they restate.
 *
 * Scenarios guarded (tolerances relative to the fundamental |h[0]|, over
 * the fundamental and harmonics 2..5):
 *  - where both apply they agree: every catalogue effect that is a response
 *    (interference is a line on the channel, not a response), in the
 *    stiffness and actuator tests at 5, 20 and 60 Hz: TOL_SMOOTH for the
 *    closed forms and the smooth balances; TOL_COULOMB for dry friction
 *    where it slides (the balance's square wave has no dwell: the error
 *    docs/diagnose.md states).  bottom_out is left out: its "balance" is a
 *    fixed 0.3 s integration from the linear start (predict.c's td_solve),
 *    which leaves the fluid's slow mode unsettled when the stop shifts the
 *    plunger's mean (up to 1e-2 of the fundamental at heavy contact, where
 *    this module's shooting settles it exactly): a known limit of predict.c,
 *    kept because the diagnosis's fits need its speed;
 *  - the same with the step's window: a window of non-integer cycles,
 *    analysed by the measurement's sine fit, gives the closed form for a
 *    linear model (leakage comes only from harmonics above the fifth);
 *  - catalogue effects written as files (examples/effects: eddy_lag with an
 *    extra state, coulomb_friction on the plunger, bottom_out with a max)
 *    predict what the compiled effect predicts, to TOL_FILE (the same
 *    equations through the interpreter, on substeps of their own);
 *  - interference written as a file reads the same clock as the catalogue's:
 *    the force channel of two simulations agrees to 1e-9 N;
 *  - a written term that divides by zero fails with ML_ENUMERIC naming the
 *    file, the line and the step; one that drives the plunger unstable fails
 *    with ML_ENUMERIC, never a hang or a non-finite number;
 *  - a warm start from the last solution gives the same prediction as a
 *    cold one, in fewer periods.
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/predict.h"
#include "core/sim.h"
#include "core/sine.h"
#include "core/steady.h"
#include "core/ueff.h"

#define TOL_SMOOTH 2e-5
#define TOL_COULOMB 2e-3
/* a file and the compiled effect run the same equations, but RK4's
 * substeps follow the file's rate as the simulation measures it, the
 * compiled one's from its known bound: the two discretisations differ */
#define TOL_FILE 1e-4

static ueff *load(const char *name)
{
    char path[256];
    snprintf(path, sizeof path, "examples/effects/%s.eff", name);
    FILE *f = fopen(path, "rb");
    if (!f)
        fail_msg("cannot read %s", path);
    char text[UEFF_TEXT_MAX];
    size_t n = fread(text, 1, sizeof text, f);
    fclose(f);
    ueff *u = NULL;
    ml_err e = {0};
    if (ueff_compile(&u, path, text, n, &e) != ML_OK)
        fail_msg("%s", e.msg);
    return u;
}

/* eff: effects_none() with the file examples/effects/NAME.eff added and
 * set by spec ("name:param=value,..."); returns the compiled file. */
static ueff *written(const char *name, const char *spec, effect_set *eff)
{
    ueff *u = load(name);
    *eff = effects_none();
    int id;
    ml_err e = {0};
    assert_int_equal(effects_add_user(eff, u, &id, &e), ML_OK);
    if (effects_parse(eff, spec, &e) != ML_OK)
        fail_msg("%s", e.msg);
    return u;
}

static double diff(const double complex *a, const double complex *b)
{
    double d = 0;
    for (int k = 0; k < PREDICT_NHARM; k++)
        d = fmax(d, cabs(a[k] - b[k]));
    return d / cabs(b[0]);
}

static predict_point point(mount_test t, double f)
{
    predict_point pt = {t, f, 1.0, t == TEST_STIFFNESS ? 0.25 : 0.4, 0, 10.0, 0, 0, 0, 0};
    return pt;
}

static void both(const mount_params *p, const effect_set *eff, const predict_point *pt, double complex *td,
                 double complex *hb)
{
    ml_err e = {0};
    predict_warm w;
    memset(&w, 0, sizeof w);
    if (steady_point_response(p, eff, pt, &w, td, &e) != ML_OK)
        fail_msg("steady: %s", e.msg);
    if (predict_point_response(p, eff, pt, NULL, hb, &e) != ML_OK)
        fail_msg("predict: %s", e.msg);
}

static void test_catalogue_agrees(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    const char *specs[] = {"square_law:kappa=3.2",        "core_saturation:i_sat=0.3",
                           "magnetic_stiffness:k_mag=2",  "eddy_lag:tau_e=0.0015",
                           "turbulent_track:R_q=1e-12",   "rubber_viscoelastic:k_m=40,tau_m=0.005",
                           "fixture_compliance:k_f=3000", "sensor_delay:tau_d=0.0002",
                           "stiffness_drift:rate=0.002",  "coulomb_friction:F_c=0.02"};
    const double fs[] = {5, 20, 60};
    for (size_t i = 0; i < sizeof specs / sizeof specs[0]; i++) {
        effect_set eff = effects_none();
        ml_err e = {0};
        if (effects_parse(&eff, specs[i], &e) != ML_OK)
            fail_msg("%s", e.msg);
        double tol = strstr(specs[i], "coulomb") ? TOL_COULOMB : TOL_SMOOTH;
        for (int t = 0; t < 2; t++)
            for (size_t k = 0; k < sizeof fs / sizeof fs[0]; k++) {
                predict_point pt = point(t ? TEST_ACTUATOR : TEST_STIFFNESS, fs[k]);
                double complex td[PREDICT_NHARM], hb[PREDICT_NHARM];
                both(&p, &eff, &pt, td, hb);
                double d = diff(td, hb);
                if (!(d <= tol))
                    fail_msg(
                        "%s, %s at %g Hz: time domain and balance differ by %.3g of the fundamental (tolerance "
                        "%g)",
                        specs[i], t ? "actuator" : "stiffness", fs[k], d, tol);
            }
    }
}

static void test_window_fit(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    effect_set eff = effects_none();
    ueff *u = load("cubic_rubber");
    int id;
    ml_err e = {0};
    assert_int_equal(effects_add_user(&eff, u, &id, &e), ML_OK);
    effects_enable(&eff, (effect_id)id);
    eff.v[id][0] = 0.01; /* as good as linear */
    predict_point pt = point(TEST_STIFFNESS, 13.7);
    pt.win_t0 = 3.2171;
    pt.win_dt = 1e-3;
    pt.win_n = 437; /* 5.99 cycles */
    pt.in_phase = 0.7;
    double complex td[PREDICT_NHARM], ref[PREDICT_NHARM];
    predict_warm w;
    memset(&w, 0, sizeof w);
    assert_int_equal(steady_point_response(&p, &eff, &pt, &w, td, &e), ML_OK);
    mount_drive d = {1.0, 0.25, 0, 0};
    effect_set none = effects_none();
    ref[0] = mount_response(&p, &none, TEST_STIFFNESS, I * 2 * M_PI * 13.7, &d);
    for (int k = 1; k < PREDICT_NHARM; k++)
        ref[k] = 0;
    double dd = diff(td, ref);
    if (!(dd <= 2e-5))
        fail_msg("windowed analysis of a linear step differs from the closed form by %.3g", dd);
    /* the window's fit as a map (with a warm start: built once, then reused)
     * is the fit of the laid-out window (without one) to rounding, for a
     * step with real harmonics, again after the parameter moves */
    eff.v[id][0] = 40;
    double complex direct[PREDICT_NHARM], mapped[PREDICT_NHARM];
    for (int pass = 0; pass < 2; pass++, eff.v[id][0] *= 1.5) {
        assert_int_equal(steady_point_response(&p, &eff, &pt, NULL, direct, &e), ML_OK);
        assert_int_equal(steady_point_response(&p, &eff, &pt, &w, mapped, &e), ML_OK);
        assert_true(w.td_wvalid);
        assert_true(cabs(direct[2]) > 1e-3 * cabs(direct[0])); /* a third harmonic to compare */
        for (int k = 0; k < PREDICT_NHARM; k++)
            if (!(cabs(direct[k] - mapped[k]) <= 1e-9 * cabs(direct[0])))
                fail_msg("harmonic %d: the mapped fit %.12g%+.12gi, the laid-out window's %.12g%+.12gi", k + 1,
                         creal(mapped[k]), cimag(mapped[k]), creal(direct[k]), cimag(direct[k]));
    }
    ueff_free(u);
}

static void test_files_restate_catalogue(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    struct {
        const char *file, *spec, *fspec;
    } cases[] = {
        {"eddy_lag_file", "eddy_lag:tau_e=0.0015", "eddy_lag_w:tau_e=0.0015"},
        {"friction_file", "coulomb_friction:F_c=0.2", "guide_friction:F_c=0.2"},
        {"bottom_out_file", "bottom_out:x_gap=0.2", "end_stop:x_gap=0.2"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        ueff *u = load(cases[i].file);
        effect_set cat = effects_none(), wr = effects_none();
        ml_err e = {0};
        int id;
        assert_int_equal(effects_parse(&cat, cases[i].spec, &e), ML_OK);
        assert_int_equal(effects_add_user(&wr, u, &id, &e), ML_OK);
        if (effects_parse(&wr, cases[i].fspec, &e) != ML_OK)
            fail_msg("%s", e.msg);
        for (int t = 0; t < 2; t++)
            for (double f = 5; f < 100; f *= 3.5) {
                predict_point pt = point(t ? TEST_ACTUATOR : TEST_STIFFNESS, f);
                double complex a[PREDICT_NHARM], b[PREDICT_NHARM];
                predict_warm w1, w2;
                memset(&w1, 0, sizeof w1);
                memset(&w2, 0, sizeof w2);
                if (steady_point_response(&p, &cat, &pt, &w1, a, &e) != ML_OK)
                    fail_msg("%s: %s", cases[i].spec, e.msg);
                if (steady_point_response(&p, &wr, &pt, &w2, b, &e) != ML_OK)
                    fail_msg("%s: %s", cases[i].file, e.msg);
                double d = diff(b, a);
                if (!(d <= TOL_FILE))
                    fail_msg("%s against %s, %s at %g Hz: %.3g of the fundamental", cases[i].file, cases[i].spec,
                             t ? "actuator" : "stiffness", f, d);
            }
        ueff_free(u);
    }
}

static void test_interference_file(void **state)
{
    (void)state;
    ueff *u = load("interference_file");
    sim_config a = sim_config_default(), b = sim_config_default();
    a.drive.test = b.drive.test = TEST_STIFFNESS;
    a.drive.disp_mm = b.drive.disp_mm = 0.1;
    a.drive.freq_hz = b.drive.freq_hz = 20;
    a.clock0_s = b.clock0_s = 12.5;
    ml_err e = {0};
    assert_int_equal(effects_parse(&a.eff, "interference:amp=0.3,f_i=55,phase=0.4", &e), ML_OK);
    int id;
    assert_int_equal(effects_add_user(&b.eff, u, &id, &e), ML_OK);
    assert_int_equal(effects_parse(&b.eff, "hum:amp=0.3,f_i=55,phase=0.4", &e), ML_OK);
    sim *sa, *sb;
    assert_int_equal(sim_new(&sa, &a, 1e-4, &e), ML_OK);
    assert_int_equal(sim_new(&sb, &b, 1e-4, &e), ML_OK);
    sim_warm_start(sa);
    sim_warm_start(sb);
    for (int k = 0; k < 2000; k++) {
        sim_sample oa, ob;
        sim_step(sa, &oa);
        sim_step(sb, &ob);
        if (fabs(oa.force_n - ob.force_n) > 1e-9)
            fail_msg("sample %d: %.12g vs %.12g N", k, oa.force_n, ob.force_n);
    }
    sim_free(sa);
    sim_free(sb);
    ueff_free(u);
}

static void test_faults(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    const char *div = "effect bad\nparam g 1 range 0 1 start 0\n\nrubber += 1/g\n";
    const char *unstable = "effect wild\nparam k N/mm range 1 1e9 start 1e8 log\nplunger += k*x_s\n";
    const char *texts[] = {div, unstable};
    for (int i = 0; i < 2; i++) {
        ueff *u;
        ml_err e = {0};
        assert_int_equal(ueff_compile(&u, i ? "wild.eff" : "bad.eff", texts[i], strlen(texts[i]), &e), ML_OK);
        effect_set eff = effects_none();
        int id;
        assert_int_equal(effects_add_user(&eff, u, &id, &e), ML_OK);
        effects_enable(&eff, (effect_id)id);
        predict_point pt = point(TEST_STIFFNESS, 20);
        double complex h[PREDICT_NHARM];
        predict_warm w;
        memset(&w, 0, sizeof w);
        ml_status st = steady_point_response(&p, &eff, &pt, &w, h, &e);
        assert_int_equal(st, ML_ENUMERIC);
        if (i == 0) {
            assert_non_null(strstr(e.msg, "bad.eff:4: the rubber term of effect bad is not finite"));
            assert_non_null(strstr(e.msg, "stiffness step at 20 Hz"));
        }
        ueff_free(u);
    }
}

static void test_warm_start(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    effect_set eff;
    ueff *u = written("dahl_rubber", "dahl_rubber:k_h=30,F_h=0.3", &eff);
    ml_err e = {0};
    predict_point pt = point(TEST_STIFFNESS, 11);
    predict_warm w;
    memset(&w, 0, sizeof w);
    double complex a[PREDICT_NHARM], b[PREDICT_NHARM];
    assert_int_equal(steady_point_response(&p, &eff, &pt, &w, a, &e), ML_OK);
    long cold = steady_periods(&w);
    assert_int_equal(steady_point_response(&p, &eff, &pt, &w, b, &e), ML_OK);
    long warm = steady_periods(&w) - cold;
    assert_true(warm < cold);
    assert_true(diff(b, a) <= 1e-5);
    ueff_free(u);
}

/* The reference for a window: the time simulation from the linear start on
 * the rig's clock (1 kHz here), settled for nset samples, then n samples
 * taken and fitted as the measurement is (core/sine), h[k] = F_{k+1} / X_1
 * rotated to the input's phase.  The window's instants are (nset + 1 + i)
 * dt, the input's phase 0 at t = 0. */
static void sim_window(const mount_params *p, const effect_set *eff, const predict_point *pt, int nset, int n,
                       double dt, double complex h[PREDICT_NHARM])
{
    sim_config c = sim_config_default();
    c.p = *p;
    c.eff = *eff;
    c.drive.test = pt->test;
    c.drive.bias_a = pt->bias_a;
    c.drive.freq_hz = pt->freq_hz;
    if (pt->test == TEST_STIFFNESS)
        c.drive.disp_mm = pt->amp;
    else
        c.drive.osc_a = pt->amp;
    sim *s;
    ml_err e = {0};
    assert_int_equal(sim_new(&s, &c, dt, &e), ML_OK);
    sim_warm_start(s);
    double *t = malloc(sizeof(double) * 3 * (size_t)n), *yf = t + n, *yx = t + 2 * n;
    sim_sample o;
    for (int k = 0; k < nset; k++)
        sim_step(s, &o);
    for (int i = 0; i < n; i++) {
        sim_step(s, &o);
        t[i] = (nset + 1 + i) * dt;
        yf[i] = o.force_n;
        yx[i] = pt->test == TEST_ACTUATOR ? o.current_a - pt->bias_a : o.disp_mm;
    }
    if (sim_status(s, &e) != ML_OK)
        fail_msg("simulation: %s", e.msg);
    sim_free(s);
    sine_fit ff, fx;
    assert_int_equal(sine_fit_channel(t, yf, (size_t)n, pt->freq_hz, PREDICT_NHARM, &ff, &e), ML_OK);
    assert_int_equal(sine_fit_channel(t, yx, (size_t)n, pt->freq_hz, PREDICT_NHARM, &fx, &e), ML_OK);
    free(t);
    double complex u = fx.ph[0] / cabs(fx.ph[0]);
    for (int k = 0; k < PREDICT_NHARM; k++)
        h[k] = ff.ph[k] / fx.ph[0] * cpow(conj(u), k);
}

/* Free play in the clamp (examples/effects/free_play.eff at the
 * independent simulator's truth, outside_free_play): a stiff link, slack
 * inside its band, on a 1 kHz window at 80 Hz (12.5 samples a period).
 * The prediction is the simulation sampled as the rig samples it: the
 * substeps planned where the top floats must not stay frozen once the
 * orbit is in contact (the prediction was no force at all at 0.41 A), and
 * the window's few samples a period fold the kinked orbit's high
 * harmonics onto the fitted ones as the measurement's do. */
static void test_free_play(void **state)
{
    (void)state;
    mount_params p = params_nominal();
    effect_set eff;
    ueff *u = written("free_play", "free_play:delta=0.004,k_c=5e4", &eff);
    ml_err e = {0};
    const double dt = 1e-3;
    const int nset = 3000, n = 400;
    struct {
        mount_test t;
        double bias, amp, tol;
    } cases[] = {{TEST_ACTUATOR, 1.0, 0.41, 1e-2}, {TEST_STIFFNESS, 1.0, 0.5, 5e-4}};
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        predict_point pt = point(cases[i].t, 80);
        pt.bias_a = cases[i].bias;
        pt.amp = cases[i].amp;
        pt.win_t0 = (nset + 1) * dt;
        pt.win_dt = dt;
        pt.win_n = n;
        pt.in_phase = 0;
        double complex td[PREDICT_NHARM], ref[PREDICT_NHARM];
        predict_warm w;
        memset(&w, 0, sizeof w);
        if (steady_point_response(&p, &eff, &pt, &w, td, &e) != ML_OK)
            fail_msg("steady: %s", e.msg);
        sim_window(&p, &eff, &pt, nset, n, dt, ref);
        double d = diff(td, ref);
        fprintf(stderr, "# %s %g: %.6g vs %.6g, d %.3g\n", mount_test_name(cases[i].t), cases[i].amp, cabs(td[0]),
                cabs(ref[0]), d);
        if (!(d <= cases[i].tol))
            fail_msg("%s at 80 Hz, amplitude %g: the prediction |h1| %.6g and the simulated window's %.6g differ "
                     "by %.3g of the fundamental (tolerance %g)",
                     mount_test_name(cases[i].t), cases[i].amp, cabs(td[0]), cabs(ref[0]), d, cases[i].tol);
    }
    ueff_free(u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_catalogue_agrees),
        cmocka_unit_test(test_window_fit),
        cmocka_unit_test(test_files_restate_catalogue),
        cmocka_unit_test(test_interference_file),
        cmocka_unit_test(test_faults),
        cmocka_unit_test(test_warm_start),
        cmocka_unit_test(test_free_play),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
