/*
 * ss.c - the mount's state-space models, their frequency response, their
 * exact zero-order-hold discretisation and the linear simulation loop.
 */
#include "core/ss.h"

#include <math.h>
#include <string.h>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_linalg.h>
#include <gsl/gsl_matrix.h>

/* --- models --------------------------------------------------------------- */

void ss_mount_engine(const mount_params *p, ss_model *m)
{
    memset(m, 0, sizeof *m);
    m->n = SS_E_N;
    m->nin = 2;
    m->nout = 1 + SS_E_N;
    double(*a)[SS_NMAX] = m->a;
    a[SS_E_XE][SS_E_VE] = 1;
    a[SS_E_VE][SS_E_XE] = -p->K_r / p->M_e;
    a[SS_E_VE][SS_E_VE] = -p->B_r / p->M_e;
    a[SS_E_VE][SS_E_P1] = p->A_r / p->M_e;
    a[SS_E_P1][SS_E_VE] = -p->A_r / p->C1;
    a[SS_E_P1][SS_E_VS] = p->A_s / p->C1;
    a[SS_E_P1][SS_E_Q] = -1 / p->C1;
    a[SS_E_P2][SS_E_Q] = 1 / p->C2;
    a[SS_E_XS][SS_E_VS] = 1;
    a[SS_E_VS][SS_E_P1] = -p->A_s / p->m_s;
    a[SS_E_VS][SS_E_XS] = -p->k_s / p->m_s;
    a[SS_E_VS][SS_E_VS] = -p->b_s / p->m_s;
    a[SS_E_Q][SS_E_P1] = 1 / p->I_i;
    a[SS_E_Q][SS_E_P2] = -1 / p->I_i;
    a[SS_E_Q][SS_E_Q] = -p->R_i / p->I_i;
    m->b[SS_E_VE][SS_E_IN_FE] = 1 / p->M_e;
    m->b[SS_E_VS][SS_E_IN_I] = -p->G_s / p->m_s; /* F_mag = -G_s*i: on the plunger only (not eq. 4.2) */
    double *ft = m->c[SS_OUT_FT];
    ft[SS_E_XE] = p->K_r;
    ft[SS_E_VE] = p->B_r;
    ft[SS_E_P1] = -p->A_r;
    ft[SS_E_XS] = p->k_s;
    ft[SS_E_VS] = p->b_s;
    m->d[SS_OUT_FT][SS_E_IN_I] = p->G_s;
    for (int k = 0; k < SS_E_N; k++) {
        m->c[1 + k][k] = 1;
        m->tx[k] = 1;
    }
    ss_balance(m);
}

void ss_mount_imposed(const mount_params *p, ss_model *m)
{
    memset(m, 0, sizeof *m);
    m->n = SS_M_N;
    m->nin = 3;
    m->nout = 2 + SS_M_N;
    double(*a)[SS_NMAX] = m->a;
    a[SS_M_P1][SS_M_VS] = p->A_s / p->C1;
    a[SS_M_P1][SS_M_Q] = -1 / p->C1;
    a[SS_M_P2][SS_M_Q] = 1 / p->C2;
    a[SS_M_XS][SS_M_VS] = 1;
    a[SS_M_VS][SS_M_P1] = -p->A_s / p->m_s;
    a[SS_M_VS][SS_M_XS] = -p->k_s / p->m_s;
    a[SS_M_VS][SS_M_VS] = -p->b_s / p->m_s;
    a[SS_M_Q][SS_M_P1] = 1 / p->I_i;
    a[SS_M_Q][SS_M_P2] = -1 / p->I_i;
    a[SS_M_Q][SS_M_Q] = -p->R_i / p->I_i;
    m->b[SS_M_P1][SS_M_IN_VE] = -p->A_r / p->C1;
    m->b[SS_M_VS][SS_M_IN_I] = -p->G_s / p->m_s;
    double *ft = m->c[SS_OUT_FT];
    ft[SS_M_P1] = -p->A_r;
    ft[SS_M_XS] = p->k_s;
    ft[SS_M_VS] = p->b_s;
    m->d[SS_OUT_FT][SS_M_IN_XE] = p->K_r;
    m->d[SS_OUT_FT][SS_M_IN_VE] = p->B_r;
    m->d[SS_OUT_FT][SS_M_IN_I] = p->G_s;
    for (int k = 0; k < SS_M_N; k++) {
        m->c[1 + k][k] = 1;
        m->tx[k] = 1;
    }
    /* plunger acceleration in m/s^2: the v_s row of A and B, times 1e-3 */
    for (int k = 0; k < SS_M_N; k++)
        m->c[SS_M_OUT_ACCEL][k] = 1e-3 * a[SS_M_VS][k];
    m->d[SS_M_OUT_ACCEL][SS_M_IN_I] = 1e-3 * m->b[SS_M_VS][SS_M_IN_I];
    ss_balance(m);
}

