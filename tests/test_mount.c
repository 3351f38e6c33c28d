/*
 * test_mount.c - the closed-form mount model (core/mount.c) against the
 * checks physics.md pins and against each effect's own closed form.
 *
 * The reference formulas here are written afresh from the thesis text
 * (eqs. 2.13, 4.8/4.26, 4.23, 4.24, 3.19) rather than taken from mount.c, so
 * a slip in either shows as a disagreement.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#include <gsl/gsl_integration.h>

#include "core/mount.h"
#include "tests/helpers/phasor_testcsv.h"

#define HZ(f) (I * 2 * M_PI * (f))

static double rel(double complex a, double complex b) { return cabs(a - b) / cabs(b); }

static void expect_close(double complex got, double complex want, double tol, const char *what, double f)
{
    double r = rel(got, want);
    if (!(r <= tol))
        fail_msg("%s at %g Hz: got %.12g%+.12gj, want %.12g%+.12gj (rel %.3g > %.3g)", what, f, creal(got),
                 cimag(got), creal(want), cimag(want), r, tol);
}

/* --- reference formulas, from the thesis's text ------------------------- */

static double complex ref_psi(const mount_params *p, double complex s)
{
    double complex a = p->I_i * s * s + p->R_i * s;
    return (1.0 / p->C1) * (a + 1.0 / p->C2) / (a + 1.0 / p->C1 + 1.0 / p->C2); /* eq. 4.26's form */
}

static double complex ref_den(const mount_params *p, double complex s, double ks)
{
    return p->m_s * s * s + p->b_s * s + (ks + p->A_s * p->A_s * ref_psi(p, s));
}

static double complex ref_4_23(const mount_params *p, double complex s, double ks)
{
    double complex psi = ref_psi(p, s);
    return p->K_r + p->B_r * s + p->A_r * p->A_r * psi +
           ((ks + p->b_s * s) * (p->A_s * p->A_r * psi) - p->A_s * p->A_s * p->A_r * p->A_r * psi * psi) /
               ref_den(p, s, ks);
}

static double complex ref_4_24(const mount_params *p, double complex s, double ks, double g)
{
    return g + g * (p->A_r * p->A_s * ref_psi(p, s) - (ks + p->b_s * s)) / ref_den(p, s, ks);
}

static const double freqs[] = {0.1, 0.5, 1, 3, 10, 18.3, 23, 35, 47, 60, 100, 250, 600, 1000};
#define NF (sizeof freqs / sizeof freqs[0])

/* --- physics.md's checks ------------------------------------------------ */

/* Passive stiffness tends to K_r + A_r^2/(C1+C2) ~ 180.65 N/mm at 0 Hz and
 * K_r + A_r^2/C1 ~ 235.7 N/mm (real part) far above the track resonance. */
static void test_passive_asymptotes(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    double lo = p.K_r + p.A_r * p.A_r / (p.C1 + p.C2), hi = p.K_r + p.A_r * p.A_r / p.C1;
    assert_true(fabs(lo - 180.65) < 0.005);
    assert_true(fabs(hi - 235.74) < 0.01);
    assert_true(fabs(creal(mount_passive(&p, HZ(1e-4))) - lo) < 1e-6 * lo);
    assert_true(fabs(creal(mount_passive(&p, HZ(1e4))) - hi) < 1e-3 * hi);
    /* the damping term B_r*s is all that remains in the imaginary part */
    assert_true(fabs(cimag(mount_passive(&p, HZ(1e4))) - p.B_r * 2 * M_PI * 1e4) < 1e-3 * p.B_r * 2 * M_PI * 1e4);
}

/* The undamped track resonance sqrt((1/C1+1/C2)/I_i) ~ 115 rad/s = 18.3 Hz is
 * the pole of Psi with R_i = 0, and with damping |K| of eq. 2.13 peaks at
 * about 269 N/mm near 23 Hz. */
