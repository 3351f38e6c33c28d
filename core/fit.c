/*
 * fit.c - bounded weighted least squares over gsl_multifit_nlinear.
 *
 * Three coordinate systems: physical x (what the caller's residuals take),
 * the fitted scale s (x or log10 x), and the solver's unbounded u with
 * s = lo_s + (hi_s - lo_s)/(1 + e^-u).  The solver sees only u; error bars
 * are computed in s.
 */
#include "core/fit.h"

#include <gsl/gsl_blas.h>
#include <gsl/gsl_cdf.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_matrix.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define BAD_RESID 1e6 /* what a failed evaluation scores, per residual */

typedef struct fit_ctx {
    const fit_param *p;
    int np;
    size_t n;
    fit_resid_fn f;
    void *ctx;
    ml_err err;   /* the last evaluation's failure */
    double *rbuf; /* contiguous residuals (GSL may hand a strided vector) */
    int nfail, nevals;
} fit_ctx;

static double scale_lo(const fit_param *p) { return p->log_scale ? log10(p->lo) : p->lo; }
static double scale_hi(const fit_param *p) { return p->log_scale ? log10(p->hi) : p->hi; }
static double s_to_x(const fit_param *p, double s) { return p->log_scale ? pow(10, s) : s; }
static double x_to_s(const fit_param *p, double x) { return p->log_scale ? log10(x) : x; }

/* The solver's coordinate: u = 1 + (s - lo)/(hi - lo) is folded back into
 * [1, 2] by reflection at the bounds (a triangle wave), so the map is linear
 * inside the box (the Jacobian keeps its scale, unlike a logistic map that
 * flattens near the bounds) and u stays O(1) (GSL's first trust radius is
 * proportional to |D u|, so u near 0 would mean vanishing first steps). */
static double u_to_s(const fit_param *p, double u)
{
    double lo = scale_lo(p), hi = scale_hi(p);
    double t = fmod(u - 1.0, 2.0);
    if (t < 0)
        t += 2.0;
    return lo + (hi - lo) * (t <= 1.0 ? t : 2.0 - t);
}

static double s_to_u(const fit_param *p, double s)
{
    double lo = scale_lo(p), hi = scale_hi(p);
    return 1.0 + (s - lo) / (hi - lo);
}

/* Residuals at physical x; a failed or non-finite evaluation becomes a
 * uniformly bad one. */
static void eval_x(fit_ctx *c, const double *x, double *r)
{
    ml_err e = {0};
    c->nevals++;
    ml_status st = c->f(x, r, c->ctx, &e);
    int bad = st != ML_OK;
    for (size_t i = 0; !bad && i < c->n; i++)
        bad = !isfinite(r[i]);
    if (bad) {
        if (st != ML_OK)
            c->err = e;
        c->nfail++;
        for (size_t i = 0; i < c->n; i++)
            r[i] = BAD_RESID;
    }
}

static int gsl_f(const gsl_vector *u, void *data, gsl_vector *r)
{
    fit_ctx *c = data;
    double x[FIT_MAX_P];
    for (int k = 0; k < c->np; k++)
        x[k] = s_to_x(&c->p[k], u_to_s(&c->p[k], gsl_vector_get(u, (size_t)k)));
    eval_x(c, x, c->rbuf);
    for (size_t i = 0; i < c->n; i++)
        gsl_vector_set(r, i, c->rbuf[i]); /* the FD Jacobian passes a strided column */
    return GSL_SUCCESS;
}

double fit_chi2(const double *r, size_t n)
{
    double s = 0;
    for (size_t i = 0; i < n; i++)
        s += r[i] * r[i];
    return s;
}

/* Covariance in the fitted scale from a central-difference Jacobian there. */
static void fit_errors(fit_ctx *c, fit_result *out, double *rbuf, double *rbuf2)
{
    size_t n = c->n;
    int np = c->np;
    gsl_matrix *J = gsl_matrix_alloc(n, (size_t)np), *cov = gsl_matrix_alloc((size_t)np, (size_t)np);
    if (!J || !cov)
        goto done;
    for (int k = 0; k < np; k++) {
        const fit_param *p = &c->p[k];
        double s0 = x_to_s(p, out->x[k]);
        double h = 1e-4 * fmax(fabs(s0), p->log_scale ? 1.0 : 1e-12);
        if (p->log_scale)
            h = 1e-4;
        double x[FIT_MAX_P];
        memcpy(x, out->x, sizeof x);
        x[k] = s_to_x(p, s0 + h);
        eval_x(c, x, rbuf);
        x[k] = s_to_x(p, s0 - h);
        eval_x(c, x, rbuf2);
        for (size_t i = 0; i < n; i++)
            gsl_matrix_set(J, i, (size_t)k, (rbuf[i] - rbuf2[i]) / (2 * h));
    }
    gsl_multifit_nlinear_covar(J, 1e-10, cov);
    double dof = (double)n - np;
    double t = dof > 0 ? gsl_cdf_tdist_Pinv(0.975, dof) : 1.96;
    for (int k = 0; k < np; k++) {
        const fit_param *p = &c->p[k];
        double var = gsl_matrix_get(cov, (size_t)k, (size_t)k) * fmax(out->redchi2, 0);
        double se = var > 0 && isfinite(var) ? sqrt(var) : INFINITY;
        out->se[k] = se;
        double s0 = x_to_s(p, out->x[k]);
        double lo = s0 - t * se, hi = s0 + t * se;
        out->ci_lo[k] = isfinite(lo) ? s_to_x(p, fmax(lo, scale_lo(p))) : p->lo;
        out->ci_hi[k] = isfinite(hi) ? s_to_x(p, fmin(hi, scale_hi(p))) : p->hi;
    }
done:
    gsl_matrix_free(J);
    gsl_matrix_free(cov);
}