void ss_balance(ss_model *m)
{
    int n = m->n;
    if (n == 0)
        return;
    gsl_matrix *a = gsl_matrix_alloc((size_t)n, (size_t)n);
    gsl_vector *dv = gsl_vector_alloc((size_t)n);
    if (!a || !dv) { /* leave the model unbalanced: correct, merely less accurate */
        gsl_matrix_free(a);
        gsl_vector_free(dv);
        return;
    }
    for (int i = 0; i < n; i++)
        for (int k = 0; k < n; k++)
            gsl_matrix_set(a, (size_t)i, (size_t)k, m->a[i][k]);
    gsl_linalg_balance_matrix(a, dv);
    for (int i = 0; i < n; i++) {
        double di = gsl_vector_get(dv, (size_t)i);
        for (int k = 0; k < n; k++)
            m->a[i][k] = gsl_matrix_get(a, (size_t)i, (size_t)k);
        for (int j = 0; j < m->nin; j++)
            m->b[i][j] /= di;
        for (int o = 0; o < m->nout; o++)
            m->c[o][i] *= di;
        m->tx[i] *= di;
    }
    gsl_matrix_free(a);
    gsl_vector_free(dv);
}

/* --- frequency response ------------------------------------------------------ */

ml_status ss_freqresp(const ss_model *m, double complex s, const double complex *u, double complex *y, ml_err *e)
{
    int n = m->n;
    double complex g[SS_NMAX][SS_NMAX + 1], x[SS_NMAX];
    for (int i = 0; i < n; i++) {
        for (int k = 0; k < n; k++)
            g[i][k] = (i == k ? s : 0.0) - m->a[i][k];
        double complex r = 0;
        for (int j = 0; j < m->nin; j++)
            r += m->b[i][j] * u[j];
        g[i][n] = r;
    }
    for (int col = 0; col < n; col++) {
        int piv = col;
        for (int i = col + 1; i < n; i++)
            if (cabs(g[i][col]) > cabs(g[piv][col]))
                piv = i;
        if (g[piv][col] == 0)
            return ml_err_set(e, ML_ENUMERIC, "state space: sI - A is singular at s = %g%+gj", creal(s), cimag(s));
        if (piv != col)
            for (int k = col; k <= n; k++) {
                double complex t = g[col][k];
                g[col][k] = g[piv][k];
                g[piv][k] = t;
            }
        for (int i = col + 1; i < n; i++) {
            double complex f = g[i][col] / g[col][col];
            for (int k = col; k <= n; k++)
                g[i][k] -= f * g[col][k];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double complex v = g[i][n];
        for (int k = i + 1; k < n; k++)
            v -= g[i][k] * x[k];
        x[i] = v / g[i][i];
    }
    for (int o = 0; o < m->nout; o++) {
        double complex v = 0;
        for (int k = 0; k < n; k++)
            v += m->c[o][k] * x[k];
        for (int j = 0; j < m->nin; j++)
            v += m->d[o][j] * u[j];
        y[o] = v;
    }
    return ML_OK;
}

int ss_mount_input(mount_test t, double complex s, double complex h, double complex *u)
{
    switch (t) {
    case TEST_STIFFNESS:
        h = 0;
        /* fall through */
    case TEST_TUNING:
        u[SS_M_IN_XE] = 1;
        u[SS_M_IN_VE] = s;
        u[SS_M_IN_I] = h;
        return 0;
    case TEST_ACTUATOR:
        u[SS_M_IN_XE] = u[SS_M_IN_VE] = 0;
        u[SS_M_IN_I] = 1;
        return 0;
    case TEST_TRANSMISSIBILITY:
        u[SS_E_IN_FE] = 1;
        u[SS_E_IN_I] = h;
        return 0;
    default:
        return -1;
    }
}

ml_status ss_mount_sweep(const mount_params *p, mount_test t, const double *freq_hz, size_t n,
                         const double complex *h, double complex *out, ml_err *e)
{
    ss_model m;
    if (t == TEST_TRANSMISSIBILITY)
        ss_mount_engine(p, &m);
    else
        ss_mount_imposed(p, &m);
    for (size_t k = 0; k < n; k++) {
        double complex s = I * 2 * M_PI * freq_hz[k], u[SS_INMAX], y[SS_OUTMAX];
        if (ss_mount_input(t, s, h ? h[k] : 0.0, u) != 0)
            return ml_err_set(e, ML_EINVAL, "state space: the %s test has no state-space model here",
                              mount_test_name(t));
        ml_status st = ss_freqresp(&m, s, u, y, e);
        if (st != ML_OK)
            return st;
        out[k] = y[SS_OUT_FT];
    }
    return ML_OK;
}

/* --- zero-order hold ---------------------------------------------------------- */

static double pow2_near(double v) { return v > 0 && isfinite(v) ? ldexp(1.0, (int)lround(log2(v))) : 1.0; }

ml_status ss_c2d_zoh(const ss_model *m, double dt, ss_disc *out, ml_err *e)
{
    if (!(dt > 0) || !isfinite(dt))
        return ml_err_set(e, ML_EINVAL, "zero-order hold: step %g s is not positive", dt);
    int n = m->n, nin = m->nin, na = n + nin;
    ss_disc d;
    memset(&d, 0, sizeof d);
    d.n = n;
    d.nin = nin;
    d.nout = m->nout;
    d.dt = dt;
    memcpy(d.c, m->c, sizeof d.c);
    memcpy(d.d, m->d, sizeof d.d);
    memcpy(d.tx, m->tx, sizeof d.tx);
    /* Input columns scaled to A's size, so that neither block dominates
     * the augmented matrix's norm (powers of two: exact). */
    double anorm = 0, gs[SS_INMAX];
    for (int i = 0; i < n; i++)
        for (int k = 0; k < n; k++)
            anorm = fmax(anorm, fabs(m->a[i][k]));
    for (int j = 0; j < nin; j++) {
        double bn = 0;
        for (int i = 0; i < n; i++)
            bn = fmax(bn, fabs(m->b[i][j]));
        gs[j] = bn > 0 ? pow2_near(anorm / bn) : 1.0;
    }
    gsl_matrix *ma = gsl_matrix_calloc((size_t)na, (size_t)na), *ea = gsl_matrix_alloc((size_t)na, (size_t)na);
    gsl_vector *dv = gsl_vector_alloc((size_t)na);
    if (!ma || !ea || !dv) {
        gsl_matrix_free(ma);
        gsl_matrix_free(ea);
        gsl_vector_free(dv);
        return ml_err_set(e, ML_ENOMEM, "zero-order hold: no memory for the %dx%d exponential", na, na);
    }
    for (int i = 0; i < n; i++) {
        for (int k = 0; k < n; k++)
            gsl_matrix_set(ma, (size_t)i, (size_t)k, m->a[i][k] * dt);
        for (int j = 0; j < nin; j++)
            gsl_matrix_set(ma, (size_t)i, (size_t)(n + j), m->b[i][j] * gs[j] * dt);
    }
    /* balance the augmented matrix too (the input rows are zero: left alone) */
    gsl_linalg_balance_matrix(ma, dv);
    int st = gsl_linalg_exponential_ss(ma, ea, GSL_PREC_DOUBLE);
    if (st != GSL_SUCCESS) {
        gsl_matrix_free(ma);
        gsl_matrix_free(ea);
        gsl_vector_free(dv);
        return ml_err_set(e, ML_ENUMERIC, "zero-order hold: matrix exponential failed (%s)", gsl_strerror(st));
    }
    for (int i = 0; i < n; i++) {
        double di = gsl_vector_get(dv, (size_t)i);
        for (int k = 0; k < n; k++)
            d.ad[i][k] = gsl_matrix_get(ea, (size_t)i, (size_t)k) * di / gsl_vector_get(dv, (size_t)k);
        for (int j = 0; j < nin; j++)
            d.bd[i][j] =
                gsl_matrix_get(ea, (size_t)i, (size_t)(n + j)) * di / gsl_vector_get(dv, (size_t)(n + j)) / gs[j];
    }
    gsl_matrix_free(ma);
    gsl_matrix_free(ea);
    gsl_vector_free(dv);
    for (int i = 0; i < n * n; i++)
        if (!isfinite(d.ad[i / n][i % n]))
            return ml_err_set(e, ML_ENUMERIC, "zero-order hold: the exponential is not finite");
    *out = d;
    return ML_OK;
}

/* --- the linear loop ------------------------------------------------------------ */

/* One body, instantiated with compile-time sizes for the two mount models so
 * the inner products unroll; a generic instance serves the rest.  The
 * matrices are copied to the stack first: y may not alias them then, so
 * they stay in registers instead of being reloaded after every store. */
static inline __attribute__((always_inline)) void run_body(const ss_disc *d, double *x0, const double *restrict u,
                                                           double *restrict y, int nout, size_t nsteps, int n,
                                                           int nin)
{
    double ad[SS_NMAX][SS_NMAX], bd[SS_NMAX][SS_INMAX], c[SS_OUTMAX][SS_NMAX], dd[SS_OUTMAX][SS_INMAX];
    memcpy(ad, d->ad, sizeof ad);
    memcpy(bd, d->bd, sizeof bd);
    memcpy(c, d->c, sizeof c);
    memcpy(dd, d->d, sizeof dd);
    double x[SS_NMAX], xn[SS_NMAX];
    for (int i = 0; i < n; i++)
        x[i] = x0[i];
    for (size_t k = 0; k < nsteps; k++) {
        const double *uk = u + k * (size_t)nin;
        double *yk = y + k * (size_t)nout;
        for (int o = 0; o < nout; o++) {
            double v = 0;
            for (int i = 0; i < n; i++)
                v += c[o][i] * x[i];
            for (int j = 0; j < nin; j++)
                v += dd[o][j] * uk[j];
            yk[o] = v;
        }
        /* column form, xn += Ad[:, j] x[j]: n independent accumulators */
        for (int i = 0; i < n; i++) {
            double v = 0;
            for (int j = 0; j < nin; j++)
                v += bd[i][j] * uk[j];
            xn[i] = v;
        }
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++)
                xn[i] += ad[i][j] * x[j];
        for (int i = 0; i < n; i++)
            x[i] = xn[i];
    }
    for (int i = 0; i < n; i++)
        x0[i] = x[i];
}