static void test_track_resonance(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    double wn = sqrt((1 / p.C1 + 1 / p.C2) / p.I_i);
    assert_true(fabs(wn - 115.0) < 0.5);
    assert_true(fabs(wn / (2 * M_PI) - 18.3) < 0.05);
    mount_params q = p;
    q.R_i = 0;
    assert_true(cabs(mount_psi(&q, I * wn * (1 + 1e-9))) > 1e6 * cabs(mount_psi(&q, I * wn * 2)));
    double best = 0, fbest = 0;
    for (double f = 5; f <= 60; f += 0.005) {
        double m = cabs(mount_passive(&p, HZ(f)));
        if (m > best)
            best = m, fbest = f;
    }
    if (fabs(best - 269) > 1.5 || fabs(fbest - 23) > 1.0)
        fail_msg("|K| peaks at %.2f N/mm at %.2f Hz; physics.md says about 269 N/mm near 23 Hz", best, fbest);
}

/* The bare plunger (eq. 3.19, m_s = 0.2 kg): natural frequency
 * sqrt(k_s/m_s) ~ 172 rad/s, where acceleration/current is -90 degrees;
 * G_s/m_s = 32 (m/s^2)/A far above it. */
static void test_bare_plunger(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    double wn = sqrt(p.k_s / p.m_s_bare);
    assert_true(fabs(wn - 172) < 0.5);
    double complex a = mount_plunger(&p, I * wn);
    assert_true(fabs(carg(a) + M_PI / 2) < 1e-12);
    /* the coil pulls towards negative x_s: the acceleration per ampere is negative */
    expect_close(mount_plunger(&p, HZ(1e5)), -p.G_s / p.m_s_bare * 1e-3, 1e-3, "plunger, high", 1e5);
    effect_set none = effects_none();
    mount_drive d = {1.0, 0, 0};
    for (size_t i = 0; i < NF; i++)
        expect_close(mount_response(&p, &none, TEST_PLUNGER, HZ(freqs[i]), &d), mount_plunger(&p, HZ(freqs[i])),
                     1e-14, "plunger via mount_response", freqs[i]);
}

/* Eqs. 4.8, 2.13, 4.23, 4.24, 4.18 as coded agree with the text's formulas,
 * and mount_response with no effect is exactly those. */
static void test_equations_against_text(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    effect_set none = effects_none();
    double complex h = 0.3 - 0.2 * I;
    for (size_t i = 0; i < NF; i++) {
        double f = freqs[i];
        double complex s = HZ(f);
        mount_drive d = {1.0, 0, h};
        expect_close(mount_psi(&p, s), ref_psi(&p, s), 1e-13, "Psi, eq. 4.8", f);
        expect_close(mount_passive(&p, s), p.K_r + p.B_r * s + p.A_r * p.A_r * ref_psi(&p, s), 1e-13,
                     "passive, eq. 2.13", f);
        expect_close(mount_c_ftxe(&p, s), ref_4_23(&p, s, p.k_s), 1e-12, "eq. 4.23", f);
        expect_close(mount_c_ftis(&p, s), ref_4_24(&p, s, p.k_s, p.G_s), 1e-12, "eq. 4.24", f);
        expect_close(mount_tuning(&p, s, h), ref_4_23(&p, s, p.k_s) + ref_4_24(&p, s, p.k_s, p.G_s) * h, 1e-12,
                     "eq. 4.18", f);
        expect_close(mount_response(&p, &none, TEST_STIFFNESS, s, &d), mount_c_ftxe(&p, s), 1e-15, "stiffness", f);
        expect_close(mount_response(&p, &none, TEST_ACTUATOR, s, &d), mount_c_ftis(&p, s), 1e-15, "actuator", f);
        expect_close(mount_response(&p, &none, TEST_TUNING, s, &d), mount_tuning(&p, s, h), 1e-15, "tuning", f);
        expect_close(mount_response(&p, &none, TEST_PASSIVE, s, &d), mount_passive(&p, s), 1e-15, "passive", f);
        expect_close(mount_response(&p, &none, TEST_TRANSMISSIBILITY, s, &d), mount_transmissibility(&p, s, h),
                     1e-15, "transmissibility", f);
        /* eq. 4.25: P1*A_r per ampere is the plunger's travel times the pressure it raises */
        expect_close(mount_xs_is(&p, s), -p.G_s / ref_den(&p, s, p.k_s), 1e-12, "X_s/I_s, eq. 4.14", f);
    }
}

