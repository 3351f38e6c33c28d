/*
 * identify.c - weighted nonlinear least squares of the closed forms on sweeps.
 *
 * The workload: `mountlab identify` on a session (a few dozen to a few
 * hundred steps) and the bench's 60-step passive fit, which must beat
 * scipy.optimize.least_squares by a wide margin.  So the model and its
 * Jacobian are evaluated analytically in one pass (identify_model), the
 * residual evaluation caches the Jacobian for GSL's df call at the same
 * point, and the only allocation is GSL's workspace.
 *
 * Why log-parameters: the parameters span 18 decades in project units (I_i
 * ~ 3e-10, C2 ~ 2e7), and a relative step is what the physics means;
 * d r / d ln p = p * d r / d p makes the Jacobian's columns comparable, so
 * its singular values speak about identifiability directly.
 */
#include "core/identify.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_blas.h>
#include <gsl/gsl_cdf.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_linalg.h>
#include <gsl/gsl_matrix.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>

#include "core/rng.h"

/* params_table indices of the fields the closed forms use. */
typedef struct pix {
    int K_r, B_r, A_r, C1, C2, I_i, R_i, A_s, m_s, m_s_bare, k_s, b_s, G_s;
} pix;

static int pindex(size_t off)
{
    for (int i = 0; i < PARAM_COUNT; i++)
        if (params_table[i].offset == off)
            return i;
    return -1; /* unreachable: every field has a row */
}

static pix pix_get(void)
{
#define X(f) .f = pindex(offsetof(mount_params, f))
    pix x = {X(K_r), X(B_r), X(A_r),      X(C1),  X(C2),  X(I_i), X(R_i),
             X(A_s), X(m_s), X(m_s_bare), X(k_s), X(b_s), X(G_s)};
#undef X
    return x;
}

/* 1/z without the C library's Annex G division (__divdc3), which costs as
 * much as the rest of the model: the values here are never near the range
 * limits that the careful division guards against. */
static inline double complex cinv(double complex z)
{
    const double a = creal(z), b = cimag(z), r = 1.0 / (a * a + b * b);
    return CMPLX(a * r, -b * r);
}

/* Psi of eq. 4.8 and its derivatives by C1, C2, I_i, R_i. */
typedef struct psi_d {
    double complex v, dC1, dC2, dI, dR;
} psi_d;

static psi_d psi_eval(const mount_params *p, double complex s)
{
    const double complex D = p->I_i * p->C2 * s * s + p->R_i * p->C2 * s + 1.0;
    const double complex M = p->C2 + p->C1 * D;
    const double complex iM = cinv(M), iM2 = iM * iM;
    psi_d q;
    q.v = D * iM;
    q.dC1 = -q.v * q.v;
    q.dC2 = -iM2; /* explicit -D/M^2 plus C2/M^2 * dD/dC2 = (I s^2 + R s) C2/M^2 */
    q.dI = p->C2 * p->C2 * s * s * iM2;
    q.dR = p->C2 * p->C2 * s * iM2;
    return q;
}

/* d model = dpsi_coef * d psi: spread over the four hydraulic parameters. */
static void psi_chain(const pix *x, const psi_d *q, double complex c, double complex *d)
{
    d[x->C1] += c * q->dC1;
    d[x->C2] += c * q->dC2;
    d[x->I_i] += c * q->dI;
    d[x->R_i] += c * q->dR;
}