/* The mount models' loop: Ad stored by columns padded to SS_NMAX and
 * processed two rows at a time with GCC/Clang vector extensions (SSE2 on any
 * x86-64, NEON on arm64), the column sum split in two chains (even and odd
 * columns) to halve the step's dependency chain. */
typedef double v2d __attribute__((vector_size(16)));

static inline __attribute__((always_inline)) void run_vec_t(const ss_disc *d, double *x0, const double *restrict u,
                                                            double *restrict y, int nout, size_t nsteps,
                                                            const int N, const int NIN)
{
    enum { NVMAX = SS_NMAX / 2 };
    const int NV = (N + 1) / 2;
    v2d acol[SS_NMAX][NVMAX], bcol[SS_INMAX][NVMAX];
    double c[SS_OUTMAX][SS_NMAX], dd[SS_OUTMAX][SS_INMAX];
    memset(acol, 0, sizeof acol);
    memset(bcol, 0, sizeof bcol);
    for (int j = 0; j < N; j++)
        for (int i = 0; i < N; i++)
            acol[j][i / 2][i % 2] = d->ad[i][j];
    for (int j = 0; j < NIN; j++)
        for (int i = 0; i < N; i++)
            bcol[j][i / 2][i % 2] = d->bd[i][j];
    memcpy(c, d->c, sizeof c);
    memcpy(dd, d->d, sizeof dd);
    v2d x[NVMAX];
    for (int q = 0; q < NVMAX; q++)
        x[q] = (v2d){0, 0};
    for (int i = 0; i < N; i++)
        x[i / 2][i % 2] = x0[i];
    for (size_t k = 0; k < nsteps; k++) {
        const double *uk = u + k * (size_t)NIN;
        double *yk = y + k * (size_t)nout;
        double xs[SS_NMAX];
        for (int i = 0; i < N; i++)
            xs[i] = x[i / 2][i % 2];
        for (int o = 0; o < nout; o++) {
            double v0 = 0, v1 = 0;
            for (int i = 0; i < N; i += 2) {
                v0 += c[o][i] * xs[i];
                if (i + 1 < N)
                    v1 += c[o][i + 1] * xs[i + 1];
            }
            for (int j = 0; j < NIN; j++)
                v0 += dd[o][j] * uk[j];
            yk[o] = v0 + v1;
        }
        /* x' = Ad x + Bd u by columns, in two independent chains */
        v2d e[NVMAX], f[NVMAX];
        for (int q = 0; q < NV; q++) {
            e[q] = bcol[0][q] * uk[0];
            f[q] = NIN > 1 ? bcol[1][q] * uk[1] : (v2d){0, 0};
            if (NIN > 2)
                e[q] += bcol[2][q] * uk[2];
        }
        for (int j = 0; j < N; j += 2)
            for (int q = 0; q < NV; q++) {
                e[q] += acol[j][q] * xs[j];
                if (j + 1 < N)
                    f[q] += acol[j + 1][q] * xs[j + 1];
            }
        for (int q = 0; q < NV; q++)
            x[q] = e[q] + f[q];
    }
    for (int i = 0; i < N; i++)
        x0[i] = x[i / 2][i % 2];
}

/* The mount models' loop: Ad stored by columns and processed two rows at a
 * time with GCC/Clang vector extensions (SSE2 on any x86-64, NEON on arm64),
 * the column sum split in two chains (even and odd columns) to halve the
 * step's dependency chain; sizes fixed at compile time for the two mount
 * models so everything unrolls into registers. */
static void run_7_2(const ss_disc *d, double *x, const double *u, double *y, int nout, size_t nsteps)
{
    run_vec_t(d, x, u, y, nout, nsteps, 7, 2);
}

static void run_5_3(const ss_disc *d, double *x, const double *u, double *y, int nout, size_t nsteps)
{
    run_vec_t(d, x, u, y, nout, nsteps, 5, 3);
}

void ss_sim_run(const ss_disc *d, double *x, const double *u, double *y, int nout_used, size_t nsteps)
{
    if (nout_used > d->nout)
        nout_used = d->nout;
    if (d->n == 7 && d->nin == 2)
        run_7_2(d, x, u, y, nout_used, nsteps);
    else if (d->n == 5 && d->nin == 3)
        run_5_3(d, x, u, y, nout_used, nsteps);
    else
        run_body(d, x, u, y, nout_used, nsteps, d->n, d->nin);
}
