/*
 * test_ss.c - the state-space models (core/ss.c) against the closed forms of
 * mount.c, the zero-order-hold discretisation against a tight ODE
 * integration and the statics, and the conserved fluid volume.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_odeiv2.h>

#include "core/ss.h"

#define HZ(f) (I * 2 * M_PI * (f))

static double rel(double complex a, double complex b) { return cabs(a - b) / cabs(b); }

static void expect_close(double complex got, double complex want, double tol, const char *what, double f)
{
    double r = rel(got, want);
    if (!(r <= tol))
        fail_msg("%s at %g Hz: got %.12g%+.12gj, want %.12g%+.12gj (rel %.3g > %.3g)", what, f, creal(got),
                 cimag(got), creal(want), cimag(want), r, tol);
}

/* The state-space responses equal the closed forms to 1e-9 relative over
 * 0.1-1000 Hz: stiffness (eq. 4.23), actuator (eq. 4.24), tuning (4.18),
 * transmissibility (4.29-4.32, passive and with a current law), the plunger
 * in the mount, and the engine's own equation (4.17 as derived). */
static void test_freqresp_matches_closed_form(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ss_model mi, me;
    ss_mount_imposed(&p, &mi);
    ss_mount_engine(&p, &me);
    ml_err e = {0};
    double complex h = 0.4 - 0.3 * I, w = 2e-3 + 1e-3 * I;
    for (double f = 0.1; f <= 1000.0001; f *= 1.1) {
        double complex s = HZ(f), u[SS_INMAX], y[SS_OUTMAX];
        ss_mount_input(TEST_STIFFNESS, s, 0, u);
        assert_int_equal(ss_freqresp(&mi, s, u, y, &e), ML_OK);
        expect_close(y[SS_OUT_FT], mount_c_ftxe(&p, s), 1e-9, "stiffness", f);
        expect_close(y[1 + SS_M_XS], mount_xs_xe(&p, s), 1e-9, "X_s/X_e", f);
        ss_mount_input(TEST_ACTUATOR, s, 0, u);
        assert_int_equal(ss_freqresp(&mi, s, u, y, &e), ML_OK);
        expect_close(y[SS_OUT_FT], mount_c_ftis(&p, s), 1e-9, "actuator", f);
        expect_close(y[SS_M_OUT_ACCEL], s * s * mount_xs_is(&p, s) * 1e-3, 1e-9, "plunger accel", f);
        ss_mount_input(TEST_TUNING, s, h, u);
        assert_int_equal(ss_freqresp(&mi, s, u, y, &e), ML_OK);
        expect_close(y[SS_OUT_FT], mount_tuning(&p, s, h), 1e-9, "tuning", f);
        ss_mount_input(TEST_TRANSMISSIBILITY, s, 0, u);
        assert_int_equal(ss_freqresp(&me, s, u, y, &e), ML_OK);
        expect_close(y[SS_OUT_FT], mount_transmissibility(&p, s, 0), 1e-9, "transmissibility", f);
        expect_close(y[1 + SS_E_XE], 1.0 / mount_fe_xe(&p, s), 1e-9, "X_e/F_e", f);
        ss_mount_input(TEST_TRANSMISSIBILITY, s, w, u);
        assert_int_equal(ss_freqresp(&me, s, u, y, &e), ML_OK);
        expect_close(y[SS_OUT_FT], mount_transmissibility(&p, s, w), 1e-9, "active transmissibility", f);
        u[0] = 0;
        u[1] = 1;
        assert_int_equal(ss_freqresp(&me, s, u, y, &e), ML_OK);
        expect_close(y[1 + SS_E_XE], -mount_fe_is(&p, s) / mount_fe_xe(&p, s), 1e-9, "X_e/I_s", f);
    }
    double fr[3] = {1, 23, 400};
    double complex out[3];
    assert_int_equal(ss_mount_sweep(&p, TEST_STIFFNESS, fr, 3, NULL, out, &e), ML_OK);
    for (int k = 0; k < 3; k++)
        expect_close(out[k], mount_c_ftxe(&p, HZ(fr[k])), 1e-9, "ss_mount_sweep", fr[k]);
    assert_int_equal(ss_mount_sweep(&p, TEST_PLUNGER, fr, 3, NULL, out, &e), ML_EINVAL);
}