/* The transmissibility at 0 Hz is the static balance of physics.md's
 * equations: K_r x_e - A_r p = F_e, k_s x_s = -A_s p, (C1 + C2) p = -A_r x_e
 * + A_s x_s, and F_T = F_e - A_s p.  It is 1.00267, not 1: physics.md's F_T
 * counts the plunger spring's reaction but not the pressure on the housing
 * under the plunger (a property of the model, documented in docs/model.md).
 * It falls far above resonance; the design formulas hit their targets. */
static void test_transmissibility_and_design(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    double ceff = p.C1 + p.C2 + p.A_s * p.A_s / p.k_s;
    double tr0 = 1 + p.A_s * p.A_r / ceff / (p.K_r + p.A_r * p.A_r / ceff);
    assert_true(fabs(tr0 - 1.00267) < 1e-5);
    expect_close(mount_transmissibility(&p, HZ(1e-4), 0), tr0, 1e-6, "Tr at 0 Hz", 1e-4);
    assert_true(cabs(mount_transmissibility(&p, HZ(200), 0)) < 0.05);
    for (size_t i = 0; i < NF; i++) {
        double complex s = HZ(freqs[i]);
        double complex hk = mount_design_stiffness(&p, s, 0.6);
        expect_close(mount_tuning(&p, s, hk), 0.6 * mount_passive(&p, s), 1e-12, "eq. 4.28 round trip", freqs[i]);
        double complex w = mount_design_transmissibility(&p, s, 0.3);
        expect_close(mount_transmissibility(&p, s, w), 0.3 * mount_transmissibility(&p, s, 0), 1e-12,
                     "eq. 4.32 round trip", freqs[i]);
    }
}

/* --- effects against their closed forms -------------------------------- */

static double complex with(const mount_params *p, effect_id id, double v0, double v1, mount_test t, double f,
                           const mount_drive *d)
{
    effect_set s = effects_none();
    effects_enable(&s, id);
    s.v[id][0] = v0;
    s.v[id][1] = v1;
    return mount_response(p, &s, t, HZ(f), d);
}

static double complex nominal(const mount_params *p, mount_test t, double f, const mount_drive *d)
{
    effect_set s = effects_none();
    return mount_response(p, &s, t, HZ(f), d);
}

/* sensor_delay: the force channel times e^{-jw tau_d} in every force test. */
static void test_effect_sensor_delay(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    mount_drive d = {1.0, 0.1, 0.4 + 0.1 * I};
    mount_test tests[] = {TEST_STIFFNESS, TEST_ACTUATOR, TEST_TUNING};
    for (size_t k = 0; k < 3; k++)
        for (size_t i = 0; i < NF; i++) {
            double f = freqs[i], tau = 7e-4;
            expect_close(with(&p, EFF_SENSOR_DELAY, tau, 0, tests[k], f, &d),
                         nominal(&p, tests[k], f, &d) * cexp(-HZ(f) * tau), 1e-13, "sensor_delay", f);
        }
}

/* fixture_compliance: the frame in series, K*k_f/(K + k_f) for the
 * stiffness; for the actuator and tuning tests the same series spring acting
 * on the mount's own stiffness C_FTXe (x_e = x_table - F_T/k_f). */
