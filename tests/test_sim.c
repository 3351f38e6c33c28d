/*
 * test_sim.c - the time simulation against the closed forms of mount.c.
 *
 * Scenarios guarded: the steady state of every rig test (and of the
 * transmissibility) agrees with its transfer function to 1e-4; the warm start
 * is the true steady state (a long run from rest lands on the same phasor);
 * each closed-form effect in simulation matches its closed form; each
 * nonlinear effect shows its signature (effects.md "where it shows").
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>

#include <cmocka.h>

#include "core/mount.h"
#include "core/sim.h"

#define FS 10000.0

typedef struct fitres {
    double complex in, out[4]; /* fundamental of input; harmonics 1..4 of output */
} fitres;

enum { CH_DISP, CH_CURRENT, CH_FE };
enum { OUT_FORCE, OUT_ACCEL };

/* Projection of the channels onto sin/cos over exactly `cycles` periods
 * (frequencies chosen so a period is a whole number of samples): exact DFT
 * bins, so no fitting error enters the comparison.  The phasor of
 * Y*sin(ph + phi) is Y*e^{j*phi} = (2/N)*sum y*j*e^{-j*ph}. */
static fitres run_fit(const sim_config *c, int warm, double settle_s, int cycles, int chan_in, int chan_out)
{
    ml_err e = {0};
    sim *s;
    if (sim_new(&s, c, 1 / FS, &e) != ML_OK)
        fail_msg("sim_new: %s", e.msg);
    if (warm)
        sim_warm_start(s);
    sim_sample o;
    long nset = lround(settle_s * FS);
    for (long k = 0; k < nset; k++)
        sim_step(s, &o);
    long n = lround(cycles * FS / c->drive.freq_hz);
    fitres r = {0};
    for (long k = 0; k < n; k++) {
        sim_step(s, &o);
        double ph = sim_phase(s);
        double ch[3] = {o.disp_mm, o.current_a, c->drive.force_n * sin(ph)};
        double y = chan_out == OUT_FORCE ? o.force_n : o.accel_ms2;
        r.in += ch[chan_in] * I * cexp(-I * ph);
        for (int h = 0; h < 4; h++)
            r.out[h] += y * I * cexp(-I * (h + 1) * ph);
    }
    r.in *= 2.0 / n;
    for (int h = 0; h < 4; h++)
        r.out[h] *= 2.0 / n;
    sim_free(s);
    return r;
}

static void expect_close(double complex got, double complex want, double rel, const char *what, double f)
{
    double err = cabs(got - want) / cabs(want);
    if (!(err <= rel))
        fail_msg("%s at %g Hz: sim %g%+gj vs closed form %g%+gj, rel err %.3g > %.3g", what, f, creal(got),
                 cimag(got), creal(want), cimag(want), err, rel);
}

static const double freqs[] = {5, 20, 40, 80};
#define NFREQ (sizeof freqs / sizeof freqs[0])

/* eq. 4.35: (s+90)^2/(s(s+240)) = 1 + (8100 - 60 s)/(s^2 + 240 s) */
static void set_eq435(sim_config *c)
{
    c->ctrl.n = 2;
    c->ctrl.a[0][1] = 1;
    c->ctrl.a[1][1] = -240;
    c->ctrl.b[1] = 1;
    c->ctrl.c[0] = 8100;
    c->ctrl.c[1] = -60;
    c->ctrl.d = 1;
}

static void steady_state_matches(mount_test t, double tol)
{
    for (size_t k = 0; k < NFREQ; k++) {
        sim_config c = sim_config_default();
        c.drive.test = t;
        c.drive.freq_hz = freqs[k];
        c.drive.disp_mm = 0.1;
        c.drive.osc_a = 0.3;
        c.drive.force_n = 50;
        int in = CH_DISP, out = OUT_FORCE;
        if (t == TEST_ACTUATOR || t == TEST_PLUNGER)
            in = CH_CURRENT;
        if (t == TEST_PLUNGER)
            out = OUT_ACCEL;
        if (t == TEST_TRANSMISSIBILITY)
            in = CH_FE;
        if (t == TEST_TUNING)
            set_eq435(&c);
        fitres r = run_fit(&c, 1, 0.05, 4, in, out);
        double complex s = 2 * M_PI * freqs[k] * I;
        mount_drive d = {.bias_a = 1, .h = (s + 90) * (s + 90) / (s * (s + 240))};
        effect_set none = effects_none();
        if (t == TEST_TRANSMISSIBILITY)
            d.h = 0;
        double complex want = mount_response(&c.p, &none, t, s, &d);
        expect_close(r.out[0] / r.in, want, tol, mount_test_name(t), freqs[k]);
    }
}

static void test_stiffness_steady_state(void **st)
{
    (void)st;
    steady_state_matches(TEST_STIFFNESS, 1e-4);
}
static void test_actuator_steady_state(void **st)
{
    (void)st;
    steady_state_matches(TEST_ACTUATOR, 1e-4);
}
static void test_tuning_steady_state(void **st)
{
    (void)st;
    steady_state_matches(TEST_TUNING, 1e-4);
}
static void test_plunger_steady_state(void **st)
{
    (void)st;
    steady_state_matches(TEST_PLUNGER, 1e-4);
}
static void test_transmissibility_steady_state(void **st)
{
    (void)st;
    steady_state_matches(TEST_TRANSMISSIBILITY, 1e-4);
}