/* Balancing brings the 1-norm from ~3e9 down by orders of magnitude, and the
 * conserved volume C1 p1 + C2 p2 + A_r x_e - A_s x_s is a left null vector
 * of the engine model's A (its zero eigenvalue). */
static void test_balance_and_null_vector(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ss_model m;
    ss_mount_engine(&p, &m);
    double norm = 0;
    for (int k = 0; k < m.n; k++) {
        double c = 0;
        for (int i = 0; i < m.n; i++)
            c += fabs(m.a[i][k]);
        norm = fmax(norm, c);
    }
    assert_true(norm < 1e6);
    double wv[SS_E_N] = {0};
    wv[SS_E_XE] = p.A_r;
    wv[SS_E_P1] = p.C1;
    wv[SS_E_P2] = p.C2;
    wv[SS_E_XS] = -p.A_s;
    for (int k = 0; k < m.n; k++) { /* (w^T T) A_b = 0, relative to the terms' size */
        double sum = 0, mag = 0;
        for (int i = 0; i < m.n; i++) {
            double t = wv[i] * m.tx[i] * m.a[i][k];
            sum += t;
            mag += fabs(t);
        }
        assert_true(fabs(sum) <= 1e-14 * mag + 1e-300);
    }
}

typedef struct ode_ctx {
    const ss_model *m;
    const double *u;
} ode_ctx;

static int ode_rhs(double t, const double *x, double *dx, void *arg)
{
    (void)t;
    const ode_ctx *c = arg;
    for (int i = 0; i < c->m->n; i++) {
        double v = 0;
        for (int k = 0; k < c->m->n; k++)
            v += c->m->a[i][k] * x[k];
        for (int j = 0; j < c->m->nin; j++)
            v += c->m->b[i][j] * c->u[j];
        dx[i] = v;
    }
    return GSL_SUCCESS;
}

/* For a step input the ZOH recursion is exact at the samples: compare it with
 * an rk8pd integration at 1e-13 tolerance over many steps, for both models. */
static void check_step_vs_ode(const ss_model *m, const double *u, double dt, int nsteps)
{
    ml_err e = {0};
    ss_disc d;
    assert_int_equal(ss_c2d_zoh(m, dt, &d, &e), ML_OK);
    double x[SS_NMAX] = {0}, xo[SS_NMAX] = {0};
    double *uu = malloc(sizeof(double) * (size_t)m->nin * (size_t)nsteps);
    double *yy = malloc(sizeof(double) * (size_t)m->nout * (size_t)nsteps);
    for (int k = 0; k < nsteps; k++)
        for (int j = 0; j < m->nin; j++)
            uu[k * m->nin + j] = u[j];
    ss_sim_run(&d, x, uu, yy, m->nout, (size_t)nsteps);
    ode_ctx c = {m, u};
    gsl_odeiv2_system sys = {ode_rhs, NULL, (size_t)m->n, &c};
    gsl_odeiv2_driver *drv = gsl_odeiv2_driver_alloc_y_new(&sys, gsl_odeiv2_step_rk8pd, dt / 10, 1e-14, 1e-13);
    double t = 0;
    assert_int_equal(gsl_odeiv2_driver_apply(drv, &t, nsteps * dt, xo), GSL_SUCCESS);
    gsl_odeiv2_driver_free(drv);
    double scale = 0, err = 0;
    for (int i = 0; i < m->n; i++) {
        scale = fmax(scale, fabs(xo[i]));
        err = fmax(err, fabs(x[i] - xo[i]));
    }
    if (!(err <= 1e-10 * scale))
        fail_msg("ZOH after %d steps of %g s: state off by %g of %g", nsteps, dt, err, scale);
    free(uu);
    free(yy);
}