static double complex model_eval(const pix *x, mount_test test, const mount_params *p, double w, double complex *d)
{
    const double complex s = I * w;
    if (d)
        for (int i = 0; i < PARAM_COUNT; i++)
            d[i] = 0;
    if (test == TEST_PLUNGER) { /* eq. 3.19, bare plunger, (m/s^2)/A */
        const double complex iden = cinv(p->m_s_bare * s * s + p->b_s * s + p->k_s);
        const double complex v = -s * s * p->G_s * iden * 1e-3;
        if (d) {
            d[x->G_s] = v / p->G_s;
            d[x->m_s_bare] = -v * s * s * iden;
            d[x->b_s] = -v * s * iden;
            d[x->k_s] = -v * iden;
        }
        return v;
    }
    const psi_d q = psi_eval(p, s);
    const double ar = p->A_r, as = p->A_s;
    if (test == TEST_PASSIVE) { /* eq. 2.13 */
        if (d) {
            d[x->K_r] = 1.0;
            d[x->B_r] = s;
            d[x->A_r] = 2.0 * ar * q.v;
            psi_chain(x, &q, ar * ar, d);
        }
        return p->K_r + p->B_r * s + ar * ar * q.v;
    }
    const double complex qk = p->k_s + p->b_s * s; /* plunger spring and damper */
    const double complex dp = p->m_s * s * s + qk + as * as * q.v;
    const double complex idp = cinv(dp);
    if (test == TEST_ACTUATOR) { /* eq. 4.24: F/I = G_s (1 + (A_r A_s Psi - q)/dp) */
        const double complex u = ar * as * q.v - qk;
        const double complex v = p->G_s * (1.0 + u * idp);
        if (d) {
            const double complex dk = p->G_s * (-idp - u * idp * idp);
            d[x->G_s] = v / p->G_s;
            d[x->k_s] = dk;
            d[x->b_s] = s * dk;
            d[x->m_s] = -p->G_s * u * s * s * idp * idp;
            d[x->A_r] = p->G_s * as * q.v * idp;
            d[x->A_s] = p->G_s * (ar * q.v * idp - u * 2.0 * as * q.v * idp * idp);
            psi_chain(x, &q, p->G_s * (ar * as * idp - u * as * as * idp * idp), d);
        }
        return v;
    }
    /* eq. 4.23 (stiffness; tuning's passive part): F/X = zr + A_r^2 Psi + N/dp */
    const double complex nn = qk * as * ar * q.v - as * as * ar * ar * q.v * q.v;
    const double complex v = p->K_r + p->B_r * s + ar * ar * q.v + nn * idp;
    if (d) {
        const double complex dk = as * ar * q.v * idp - nn * idp * idp;
        d[x->K_r] = 1.0;
        d[x->B_r] = s;
        d[x->k_s] = dk;
        d[x->b_s] = s * dk;
        d[x->m_s] = -nn * s * s * idp * idp;
        d[x->A_r] = 2.0 * ar * q.v + (qk * as * q.v - 2.0 * as * as * ar * q.v * q.v) * idp;
        d[x->A_s] = (qk * ar * q.v - 2.0 * as * ar * ar * q.v * q.v) * idp - nn * 2.0 * as * q.v * idp * idp;
        const double complex dpsi =
            ar * ar + (qk * as * ar - 2.0 * as * as * ar * ar * q.v) * idp - nn * as * as * idp * idp;
        psi_chain(x, &q, dpsi, d);
    }
    return v;
}

double complex identify_model(mount_test test, const mount_params *p, double freq_hz,
                              double complex dmodel[PARAM_COUNT])
{
    const pix x = pix_get();
    return model_eval(&x, test, p, 2.0 * M_PI * freq_hz, dmodel);
}

int identify_uses(identify_what what, mount_test test)
{
    const int pas = test == TEST_STIFFNESS || test == TEST_PASSIVE;
    const int sol = test == TEST_ACTUATOR || test == TEST_PLUNGER;
    return what == IDENTIFY_PASSIVE ? pas : what == IDENTIFY_SOLENOID ? sol : pas || sol;
}

/* ---- the fit ------------------------------------------------------------ */

typedef struct fitctx {
    const identify_point *pts;
    const size_t *use; /* indices of the points of this problem */
    size_t n;          /* points used */
    pix x;
    mount_params p; /* current parameters (free ones overwritten from x) */
    int nfree;
    int fidx[PARAM_COUNT];
    /* Jacobian cache: df at the x of the last f */
    double xc[PARAM_COUNT];
    int have_j;
    gsl_matrix *jc;
} fitctx;

static void ctx_set(fitctx *c, const gsl_vector *xv)
{
    for (int k = 0; k < c->nfree; k++)
        params_set(&c->p, c->fidx[k], exp(gsl_vector_get(xv, (size_t)k)));
}