static void test_effect_fixture_compliance(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    double complex h = -0.5 + 0.2 * I;
    mount_drive d = {1.0, 0.1, h};
    double kf = 800;
    for (size_t i = 0; i < NF; i++) {
        double f = freqs[i];
        double complex s = HZ(f), K = ref_4_23(&p, s, p.k_s), C = ref_4_24(&p, s, p.k_s, p.G_s);
        expect_close(with(&p, EFF_FIXTURE_COMPLIANCE, kf, 0, TEST_STIFFNESS, f, &d), K * kf / (K + kf), 1e-12,
                     "fixture, stiffness", f);
        expect_close(with(&p, EFF_FIXTURE_COMPLIANCE, kf, 0, TEST_ACTUATOR, f, &d), C * kf / (K + kf), 1e-12,
                     "fixture, actuator", f);
        expect_close(with(&p, EFF_FIXTURE_COMPLIANCE, kf, 0, TEST_TUNING, f, &d), (K + C * h) * kf / (K + kf),
                     1e-12, "fixture, tuning", f);
    }
}

/* eddy_lag: the actuator path divided by 1 + jw tau_e; the stiffness test
 * (coil at constant current) untouched. */
static void test_effect_eddy_lag(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    double complex h = 0.7 - 0.1 * I;
    mount_drive d = {1.0, 0.1, h};
    double tau = 1.3e-3;
    for (size_t i = 0; i < NF; i++) {
        double f = freqs[i];
        double complex s = HZ(f), lag = 1.0 / (1.0 + s * tau);
        double complex K = ref_4_23(&p, s, p.k_s), C = ref_4_24(&p, s, p.k_s, p.G_s);
        expect_close(with(&p, EFF_EDDY_LAG, tau, 0, TEST_ACTUATOR, f, &d), C * lag, 1e-12, "eddy, actuator", f);
        expect_close(with(&p, EFF_EDDY_LAG, tau, 0, TEST_TUNING, f, &d), K + C * lag * h, 1e-12, "eddy, tuning",
                     f);
        expect_close(with(&p, EFF_EDDY_LAG, tau, 0, TEST_STIFFNESS, f, &d), K, 1e-13, "eddy, stiffness", f);
        expect_close(with(&p, EFF_EDDY_LAG, tau, 0, TEST_PLUNGER, f, &d), mount_plunger(&p, s) * lag, 1e-12,
                     "eddy, plunger", f);
    }
}

/* magnetic_stiffness: exactly the nominal model with k_s lowered by
 * k_mag*(i_bias/1 A)^2, in every test, at several biases. */
static void test_effect_magnetic_stiffness(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    double kmag = 2.0;
    double biases[] = {0.5, 1.0, 1.4};
    mount_test tests[] = {TEST_STIFFNESS, TEST_ACTUATOR, TEST_TUNING, TEST_PLUNGER, TEST_TRANSMISSIBILITY};
    for (size_t b = 0; b < 3; b++) {
        mount_drive d = {biases[b], 0.1, 0.2 + 0.3 * I};
        mount_params q = p;
        q.k_s -= kmag * biases[b] * biases[b];
        for (size_t k = 0; k < 5; k++)
            for (size_t i = 0; i < NF; i++)
                expect_close(with(&p, EFF_MAGNETIC_STIFFNESS, kmag, 0, tests[k], freqs[i], &d),
                             nominal(&q, tests[k], freqs[i], &d), 1e-12, mount_test_name(tests[k]), freqs[i]);
    }
}

/* rubber_viscoelastic: a Maxwell element k_m*tau*s/(1 + tau*s) added to the
 * rubber, and so, additively, to the stiffness and the passive mount. */