static void test_zoh_step_vs_ode(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ss_model mi, me;
    ss_mount_imposed(&p, &mi);
    ss_mount_engine(&p, &me);
    double ui[3] = {0, 0, 0.5}, ue[2] = {10, 0}, ue2[2] = {0, 0.3};
    check_step_vs_ode(&mi, ui, 1e-4, 3000);
    check_step_vs_ode(&me, ue, 1e-4, 3000);
    check_step_vs_ode(&me, ue2, 2e-3, 200);
}

/* A coil step on the imposed model settles to physics.md's statics: p1 = p2,
 * (C1 + C2) p = A_s x_s, k_s x_s = -G_s i - A_s p, F_T = -A_r p + k_s x_s + G_s i;
 * and the conserved volume stays zero along the way. */
static void test_zoh_statics(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ss_model m;
    ss_mount_imposed(&p, &m);
    ml_err e = {0};
    ss_disc d;
    double dt = 5e-4;
    int n = 8000; /* 4 s: the slowest mode decays by ~e^-60 */
    assert_int_equal(ss_c2d_zoh(&m, dt, &d, &e), ML_OK);
    double i0 = 0.8, x[SS_NMAX] = {0};
    double *u = calloc((size_t)n * 3, sizeof(double)), *y = malloc(sizeof(double) * (size_t)n * (size_t)m.nout);
    for (int k = 0; k < n; k++)
        u[k * 3 + SS_M_IN_I] = i0;
    ss_sim_run(&d, x, u, y, m.nout, (size_t)n);
    double xs = -p.G_s * i0 / (p.k_s + p.A_s * p.A_s / (p.C1 + p.C2));
    double pr = p.A_s * xs / (p.C1 + p.C2);
    double ft = -p.A_r * pr + p.k_s * xs + p.G_s * i0;
    const double *yl = y + (size_t)(n - 1) * (size_t)m.nout;
    assert_true(fabs(yl[SS_OUT_FT] - ft) < 1e-9 * fabs(ft));
    assert_true(fabs(yl[1 + SS_M_XS] - xs) < 1e-9 * fabs(xs));
    assert_true(fabs(yl[1 + SS_M_P1] - pr) < 1e-9 * fabs(pr));
    for (int k = 0; k < n; k += 97) {
        const double *yk = y + (size_t)k * (size_t)m.nout;
        double vol = p.C1 * yk[1 + SS_M_P1] + p.C2 * yk[1 + SS_M_P2] - p.A_s * yk[1 + SS_M_XS];
        assert_true(fabs(vol) < 1e-10 * p.A_s * fabs(xs));
    }
    free(u);
    free(y);
}

/* exp(A 2dt) = exp(A dt)^2 to rounding, normwise in the balanced
 * coordinates: the exponential is consistent across step sizes (an
 * unbalanced one drifts by ~1e-5 of the norm, physics.md). */
static void test_zoh_semigroup(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ss_model m;
    ss_mount_engine(&p, &m);
    ml_err e = {0};
    ss_disc d1, d2;
    assert_int_equal(ss_c2d_zoh(&m, 1e-4, &d1, &e), ML_OK);
    assert_int_equal(ss_c2d_zoh(&m, 2e-4, &d2, &e), ML_OK);
    double norm = 0, err = 0;
    for (int i = 0; i < m.n; i++)
        for (int k = 0; k < m.n; k++) {
            double v = 0;
            for (int j = 0; j < m.n; j++)
                v += d1.ad[i][j] * d1.ad[j][k];
            err = fmax(err, fabs(v - d2.ad[i][k]));
            norm = fmax(norm, fabs(d2.ad[i][k]));
        }
    if (!(err <= 1e-13 * norm))
        fail_msg("Ad(2dt) - Ad(dt)^2 = %g of a norm %g", err, norm);
    assert_int_equal(ss_c2d_zoh(&m, 0, &d1, &e), ML_EINVAL);
}