static int fit_f(const gsl_vector *xv, void *data, gsl_vector *f)
{
    fitctx *c = data;
    ctx_set(c, xv);
    double complex d[PARAM_COUNT];
    double pv[PARAM_COUNT];
    for (int k = 0; k < c->nfree; k++)
        pv[k] = params_get(&c->p, c->fidx[k]);
    /* Straight to the arrays: this loop is the fit's inner loop. */
    double *fv = f->data, *jm = c->jc->data;
    const size_t fs = f->stride, tda = c->jc->tda;
    int finite = 1;
    for (size_t i = 0; i < c->n; i++) {
        const identify_point *pt = &c->pts[c->use[i]];
        const double w = 1.0 / pt->se;
        const double complex m = model_eval(&c->x, pt->test, &c->p, 2.0 * M_PI * pt->freq_hz, d);
        const double complex r = (m - pt->h) * w;
        fv[2 * i * fs] = creal(r);
        fv[(2 * i + 1) * fs] = cimag(r);
        finite &= isfinite(creal(r)) && isfinite(cimag(r));
        double *j0 = jm + 2 * i * tda, *j1 = j0 + tda;
        for (int k = 0; k < c->nfree; k++) {
            const double complex g = d[c->fidx[k]] * (pv[k] * w);
            j0[k] = creal(g);
            j1[k] = cimag(g);
        }
    }
    for (int k = 0; k < c->nfree; k++)
        c->xc[k] = gsl_vector_get(xv, (size_t)k);
    c->have_j = 1;
    return finite ? GSL_SUCCESS : GSL_EDOM;
}

/* Preference for fixing, first = fixed first: the parameters best known
 * a priori or least visible in the test go first. */
static int fix_rank(const pix *x, identify_what what, int i)
{
    const int pas[] = {x->C2, x->A_r, x->I_i, x->R_i, x->B_r, x->C1, x->K_r};
    const int sol[] = {x->m_s_bare, x->m_s, x->k_s, x->b_s, x->G_s};
    const int all[] = {x->C2,  x->A_r, x->m_s_bare, x->m_s, x->k_s, x->I_i,
                       x->R_i, x->b_s, x->B_r,      x->C1,  x->G_s, x->K_r};
    const int *o = what == IDENTIFY_PASSIVE ? pas : what == IDENTIFY_SOLENOID ? sol : all;
    const int n = what == IDENTIFY_PASSIVE ? 7 : what == IDENTIFY_SOLENOID ? 5 : 12;
    for (int k = 0; k < n; k++)
        if (o[k] == i)
            return k;
    return n;
}

/* Candidates of a problem given the tests present. */
static int candidates(const pix *x, identify_what what, int has[TEST_COUNT], int *idx)
{
    int n = 0;
    if (what != IDENTIFY_SOLENOID && (has[TEST_STIFFNESS] || has[TEST_PASSIVE])) {
        const int c[] = {x->K_r, x->B_r, x->C1, x->C2, x->I_i, x->R_i};
        for (int k = 0; k < 6; k++)
            idx[n++] = c[k];
    }
    if (what != IDENTIFY_PASSIVE && (has[TEST_ACTUATOR] || has[TEST_PLUNGER])) {
        idx[n++] = x->G_s;
        idx[n++] = x->b_s;
        idx[n++] = x->k_s;
        if (has[TEST_ACTUATOR])
            idx[n++] = x->m_s;
        if (has[TEST_PLUNGER])
            idx[n++] = x->m_s_bare;
    }
    return n;
}

/* Sum of squared residuals at the context's parameters as they are. */
static double chi2_model(const fitctx *c)
{
    double s = 0.0;
    for (size_t i = 0; i < c->n; i++) {
        const identify_point *pt = &c->pts[c->use[i]];
        const double complex r =
            (model_eval(&c->x, pt->test, &c->p, 2.0 * M_PI * pt->freq_hz, NULL) - pt->h) / pt->se;
        s += creal(r) * creal(r) + cimag(r) * cimag(r);
    }
    return s;
}

static double chi2_at(fitctx *c, gsl_vector *xv, gsl_vector *f)
{
    if (fit_f(xv, c, f) != GSL_SUCCESS)
        return INFINITY;
    double s;
    gsl_blas_ddot(f, f, &s);
    return s;
}