static void test_effect_rubber_viscoelastic(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    mount_drive d = {1.0, 0.1, 0.1};
    double km = 40, tau = 4e-3;
    for (size_t i = 0; i < NF; i++) {
        double f = freqs[i];
        double complex s = HZ(f), mx = km * tau * s / (1 + tau * s);
        expect_close(with(&p, EFF_RUBBER_VISCOELASTIC, km, tau, TEST_STIFFNESS, f, &d),
                     ref_4_23(&p, s, p.k_s) + mx, 1e-12, "viscoelastic, stiffness", f);
        expect_close(with(&p, EFF_RUBBER_VISCOELASTIC, km, tau, TEST_PASSIVE, f, &d), mount_passive(&p, s) + mx,
                     1e-12, "viscoelastic, passive", f);
        expect_close(with(&p, EFF_RUBBER_VISCOELASTIC, km, tau, TEST_ACTUATOR, f, &d),
                     ref_4_24(&p, s, p.k_s, p.G_s), 1e-12, "viscoelastic, actuator (x_e = 0)", f);
    }
}

/* square_law: the fundamental's gain is 2*kappa*i_bias (the i^2 term's cross
 * product), so the actuator gain is proportional to the bias. */
static void test_effect_square_law(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    double kappa = 4.1, biases[] = {0.3, 1.0, 1.7};
    for (size_t b = 0; b < 3; b++) {
        mount_drive d = {biases[b], 0.2, 0.4};
        for (size_t i = 0; i < NF; i++) {
            double f = freqs[i];
            double complex s = HZ(f);
            double g = 2 * kappa * biases[b];
            expect_close(with(&p, EFF_SQUARE_LAW, kappa, 0, TEST_ACTUATOR, f, &d), ref_4_24(&p, s, p.k_s, g),
                         1e-12, "square_law, actuator", f);
            mount_params q = p;
            q.G_s = g;
            expect_close(with(&p, EFF_SQUARE_LAW, kappa, 0, TEST_PLUNGER, f, &d), mount_plunger(&q, s), 1e-12,
                         "square_law, plunger", f);
        }
    }
}

static double df_integrand(double th, void *arg)
{
    const double *ai = arg;
    return tanh(ai[0] * sin(th) / ai[1]) * sin(th);
}

/* The describing function of i_sat*tanh(a sin th/i_sat), by adaptive
 * quadrature (independent of mount.c's trapezoid). */
static double ref_df(double a, double isat)
{
    double ai[2] = {a, isat}, r, err;
    gsl_integration_workspace *w = gsl_integration_workspace_alloc(200);
    gsl_function fn = {df_integrand, ai};
    gsl_integration_qag(&fn, 0, 2 * M_PI, 1e-14, 1e-13, 200, GSL_INTEG_GAUSS61, w, &r, &err);
    gsl_integration_workspace_free(w);
    return isat * r / M_PI / a;
}

/* core_saturation: the describing function, 1 - (a/i_sat)^2/4 for small
 * amplitude, 4 i_sat/(pi a) for large, and the actuator and tuning tests
 * scaled by it (tuning: the current amplitude is |H|*X). */
static void test_effect_core_saturation(void **st)
{
    (void)st;
    double isat = 0.5;
    assert_true(mount_tanh_df(0, isat) == 1.0);
    for (double a = 1e-3; a < 5e-2; a *= 1.5)
        assert_true(fabs(mount_tanh_df(a, isat) - (1 - a * a / (4 * isat * isat))) < 2 * pow(a / isat, 4));
    assert_true(fabs(mount_tanh_df(500, isat) / (4 * isat / (M_PI * 500)) - 1) < 1e-3);
    for (double a = 0.05; a < 5; a *= 1.7)
        assert_true(fabs(mount_tanh_df(a, isat) - ref_df(a, isat)) < 1e-10);
    mount_params p = params_nominal();
    double amp = 0.6;
    double complex h = 0.8 * cexp(0.3 * I);
    mount_drive d = {1.0, amp, h};
    for (size_t i = 0; i < NF; i++) {
        double f = freqs[i];
        double complex s = HZ(f);
        double complex C = ref_4_24(&p, s, p.k_s, p.G_s), K = ref_4_23(&p, s, p.k_s);
        expect_close(with(&p, EFF_CORE_SATURATION, isat, 0, TEST_ACTUATOR, f, &d), C * ref_df(amp, isat), 1e-10,
                     "saturation, actuator", f);
        expect_close(with(&p, EFF_CORE_SATURATION, isat, 0, TEST_TUNING, f, &d),
                     K + C * h * ref_df(0.8 * amp, isat), 1e-10, "saturation, tuning", f);
    }
}