/* The warm start is the steady state: from rest, after the transients have
 * died (slowest decay ~45/s), the same phasor. */
static void test_warm_start_is_steady_state(void **st)
{
    (void)st;
    sim_config c = sim_config_default();
    c.drive.test = TEST_STIFFNESS;
    c.drive.freq_hz = 20;
    c.drive.disp_mm = 0.25;
    fitres cold = run_fit(&c, 0, 1.0, 4, CH_DISP, OUT_FORCE), warm = run_fit(&c, 1, 0.0, 4, CH_DISP, OUT_FORCE);
    expect_close(warm.out[0] / warm.in, cold.out[0] / cold.in, 1e-5, "warm vs cold", 20);
}

/* A discrete controller held by a zero-order hold (the rig's loop) is
 * predicted by the warm start too: no transient when it starts warm. */
static void test_discrete_controller_warm(void **st)
{
    (void)st;
    sim_config c = sim_config_default();
    c.drive.test = TEST_TUNING;
    c.drive.freq_hz = 40;
    c.drive.disp_mm = 0.1;
    /* a first-order low-pass y[n] = 0.5 x[n] + 0.5 x[n-1]... as one section */
    c.sos.nsec = 1;
    c.sos.gain = 2.0;
    c.sos.b[0][0] = 0.05;
    c.sos.b[0][1] = 0.05;
    c.sos.a[0][0] = 1;
    c.sos.a[0][1] = -0.9;
    fitres cold = run_fit(&c, 0, 1.0, 4, CH_DISP, OUT_FORCE), warm = run_fit(&c, 1, 0.0, 4, CH_DISP, OUT_FORCE);
    expect_close(warm.out[0] / warm.in, cold.out[0] / cold.in, 1e-4, "discrete controller warm vs cold", 40);
}

static fitres with_effect(mount_test t, double f, const char *spec, double amp)
{
    sim_config c = sim_config_default();
    ml_err e = {0};
    if (spec && effects_parse(&c.eff, spec, &e) != ML_OK)
        fail_msg("%s", e.msg);
    c.drive.test = t;
    c.drive.freq_hz = f;
    c.drive.disp_mm = amp;
    c.drive.osc_a = amp;
    return run_fit(&c, 1, 0.3, 4, t == TEST_ACTUATOR ? CH_CURRENT : CH_DISP, OUT_FORCE);
}

static void linear_effect_matches(mount_test t, const char *spec)
{
    for (size_t k = 0; k < NFREQ; k++) {
        fitres r = with_effect(t, freqs[k], spec, t == TEST_ACTUATOR ? 0.3 : 0.1);
        effect_set eff = effects_none();
        ml_err e = {0};
        assert_int_equal(effects_parse(&eff, spec, &e), ML_OK);
        mount_params p = params_nominal();
        mount_drive d = {.bias_a = 1};
        double complex want = mount_response(&p, &eff, t, 2 * M_PI * freqs[k] * I, &d);
        expect_close(r.out[0] / r.in, want, 2e-4, spec, freqs[k]);
    }
}

static void test_sensor_delay(void **st)
{
    (void)st;
    linear_effect_matches(TEST_STIFFNESS, "sensor_delay:tau_d=0.00137");
}
static void test_fixture(void **st)
{
    (void)st;
    linear_effect_matches(TEST_STIFFNESS, "fixture_compliance:k_f=3000");
}
static void test_fixture_actuator(void **st)
{
    (void)st;
    linear_effect_matches(TEST_ACTUATOR, "fixture_compliance:k_f=3000");
}
static void test_eddy(void **st)
{
    (void)st;
    linear_effect_matches(TEST_ACTUATOR, "eddy_lag:tau_e=0.0015");
}
static void test_magnetic(void **st)
{
    (void)st;
    linear_effect_matches(TEST_ACTUATOR, "magnetic_stiffness:k_mag=2");
}
static void test_viscoelastic(void **st)
{
    (void)st;
    linear_effect_matches(TEST_STIFFNESS, "rubber_viscoelastic:k_m=40,tau_m=0.004");
}
/* square_law's fundamental is linear in I with gain 2*kappa*i_bias. */
static void test_square_law_fundamental(void **st)
{
    (void)st;
    linear_effect_matches(TEST_ACTUATOR, "square_law:kappa=4");
}

/* effects.md: in the blocked test the 2nd harmonic of F_T equals
 * |C_FTIs(2w)|*kappa*I^2/(2*G_s). */
static void test_square_law_second_harmonic(void **st)
{
    (void)st;
    double I0 = 0.4, kappa = 3.2;
    for (size_t k = 0; k < NFREQ; k++) {
        fitres r = with_effect(TEST_ACTUATOR, freqs[k], "square_law:kappa=3.2", I0);
        mount_params p = params_nominal();
        double want = cabs(mount_c_ftis(&p, 2 * 2 * M_PI * freqs[k] * I)) * kappa * I0 * I0 / (2 * p.G_s);
        double got = cabs(r.out[1]);
        if (fabs(got - want) > 2e-3 * want)
            fail_msg("2nd harmonic at %g Hz: %g N vs %g N", freqs[k], got, want);
    }
}