static int in_bounds(const fitctx *c)
{
    for (int k = 0; k < c->nfree; k++) {
        const int i = c->fidx[k];
        const double v = params_get(&c->p, i);
        if (!(v >= params_table[i].lo && v <= params_table[i].hi))
            return 0;
    }
    return 1;
}

/* One LM fit of the current free set from the current parameters.
 *
 * Levenberg-Marquardt on the normal equations (at most PARAM_COUNT
 * unknowns: JᵀJ is tiny, Cholesky is exact enough for these well-scaled
 * log parameters), Marquardt's diagonal scaling, the damping adapted by the
 * gain ratio (Nielsen's rule).  The residuals and the analytic Jacobian come
 * from one model evaluation per trial (fit_f); a rejected trial restores
 * the Jacobian of the accepted point from a copy.  One allocation per call.
 * Converged when the step is below 1e-10 of the parameters, or the gradient
 * or the chi-square change vanishes to rounding.  Replaces GSL's trust-region
 * driver, whose QR per iteration and workspace cost more than the model
 * (bench: identify_ms). */
#define LM_MAX_STEP 2.0 /* log units: no parameter moves by more than e^2 in one step */

static ml_status run_lm(fitctx *c, size_t maxiter, int *iters, double *chi2, ml_err *e)
{
    const size_t nr = 2 * c->n, np = (size_t)c->nfree;
    const size_t tda = c->jc->tda;
    double *buf = malloc(sizeof(double) * (2 * nr + nr * np));
    if (!buf)
        return ml_err_set(e, ML_ENOMEM, "identify: out of memory for the fit");
    double *f = buf, *ft = buf + nr, *jsave = buf + 2 * nr;
    double x[PARAM_COUNT], xt[PARAM_COUNT], a[PARAM_COUNT][PARAM_COUNT], g[PARAM_COUNT],
        l[PARAM_COUNT][PARAM_COUNT], dx[PARAM_COUNT];
    for (size_t k = 0; k < np; k++)
        x[k] = log(params_get(&c->p, c->fidx[k]));
    gsl_vector_view fv = gsl_vector_view_array(f, nr), ftv = gsl_vector_view_array(ft, nr);
    gsl_vector_view xv = gsl_vector_view_array(x, np), xtv = gsl_vector_view_array(xt, np);
    ml_status rc = ML_OK;
    double s2 = INFINITY;
    if (fit_f(&xv.vector, c, &fv.vector) == GSL_SUCCESS) {
        s2 = 0;
        for (size_t i = 0; i < nr; i++)
            s2 += f[i] * f[i];
    }
    if (!isfinite(s2)) {
        free(buf);
        return ml_err_set(e, ML_ENUMERIC, "identify: the fit left the model's domain");
    }
    double lambda = -1, nu = 2;
    size_t it = 0;
    int done = 0;
    for (; it < maxiter && !done; it++) {
        /* normal equations at x (c->jc holds J there) */
        const double *jm = c->jc->data;
        for (size_t p1 = 0; p1 < np; p1++) {
            g[p1] = 0;
            for (size_t p2 = 0; p2 <= p1; p2++)
                a[p1][p2] = 0;
        }
        for (size_t i = 0; i < nr; i++) {
            const double *ji = jm + i * tda;
            for (size_t p1 = 0; p1 < np; p1++) {
                g[p1] += ji[p1] * f[i];
                for (size_t p2 = 0; p2 <= p1; p2++)
                    a[p1][p2] += ji[p1] * ji[p2];
            }
        }
        double gmax = 0, dmax = 0;
        for (size_t p1 = 0; p1 < np; p1++) {
            gmax = fmax(gmax, fabs(g[p1]));
            dmax = fmax(dmax, a[p1][p1]);
        }
        if (gmax <= 1e-10 * fmax(s2, 1e-300))
            break;
        if (lambda < 0)
            lambda = 1e-3;
        for (size_t i = 0; i < nr; i++) /* the accepted point's Jacobian, in case the trial fails */
            memcpy(jsave + i * np, jm + i * tda, sizeof(double) * np);
        int accepted = 0;
        for (int tries = 0; tries < 40 && !accepted; tries++) {
            /* (A + lambda diag A) dx = -g by Cholesky */
            int ok = 1;
            for (size_t p1 = 0; p1 < np && ok; p1++)
                for (size_t p2 = 0; p2 <= p1; p2++) {
                    double v = a[p1][p2] + (p1 == p2 ? lambda * fmax(a[p1][p1], 1e-12 * dmax) : 0);
                    for (size_t q = 0; q < p2; q++)
                        v -= l[p1][q] * l[p2][q];
                    if (p1 == p2) {
                        if (!(v > 0)) {
                            ok = 0;
                            break;
                        }
                        l[p1][p1] = sqrt(v);
                    } else {
                        l[p1][p2] = v / l[p2][p2];
                    }
                }
            if (!ok) {
                lambda *= nu;
                nu *= 2;
                continue;
            }
            for (size_t p1 = 0; p1 < np; p1++) {
                double v = -g[p1];
                for (size_t q = 0; q < p1; q++)
                    v -= l[p1][q] * dx[q];
                dx[p1] = v / l[p1][p1];
            }
            for (size_t p1 = np; p1-- > 0;) {
                double v = dx[p1];
                for (size_t q = p1 + 1; q < np; q++)
                    v -= l[q][p1] * dx[q];
                dx[p1] = v / l[p1][p1];
            }
            double step = 0, xn = 0, pred = 0;
            for (size_t p1 = 0; p1 < np; p1++) {
                xt[p1] = x[p1] + dx[p1];
                step = fmax(step, fabs(dx[p1]));
                xn = fmax(xn, fabs(x[p1]));
                /* predicted reduction: -2 g.dx - dx.A.dx = dx.(lambda D dx - g) */
                pred += dx[p1] * (lambda * fmax(a[p1][p1], 1e-12 * dmax) * dx[p1] - g[p1]);
            }
            if (step <= 1e-10 * (xn + 1e-10)) { /* converged: nothing left to move */
                done = accepted = 1;
                break;
            }
            if (step > LM_MAX_STEP) { /* a trust region of e^2 in every parameter: more damping */
                lambda *= nu;
                nu *= 2;
                continue;
            }
            double st2 = INFINITY;
            if (fit_f(&xtv.vector, c, &ftv.vector) == GSL_SUCCESS) {
                st2 = 0;
                for (size_t i = 0; i < nr; i++)
                    st2 += ft[i] * ft[i];
            }
            double rho = isfinite(st2) && pred > 0 ? (s2 - st2) / pred : -1;

            if (rho > 0) {
                accepted = 1;
                int tiny = s2 - st2 <= 1e-14 * s2;
                memcpy(x, xt, sizeof(double) * np);
                memcpy(f, ft, sizeof(double) * nr);
                s2 = st2;
                double t = 2 * rho - 1;
                lambda *= fmax(1.0 / 3.0, 1 - t * t * t);
                nu = 2;
                if (tiny)
                    done = 1;
            } else {
                for (size_t i = 0; i < nr; i++)
                    memcpy(c->jc->data + i * tda, jsave + i * np, sizeof(double) * np);
                lambda *= nu;
                nu *= 2;
            }
        }
        if (!accepted)
            break;
    }
    /* leave the context at the solution, its Jacobian cached */
    ctx_set(c, &xv.vector);
    for (size_t k = 0; k < np; k++)
        c->xc[k] = x[k];
    c->have_j = 1;
    *chi2 = s2;
    *iters += (int)it;
    if (!isfinite(*chi2))
        rc = ml_err_set(e, ML_ENUMERIC, "identify: the fit left the model's domain");
    free(buf);
    return rc;
}