/* --- an independent reading of the same contracts ---------------------- */

/* One recorded step of tests/data/ (raw-csv.md), reduced to the measured
 * fundamental of the force over that of its input by a least-squares fit of
 * sin, cos and an offset at the step's frequency. */
typedef struct data_step {
    int actuator;
    double freq, bias, amp;
    double complex h; /* measured transfer function */
    double se;        /* its standard error per component, from the force residual */
} data_step;

typedef struct lsq {
    double m[3][3], vx[3], vf[3], ff, xx;
    double sumf, n;
} lsq;

static void lsq_fit(const lsq *a, const double *v, double *c)
{
    double m[3][4];
    for (int i = 0; i < 3; i++) {
        for (int k = 0; k < 3; k++)
            m[i][k] = a->m[i][k];
        m[i][3] = v[i];
    }
    for (int col = 0; col < 3; col++)
        for (int i = col + 1; i < 3; i++) {
            double f = m[i][col] / m[col][col];
            for (int k = col; k < 4; k++)
                m[i][k] -= f * m[col][k];
        }
    for (int i = 2; i >= 0; i--) {
        double t = m[i][3];
        for (int k = i + 1; k < 3; k++)
            t -= m[i][k] * c[k];
        c[i] = t / m[i][i];
    }
}

/* Reads a gzip'ed raw CSV through gzip -dc into steps[]; returns the count
 * or -1 when the file is not there. */
static int load_steps(const char *name, data_step *steps, int max)
{
    char path[1024], cmd[1200];
    snprintf(cmd, sizeof cmd, "gzip -dc '%s' 2>/dev/null", phasor_testcsv_data_path(name, path, sizeof path));
    FILE *f = popen(cmd, "r");
    if (!f)
        return -1;
    char line[512];
    int n = -1, cur_run = -1, cur_step = -1;
    lsq a;
    double wsum = 0;
    /* The fit for the step just finished: force and input fundamentals. */
#define FINISH()                                                                                                  \
    do {                                                                                                          \
        if (n >= 0 && n < max) {                                                                                  \
            double cf[3], cx[3];                                                                                  \
            lsq_fit(&a, a.vf, cf);                                                                                \
            lsq_fit(&a, a.vx, cx);                                                                                \
            double complex F = cf[1] - I * cf[0], X = cx[1] - I * cx[0]; /* a sin + b cos = Re((b - ja) e^jwt) */ \
            double res = a.ff - (cf[0] * a.vf[0] + cf[1] * a.vf[1] + cf[2] * a.vf[2]);                            \
            double sigma = sqrt(fmax(res, 0) / (a.n - 3));                                                        \
            steps[n].h = F / X;                                                                                   \
            steps[n].se = sigma * sqrt(2.0 / a.n) / cabs(X);                                                      \
        }                                                                                                         \
    } while (0)
    while (fgets(line, sizeof line, f)) {
        if (line[0] == '#' || strncmp(line, "run,", 4) == 0)
            continue;
        int run, step;
        char test[32];
        double freq, bias, osc, damp, t, cur, disp, force;
        if (sscanf(line, "%d,%31[^,],%d,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &run, test, &step, &freq, &bias, &osc,
                   &damp, &t, &cur, &disp, &force) != 11)
            continue;
        if (run != cur_run || step != cur_step) {
            FINISH();
            n++;
            cur_run = run;
            cur_step = step;
            memset(&a, 0, sizeof a);
            if (n < max) {
                steps[n].actuator = strcmp(test, "actuator") == 0;
                steps[n].freq = freq;
                steps[n].bias = bias;
                steps[n].amp = steps[n].actuator ? osc : damp;
            }
        }
        double w = 2 * M_PI * freq, r[3] = {sin(w * t), cos(w * t), 1.0};
        double x = n < max && steps[n].actuator ? cur - bias : disp;
        for (int i = 0; i < 3; i++) {
            for (int k = 0; k < 3; k++)
                a.m[i][k] += r[i] * r[k];
            a.vf[i] += r[i] * force;
            a.vx[i] += r[i] * x;
        }
        a.ff += force * force;
        a.n += 1;
        wsum += 1;
    }
    FINISH();
#undef FINISH
    pclose(f);
    return wsum > 0 ? (n + 1 < max ? n + 1 : max) : -1;
}