/* The vectorised loop computes the textbook recursion x <- Ad x + Bd u,
 * y = C x + D u (both mount models, all outputs, a rich input), and a
 * model of another size takes the generic path with the same result. */
static void check_loop(const ss_disc *d, int nsteps)
{
    size_t ny = (size_t)(nsteps * d->nout);
    double *u = malloc(sizeof(double) * (size_t)(nsteps * d->nin)), *y = malloc(sizeof(double) * ny),
           *yr = malloc(sizeof(double) * ny);
    for (int k = 0; k < nsteps * d->nin; k++)
        u[k] = sin(0.37 * k) + 0.2 * cos(1.91 * k);
    double x[SS_NMAX] = {0}, xr[SS_NMAX] = {0};
    ss_sim_run(d, x, u, y, d->nout, (size_t)nsteps);
    for (int k = 0; k < nsteps; k++) {
        const double *uk = u + k * d->nin;
        for (int o = 0; o < d->nout; o++) {
            double v = 0;
            for (int i = 0; i < d->n; i++)
                v += d->c[o][i] * xr[i];
            for (int j = 0; j < d->nin; j++)
                v += d->d[o][j] * uk[j];
            yr[k * d->nout + o] = v;
        }
        double xn[SS_NMAX];
        for (int i = 0; i < d->n; i++) {
            double v = 0;
            for (int j = 0; j < d->n; j++)
                v += d->ad[i][j] * xr[j];
            for (int j = 0; j < d->nin; j++)
                v += d->bd[i][j] * uk[j];
            xn[i] = v;
        }
        memcpy(xr, xn, sizeof xn);
    }
    /* the same to rounding, normwise per output over the run (summation
     * order differs, and slow modes carry rounding along) */
    for (int o = 0; o < d->nout; o++) {
        double scale = 0, err = 0;
        for (int k = 0; k < nsteps; k++) {
            scale = fmax(scale, fabs(yr[k * d->nout + o]));
            err = fmax(err, fabs(y[k * d->nout + o] - yr[k * d->nout + o]));
        }
        if (!(err <= 1e-11 * scale))
            fail_msg("n=%d output %d: loop and recursion differ by %g of %g", d->n, o, err, scale);
    }
    free(u);
    free(y);
    free(yr);
}

static void test_loop_matches_recursion(void **st)
{
    (void)st;
    mount_params p = params_nominal();
    ss_model me, mi, m3;
    ml_err e = {0};
    ss_disc d;
    ss_mount_engine(&p, &me);
    ss_mount_imposed(&p, &mi);
    assert_int_equal(ss_c2d_zoh(&me, 1e-4, &d, &e), ML_OK);
    check_loop(&d, 2000);
    assert_int_equal(ss_c2d_zoh(&mi, 1e-4, &d, &e), ML_OK);
    check_loop(&d, 2000);
    /* a damped 3-state chain, built by hand: the generic path */
    memset(&m3, 0, sizeof m3);
    m3.n = 3, m3.nin = 1, m3.nout = 2;
    double a3[3][3] = {{-1, 2, 0}, {-2, -1, 1}, {0, -3, -5}};
    for (int i = 0; i < 3; i++) {
        for (int k = 0; k < 3; k++)
            m3.a[i][k] = a3[i][k];
        m3.tx[i] = 1;
    }
    m3.b[2][0] = 1;
    m3.c[0][0] = 1, m3.c[1][2] = 1, m3.d[1][0] = 0.5;
    ss_balance(&m3);
    assert_int_equal(ss_c2d_zoh(&m3, 0.01, &d, &e), ML_OK);
    check_loop(&d, 500);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_freqresp_matches_closed_form),
        cmocka_unit_test(test_balance_and_null_vector),
        cmocka_unit_test(test_zoh_step_vs_ode),
        cmocka_unit_test(test_zoh_statics),
        cmocka_unit_test(test_zoh_semigroup),
        cmocka_unit_test(test_loop_matches_recursion),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