/* When the first fit explains the data poorly, the usual cause in these
 * models is a resonance the start put in the wrong place: Levenberg-
 * Marquardt then broadens it (R_i runs off) instead of moving it.  Restart
 * from a fixed pseudo-random design of starts, each free parameter scaled
 * by up to e^{+-1.5}, and keep the best.  Deterministic (fixed seed). */
#define ID_RESTARTS 24
#define ID_RESTART_GAP 3.0

static ml_status restarts(fitctx *c, const mount_params *start, int *iters, double *chi2, ml_err *e)
{
    mount_params best = c->p;
    double best_chi2 = *chi2;
    rng r;
    rng_seed(&r, 20061206);
    for (int k = 0; k < ID_RESTARTS; k++) {
        for (int j = 0; j < c->nfree; j++) {
            const int i = c->fidx[j];
            double v = params_get(start, i) * exp(3.0 * (rng_uniform(&r) - 0.5));
            v = fmin(fmax(v, params_table[i].lo), params_table[i].hi);
            params_set(&c->p, i, v);
        }
        double x2;
        ml_err ignore = {0};
        if (run_lm(c, 60, iters, &x2, &ignore) == ML_OK && x2 < best_chi2 && in_bounds(c)) {
            best_chi2 = x2;
            best = c->p;
            if (x2 < 2.0 * (double)c->n * 4.0) /* gap < 2: the right basin */
                break;
        }
    }
    c->p = best;
    double x2;
    ml_err ignore = {0};
    if (run_lm(c, 200, iters, &x2, &ignore) == ML_OK && x2 <= best_chi2 && in_bounds(c))
        best = c->p; /* polished */
    c->p = best;
    /* Leave the context (and its cached Jacobian) at the best point. */
    gsl_vector *f = gsl_vector_alloc(2 * c->n), *x0 = gsl_vector_alloc((size_t)c->nfree);
    if (!f || !x0) {
        gsl_vector_free(f);
        gsl_vector_free(x0);
        return ml_err_set(e, ML_ENOMEM, "identify: out of memory");
    }
    for (int j = 0; j < c->nfree; j++)
        gsl_vector_set(x0, (size_t)j, log(params_get(&best, c->fidx[j])));
    *chi2 = chi2_at(c, x0, f);
    gsl_vector_free(f);
    gsl_vector_free(x0);
    return ML_OK;
}

