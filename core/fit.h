/*
 * fit.h - bounded, weighted nonlinear least squares, with honest error bars.
 *
 * A thin layer over GSL's gsl_multifit_nlinear (trust-region
 * Levenberg-Marquardt with geodesic acceleration off, finite-difference
 * Jacobian) for the fits of the diagnosis: a handful of physical
 * parameters, each kept within physical bounds and fitted in the scale it
 * naturally lives in (log10 for parameters that span decades, as
 * params_table / effects_table say), against residuals the caller has
 * already divided by their standard errors.
 *
 * Bounds are enforced by reflection: the solver works on unbounded u whose
 * image in the fitted scale is folded back into [lo, hi] (linear inside, so
 * the Jacobian keeps its scale).  After convergence the Jacobian is
 * re-evaluated in the fitted scale by central differences, and the covariance is (J^T J)^-1 scaled by
 * the reduced chi-square, so intervals stay honest when the weights are off
 * by a constant factor.  95% intervals use Student's t at chi-square's
 * degrees of freedom; log-scale parameters get intervals symmetric in log10.
 *
 * BIC = chi2 + k*ln(n): -2 ln L up to a constant for Gaussian residuals of
 * known scale (the caller's weights), k fitted parameters, n residuals.
 *
 * Usage:
 *     fit_param p[2] = {{"tau_e", 1e-3, 1e-5, 2e-2, 1}, {"G_s", 6.4, 0.1, 100, 0}};
 *     fit_result r;
 *     if (fit_run(p, 2, n_resid, my_resid, &ctx, NULL, &r, &err) == ML_OK) ... r.x[0] ...
 *
 * Pure; allocates its GSL workspace per call and frees it.
 */
#ifndef ML_FIT_H
#define ML_FIT_H

#include <stddef.h>

#include "core/ml_err.h"

#define FIT_MAX_P 16

/* Weighted residuals r[0..n) at parameters x[0..np) (physical units).
 * Return ML_OK, or an error: the fit then treats the point as very bad
 * (so the trust region shrinks away from it) and keeps the message. */
typedef ml_status (*fit_resid_fn)(const double *x, double *r, void *ctx, ml_err *e);

typedef struct fit_param {
    const char *name; /* for messages and reports */
    double x0;        /* start, physical units, inside [lo, hi] */
    double lo, hi;    /* bounds, physical units (lo > 0 for log scale) */
    int log_scale;    /* 1: fit log10(x) */
} fit_param;

typedef struct fit_opts {
    int max_iter; /* default 60 */
    double xtol;  /* default 1e-8 */
    double h_df;  /* finite-difference step of the Jacobian, relative (default 1e-6; a
                          model computed to 1e-6, as the time-domain predictor is, wants 1e-4) */
} fit_opts;

typedef struct fit_result {
    int np;
    size_t n;                                  /* residuals */
    double x[FIT_MAX_P];                       /* best fit, physical units */
    double se[FIT_MAX_P];                      /* standard error in the fitted scale (log10 for log params) */
    double ci_lo[FIT_MAX_P], ci_hi[FIT_MAX_P]; /* 95% interval, physical units */
    int at_bound[FIT_MAX_P];                   /* 1 if the fit ended against a bound */
    double chi2;                               /* sum of squared residuals at x */
    double redchi2;                            /* chi2 / (n - np) */
    double bic;                                /* chi2 + np*ln(n) */
    int iters;                                 /* solver iterations */
    int nevals;                                /* residual evaluations */
} fit_result;

/* Minimise sum r^2 over the np parameters.  np in 1..FIT_MAX_P, n > np.
 * Refuses bad bounds or a start outside them (ML_EINVAL); ML_ENUMERIC if
 * the solver fails outright or the residuals are never finite; otherwise
 * ML_OK with the best point found (also when the iteration limit hit). */
ml_status fit_run(const fit_param *p, int np, size_t n, fit_resid_fn f, void *ctx, const fit_opts *opts,
                  fit_result *out, ml_err *e);

/* chi2 and BIC of a model with no free parameters (k = 0) or k fixed
 * elsewhere, from residuals r[0..n). */
double fit_chi2(const double *r, size_t n);

#endif