/* The gap of effects.md: rms of |measured - predicted| / (sqrt(2) se). */
static double data_gap(const data_step *st, int n, const effect_set *eff)
{
    mount_params p = params_nominal();
    double sum = 0;
    for (int k = 0; k < n; k++) {
        mount_drive d = {st[k].bias, st[k].amp, 0};
        double complex pred =
            mount_response(&p, eff, st[k].actuator ? TEST_ACTUATOR : TEST_STIFFNESS, HZ(st[k].freq), &d);
        double r = cabs(st[k].h - pred) / st[k].se;
        sum += r * r / 2;
    }
    return sqrt(sum / n);
}

/* tests/data/ holds sweeps from a simulator written apart from the project
 * from the same contracts.  The nominal model explains the nominal file to
 * its noise (the README's gap 1.09), misses the eddy_lag file badly (234),
 * and explains that one too once eddy_lag with its hidden tau_e = 1.5 ms is
 * switched on: two readings of physics.md and effects.md agree. */
static void test_independent_simulator(void **st)
{
    (void)st;
    static data_step nom[400], eddy[400];
    int nn = load_steps("nominal.csv.gz", nom, 400), ne = load_steps("eddy_lag.csv.gz", eddy, 400);
    if (nn < 0 || ne < 0)
        fail_msg("cannot read tests/data (MOUNTLAB_TESTDATA=%s)",
                 getenv("MOUNTLAB_TESTDATA") ? getenv("MOUNTLAB_TESTDATA") : "unset");
    assert_int_equal(nn, 144); /* 9 runs of 16 steps */
    assert_int_equal(ne, 144);
    effect_set none = effects_none(), lag = effects_none();
    effects_enable(&lag, EFF_EDDY_LAG);
    lag.v[EFF_EDDY_LAG][0] = 0.0015;
    double g_nom = data_gap(nom, nn, &none), g_miss = data_gap(eddy, ne, &none), g_hit = data_gap(eddy, ne, &lag);
    print_message("gaps: nominal %.3f, eddy data nominal model %.1f, with eddy_lag %.3f\n", g_nom, g_miss, g_hit);
    if (!(g_nom < 1.5 && g_miss > 100 && g_hit < 1.5))
        fail_msg("gaps: nominal data %.3g (want ~1.09), eddy data with the nominal model %.3g (want ~234), "
                 "with eddy_lag 1.5 ms %.3g (want ~1)",
                 g_nom, g_miss, g_hit);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_passive_asymptotes),
        cmocka_unit_test(test_track_resonance),
        cmocka_unit_test(test_bare_plunger),
        cmocka_unit_test(test_equations_against_text),
        cmocka_unit_test(test_transmissibility_and_design),
        cmocka_unit_test(test_effect_sensor_delay),
        cmocka_unit_test(test_effect_fixture_compliance),
        cmocka_unit_test(test_effect_eddy_lag),
        cmocka_unit_test(test_effect_magnetic_stiffness),
        cmocka_unit_test(test_effect_rubber_viscoelastic),
        cmocka_unit_test(test_effect_square_law),
        cmocka_unit_test(test_effect_core_saturation),
        cmocka_unit_test(test_independent_simulator),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