/* SVD of the cached Jacobian: singular values s (descending) and V. */
static int jac_svd(fitctx *c, gsl_matrix *v, gsl_vector *s)
{
    gsl_matrix *a = gsl_matrix_alloc(c->jc->size1, c->jc->size2);
    gsl_vector *work = gsl_vector_alloc(c->jc->size2);
    int rc = -1;
    if (a && work) {
        gsl_matrix_memcpy(a, c->jc);
        rc = gsl_linalg_SV_decomp(a, v, s, work) == GSL_SUCCESS ? 0 : -1;
    }
    gsl_matrix_free(a);
    gsl_vector_free(work);
    return rc;
}

static void fix_param(fitctx *c, identify_result *out, int pos, double value, const char *why)
{
    const int i = c->fidx[pos];
    params_set(&c->p, i, value);
    out->role[i] = IDENTIFY_FIXED;
    snprintf(out->why[i], IDENTIFY_WHY, "%s", why);
    for (int k = pos; k + 1 < c->nfree; k++)
        c->fidx[k] = c->fidx[k + 1];
    c->nfree--;
}

/* Decide whether the current fit leaves a direction undetermined; if so
 * fix one parameter and return 1. */
static int fix_unidentified(fitctx *c, identify_what what, const mount_params *start, identify_result *out,
                            double *sdlog)
{
    const size_t np = (size_t)c->nfree;
    gsl_matrix *v = gsl_matrix_alloc(np, np);
    gsl_vector *s = gsl_vector_alloc(np);
    if (!v || !s || jac_svd(c, v, s) != 0) {
        gsl_matrix_free(v);
        gsl_vector_free(s);
        return -1;
    }
    const double smax = gsl_vector_get(s, 0), smin = gsl_vector_get(s, np - 1);
    double worst = 0.0;
    for (size_t k = 0; k < np; k++) {
        double q = 0.0;
        for (size_t j = 0; j < np; j++) {
            const double sj = gsl_vector_get(s, j);
            q += sj > 0 ? pow(gsl_matrix_get(v, k, j) / sj, 2) : INFINITY;
        }
        sdlog[k] = sqrt(q); /* noise-only: identifiability is about the design */
        worst = fmax(worst, sdlog[k]);
    }
    int fixed = 0;
    const double cond = smin > 0 ? smax / smin : INFINITY;
    if (cond > 1e8 || worst > IDENTIFY_MAX_LOGSD) {
        /* The least determined direction: fix its most involved parameter by
         * preference among those that carry a fair share of it. */
        int pick = -1, best = 1 << 30;
        double vmax = 0.0;
        int argmax = 0;
        for (size_t k = 0; k < np; k++) {
            const double vk = fabs(gsl_matrix_get(v, k, np - 1));
            if (vk > vmax)
                vmax = vk, argmax = (int)k;
        }
        for (size_t k = 0; k < np; k++) {
            const double vk = fabs(gsl_matrix_get(v, k, np - 1));
            const int r = fix_rank(&c->x, what, c->fidx[k]);
            if (vk >= 0.25 * vmax && r < best)
                best = r, pick = (int)k;
        }
        if (pick < 0)
            pick = argmax;
        char with[96] = "";
        for (size_t k = 0; k < np; k++)
            if ((int)k != pick && fabs(gsl_matrix_get(v, k, np - 1)) >= 0.25 * vmax) {
                size_t l = strlen(with);
                snprintf(with + l, sizeof with - l, "%s%s", l ? ", " : "", params_table[c->fidx[k]].name);
            }
        const int i = c->fidx[pick];
        char why[IDENTIFY_WHY];
        snprintf(why, sizeof why,
                 "not identifiable from these data (log-sd %.2g, condition %.2g)%s%s; held at %g %s", sdlog[pick],
                 cond, with[0] ? ": trades off against " : "", with, params_get(start, i), params_table[i].unit);
        fix_param(c, out, pick, params_get(start, i), why);
        fixed = 1;
    }
    gsl_matrix_free(v);
    gsl_vector_free(s);
    return fixed;
}