/* core_saturation: the gain falls with amplitude, as the describing function
 * says, and a 3rd harmonic appears. */
static void test_core_saturation_gain_falls(void **st)
{
    (void)st;
    double g_prev = INFINITY;
    for (double a = 0.05; a <= 0.8; a *= 2) {
        fitres r = with_effect(TEST_ACTUATOR, 20, "core_saturation:i_sat=0.3", a);
        double g = cabs(r.out[0] / r.in);
        assert_true(g < g_prev);
        g_prev = g;
        mount_params p = params_nominal();
        effect_set eff = effects_none();
        ml_err e = {0};
        effects_parse(&eff, "core_saturation:i_sat=0.3", &e);
        mount_drive d = {.bias_a = 1, .amp = a};
        double want = cabs(mount_response(&p, &eff, TEST_ACTUATOR, 2 * M_PI * 20 * I, &d));
        if (fabs(g - want) > 1e-3 * want)
            fail_msg("core_saturation gain at %g A: %g vs describing function %g", a, g, want);
        if (a > 0.3 && !(cabs(r.out[2]) > 0.01 * cabs(r.out[0])))
            fail_msg("no 3rd harmonic at %g A", a);
    }
}

/* turbulent_track: the stiffness peak (near the plunger's resonance on the
 * chamber, ~64 Hz with the plunger in the mount) falls with amplitude. */
static void test_turbulent_peak_falls(void **st)
{
    (void)st;
    fitres s = with_effect(TEST_STIFFNESS, 64, "turbulent_track:R_q=1e-12", 0.05);
    fitres l = with_effect(TEST_STIFFNESS, 64, "turbulent_track:R_q=1e-12", 0.5);
    double small = cabs(s.out[0] / s.in), large = cabs(l.out[0] / l.in);
    if (!(large < 0.99 * small))
        fail_msg("|K| at 64 Hz: %g N/mm at 0.05 mm, %g at 0.5 mm", small, large);
    /* and it does nothing without flow: the actuator test at small current */
    fitres n0 = with_effect(TEST_STIFFNESS, 64, NULL, 0.05);
    assert_true(fabs(cabs(n0.out[0] / n0.in) - small) < 0.05 * small);
}

/* bottom_out: a large plunger travel clips and makes harmonics; small does not. */
static void test_bottom_out_clips(void **st)
{
    (void)st;
    /* plunger travel at 20 Hz is about 0.16 mm/A */
    fitres lo = with_effect(TEST_ACTUATOR, 20, "bottom_out:x_gap=0.05", 0.02);
    fitres hi = with_effect(TEST_ACTUATOR, 20, "bottom_out:x_gap=0.05", 0.8);
    assert_true(cabs(lo.out[1]) < 1e-6 * cabs(lo.out[0]));
    assert_true(cabs(hi.out[1]) > 0.01 * cabs(hi.out[0]));
}

static void test_refuses_bad_config(void **st)
{
    (void)st;
    ml_err e = {0};
    sim_config c = sim_config_default();
    sim *s = (sim *)&c; /* not NULL: a refusal must clear it (docs/conventions.md) */
    assert_int_equal(sim_new(&s, &c, 0, &e), ML_EINVAL);
    assert_null(s);
    assert_int_equal(e.code, ML_EINVAL);
    c.drive.test = TEST_PASSIVE;
    assert_int_equal(sim_new(&s, &c, 1e-4, &e), ML_EINVAL);
    assert_null(s);
    c = sim_config_default();
    assert_int_equal(effects_parse(&c.eff, "magnetic_stiffness:k_mag=10", &e), ML_OK);
    assert_int_equal(sim_new(&s, &c, 1e-4, &e), ML_ERANGE);
    assert_null(s);
    assert_int_equal(e.code, ML_ERANGE);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_stiffness_steady_state),
        cmocka_unit_test(test_actuator_steady_state),
        cmocka_unit_test(test_tuning_steady_state),
        cmocka_unit_test(test_plunger_steady_state),
        cmocka_unit_test(test_transmissibility_steady_state),
        cmocka_unit_test(test_warm_start_is_steady_state),
        cmocka_unit_test(test_discrete_controller_warm),
        cmocka_unit_test(test_sensor_delay),
        cmocka_unit_test(test_fixture),
        cmocka_unit_test(test_fixture_actuator),
        cmocka_unit_test(test_eddy),
        cmocka_unit_test(test_magnetic),
        cmocka_unit_test(test_viscoelastic),
        cmocka_unit_test(test_square_law_fundamental),
        cmocka_unit_test(test_square_law_second_harmonic),
        cmocka_unit_test(test_core_saturation_gain_falls),
        cmocka_unit_test(test_turbulent_peak_falls),
        cmocka_unit_test(test_bottom_out_clips),
        cmocka_unit_test(test_refuses_bad_config),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