ml_status fit_run(const fit_param *p, int np, size_t n, fit_resid_fn f, void *ctx, const fit_opts *opts,
                  fit_result *out, ml_err *e)
{
    if (np < 1 || np > FIT_MAX_P || n <= (size_t)np)
        return ml_err_set(e, ML_EINVAL, "fit: %d parameters for %zu residuals", np, n);
    for (int k = 0; k < np; k++) {
        if (!(p[k].lo < p[k].hi) || (p[k].log_scale && !(p[k].lo > 0)))
            return ml_err_set(e, ML_EINVAL, "fit: bad bounds [%g, %g] for %s", p[k].lo, p[k].hi, p[k].name);
        if (!(p[k].x0 >= p[k].lo && p[k].x0 <= p[k].hi))
            return ml_err_set(e, ML_EINVAL, "fit: start %s = %g outside [%g, %g]", p[k].name, p[k].x0, p[k].lo,
                              p[k].hi);
    }
    memset(out, 0, sizeof *out);
    out->np = np;
    out->n = n;
    fit_ctx c = {p, np, n, f, ctx, {0}, NULL, 0, 0};
    gsl_multifit_nlinear_parameters par = gsl_multifit_nlinear_default_parameters();
    par.trs = gsl_multifit_nlinear_trs_lm;
    par.scale = gsl_multifit_nlinear_scale_more;
    par.h_df = opts && opts->h_df > 0 ? opts->h_df : 1e-6;
    gsl_multifit_nlinear_workspace *w =
        gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &par, n, (size_t)np);
    gsl_vector *u = gsl_vector_alloc((size_t)np);
    double *r1 = malloc(sizeof(double) * n), *r2 = malloc(sizeof(double) * n);
    c.rbuf = malloc(sizeof(double) * n);
    ml_status st = ML_OK;
    if (!w || !u || !r1 || !r2 || !c.rbuf) {
        st = ml_err_set(e, ML_ENOMEM, "fit: out of memory for %zu residuals", n);
        goto done;
    }
    for (int k = 0; k < np; k++)
        gsl_vector_set(u, (size_t)k, s_to_u(&p[k], x_to_s(&p[k], p[k].x0)));
    gsl_multifit_nlinear_fdf fdf;
    memset(&fdf, 0, sizeof fdf);
    fdf.f = gsl_f;
    fdf.df = NULL; /* finite differences */
    fdf.n = n;
    fdf.p = (size_t)np;
    fdf.params = &c;
    gsl_error_handler_t *old = gsl_set_error_handler_off();
    int info = 0;
    int maxit = opts && opts->max_iter > 0 ? opts->max_iter : 60;
    double xtol = opts && opts->xtol > 0 ? opts->xtol : 1e-8;
    int rc = gsl_multifit_nlinear_init(u, &fdf, w);
    if (rc == GSL_SUCCESS)
        rc = gsl_multifit_nlinear_driver((size_t)maxit, xtol, 1e-10, 1e-12, NULL, NULL, &info, w);
    gsl_set_error_handler(old);
    if (rc != GSL_SUCCESS && rc != GSL_EMAXITER && rc != GSL_ENOPROG) {
        st = ml_err_set(e, ML_ENUMERIC, "fit: the solver failed (%s)", gsl_strerror(rc));
        goto done;
    }
    const gsl_vector *best = gsl_multifit_nlinear_position(w);
    for (int k = 0; k < np; k++) {
        double s = u_to_s(&p[k], gsl_vector_get(best, (size_t)k));
        out->x[k] = s_to_x(&p[k], s);
        double span = scale_hi(&p[k]) - scale_lo(&p[k]);
        out->at_bound[k] = (s - scale_lo(&p[k]) < 1e-4 * span) || (scale_hi(&p[k]) - s < 1e-4 * span);
    }
    out->iters = (int)gsl_multifit_nlinear_niter(w);
    eval_x(&c, out->x, r1);
    out->chi2 = fit_chi2(r1, n);
    if (!(out->chi2 < BAD_RESID * BAD_RESID * 0.5 * (double)n)) {
        st = c.err.code != ML_OK ? ml_err_set(e, c.err.code, "fit: %s", c.err.msg)
                                 : ml_err_set(e, ML_ENUMERIC, "fit: no finite residuals near the start");
        goto done;
    }
    out->redchi2 = out->chi2 / (double)(n - (size_t)np);
    out->bic = out->chi2 + np * log((double)n);
    fit_errors(&c, out, r2, r1);
    out->nevals = c.nevals;
done:
    gsl_vector_free(u);
    if (w)
        gsl_multifit_nlinear_free(w);
    free(r1);
    free(r2);
    free(c.rbuf);
    return st;
}