/* A free parameter outside its bounds is fixed at the bound. */
static int fix_bounds(fitctx *c, const mount_params *start, identify_result *out)
{
    for (int k = 0; k < c->nfree; k++) {
        const int i = c->fidx[k];
        const double v = params_get(&c->p, i), lo = params_table[i].lo, hi = params_table[i].hi;
        if (v >= lo && v <= hi)
            continue;
        char why[IDENTIFY_WHY];
        snprintf(why, sizeof why, "the fit drove it to %.3g %s, outside [%g, %g]; held at the bound", v,
                 params_table[i].unit, lo, hi);
        /* Restart the others from the start values: the excursion may have
         * dragged them too. */
        for (int j = 0; j < c->nfree; j++)
            params_set(&c->p, c->fidx[j], params_get(start, c->fidx[j]));
        fix_param(c, out, k, v < lo ? lo : hi, why);
        return 1;
    }
    return 0;
}

ml_status identify_fit(const identify_point *pts, size_t n, identify_what what, const mount_params *start,
                       identify_result *out, ml_err *e)
{
    if (!pts || !start || !out)
        return ml_err_set(e, ML_EINVAL, "identify: null argument");
    if (params_check(start, e) != ML_OK)
        return ml_err_prefix(e, "identify: start parameters: ");
    memset(out, 0, sizeof *out);
    out->p = *start;

    size_t nuse = 0;
    int has[TEST_COUNT] = {0};
    for (size_t i = 0; i < n; i++)
        if (identify_uses(what, pts[i].test)) {
            if (!(pts[i].se > 0) || !isfinite(creal(pts[i].h)) || !isfinite(cimag(pts[i].h)) ||
                !(pts[i].freq_hz > 0))
                return ml_err_set(e, ML_EINVAL,
                                  "identify: point %zu (%g Hz) has no usable value or standard error", i,
                                  pts[i].freq_hz);
            nuse++;
            has[pts[i].test] = 1;
        }
    const char *need = what == IDENTIFY_PASSIVE    ? "stiffness"
                       : what == IDENTIFY_SOLENOID ? "actuator or plunger"
                                                   : "stiffness, actuator or plunger";
    if (nuse == 0)
        return ml_err_set(e, ML_EINVAL, "identify: no %s steps to fit", need);

    size_t *use = malloc(nuse * sizeof *use);
    gsl_matrix *jc = gsl_matrix_alloc(2 * nuse, PARAM_COUNT);
    if (!use || !jc) {
        free(use);
        gsl_matrix_free(jc);
        return ml_err_set(e, ML_ENOMEM, "identify: out of memory");
    }
    for (size_t i = 0, k = 0; i < n; i++)
        if (identify_uses(what, pts[i].test))
            use[k++] = i;

    fitctx c = {.pts = pts, .use = use, .n = nuse, .x = pix_get(), .p = *start};
    c.nfree = candidates(&c.x, what, has, c.fidx);
    for (int k = 0; k < c.nfree; k++)
        out->role[c.fidx[k]] = IDENTIFY_FITTED;
    if (what != IDENTIFY_SOLENOID && (has[TEST_STIFFNESS] || has[TEST_PASSIVE])) {
        out->role[c.x.A_r] = IDENTIFY_FIXED;
        snprintf(out->why[c.x.A_r], IDENTIFY_WHY,
                 "enters a stiffness sweep only with the compliances (A_r^2/C1, physics.md); "
                 "held at %g mm^2",
                 start->A_r);
    }
    out->npoints = nuse;
    ml_status rc = ML_OK;
    gsl_error_handler_t *old = gsl_set_error_handler_off();

    out->gap_before = sqrt(chi2_model(&c) / (2.0 * (double)nuse));

    double chi2 = INFINITY;
    double sdlog[PARAM_COUNT];
    for (int round = 0; round < PARAM_COUNT; round++) {
        if (c.nfree == 0)
            break;
        if (2 * nuse <= (size_t)c.nfree) {
            rc = ml_err_set(e, ML_EINVAL, "identify: %zu %s steps give %zu values for %d parameters", nuse, need,
                            2 * nuse, c.nfree);
            break;
        }
        gsl_matrix_view jv = gsl_matrix_submatrix(jc, 0, 0, 2 * nuse, (size_t)c.nfree);
        c.jc = &jv.matrix;
        if ((rc = run_lm(&c, 200, &out->iterations, &chi2, e)) != ML_OK)
            break;
        if (round == 0 && (!in_bounds(&c) || chi2 > 2.0 * (double)nuse * ID_RESTART_GAP * ID_RESTART_GAP)) {
            if ((rc = restarts(&c, start, &out->iterations, &chi2, e)) != ML_OK)
                break;
            out->restarted = 1;
        }
        if (fix_bounds(&c, start, out))
            continue;
        const int r = fix_unidentified(&c, what, start, out, sdlog);
        if (r < 0) {
            rc = ml_err_set(e, ML_ENUMERIC, "identify: singular value decomposition failed");
            break;
        }
        if (r == 0)
            break;
    }
    gsl_set_error_handler(old);

    if (rc == ML_OK) {
        out->p = c.p;
        out->nfit = c.nfree;
        out->dof = (int)(2 * nuse) - c.nfree;
        if (c.nfree == 0)
            chi2 = chi2_model(&c);
        out->chi2 = chi2;
        out->chi2_red = chi2 / (double)out->dof;
        out->gap = sqrt(chi2 / (2.0 * (double)nuse));
        const double tq = gsl_cdf_tdist_Pinv(0.975, (double)out->dof);
        for (int k = 0; k < c.nfree; k++) {
            const int i = c.fidx[k];
            const double sd = sdlog[k] * sqrt(out->chi2_red), v = params_get(&c.p, i);
            out->sd_log[i] = sd;
            out->ci_lo[i] = v * exp(-tq * sd);
            out->ci_hi[i] = v * exp(tq * sd);
        }
    }
    free(use);
    gsl_matrix_free(jc);
    return rc;
}

ml_status identify_steps(const phasor_step *steps, size_t n, identify_what what, const mount_params *start,
                         identify_result *out, ml_err *e)
{
    identify_point *pts = malloc((n ? n : 1) * sizeof *pts);
    if (!pts)
        return ml_err_set(e, ML_ENOMEM, "identify: out of memory");
    for (size_t i = 0; i < n; i++)
        pts[i] = (identify_point){steps[i].test, steps[i].freq_hz, steps[i].h[0].v, steps[i].h[0].se};
    ml_status rc = identify_fit(pts, n, what, start, out, e);
    free(pts);
    return rc;
}
