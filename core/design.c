/*
 * design.c - fit a realisable current law to the model's requirement.
 *
 * Why two stages: the Sanathanan-Koerner iteration (linearised, reweighted
 * by the previous denominator) converges to a good rational fit without a
 * starting guess, but it minimises a weighted equation error, not the error
 * that matters; the trust-region refinement then minimises the relative
 * error of H itself.
 */
#include "core/design.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_multifit.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_poly.h>

#include "core/mount.h"
#include "core/sweep.h"

typedef struct fit_data {
    size_t n;
    int nn, nd;
    const double complex *p; /* normalised frequency j w / wc */
    const double complex *h; /* target */
} fit_data;

/* N(p) of the numerator coefficients th[0..nn]. */
static double complex fit_num(const fit_data *f, const double *th, double complex p)
{
    double complex v = 0;
    for (int i = f->nn; i >= 0; i--)
        v = v * p + th[i];
    return v;
}

/* The denominator's parameters g (nd of them) are bounded by construction:
 * each quadratic factor p^2 + 2 z r p + r^2 has its natural frequency
 * r = POLE_SPAN^tanh(g0) within a factor POLE_SPAN of the band's centre and
 * its damping z in [Z_MIN, Z_MAX] (a logistic of g1); a first-order factor
 * p + r likewise.  So every pole stays in the left half-plane AND near the
 * band (a real pair splits r by at most z + sqrt(z^2 - 1) = 3.73 either way,
 * so within a factor 75 of the centre): an unconstrained fit happily parks a pole at 1e-6 of the band
 * (a near-integrator, DC gain ~1e8 A/mm) where no data sees it. */
#define POLE_SPAN 20.0
#define Z_MIN 0.05
#define Z_MAX 2.0

static double g_radius(double g) { return pow(POLE_SPAN, tanh(g)); }
static double g_damping(double g) { return Z_MIN + (Z_MAX - Z_MIN) / (1.0 + exp(-g)); }

/* factor k of the denominator: coefficients c0 + c1 p (+ p^2) */
static int den_factor_coeffs(int nd, const double *g, int k, double *c0, double *c1)
{
    if (k + 1 < nd) {
        double r = g_radius(g[k]), z = g_damping(g[k + 1]);
        *c0 = r * r;
        *c1 = 2 * z * r;
        return 2;
    }
    *c0 = g_radius(g[k]);
    *c1 = 1.0;
    return 1;
}

static double complex fit_den(int nd, const double *g, double complex p)
{
    double complex v = 1.0;
    for (int k = 0; k < nd;) {
        double c0, c1;
        int w = den_factor_coeffs(nd, g, k, &c0, &c1);
        v *= w == 2 ? p * p + c1 * p + c0 : p + c0;
        k += w;
    }
    return v;
}

static int fit_f(const gsl_vector *x, void *arg, gsl_vector *r)
{
    const fit_data *f = arg;
    for (size_t k = 0; k < f->n; k++) {
        double complex num = fit_num(f, x->data, f->p[k]), den = fit_den(f->nd, x->data + f->nn + 1, f->p[k]);
        double complex res = (num / den - f->h[k]) / cabs(f->h[k]);
        gsl_vector_set(r, 2 * k, creal(res));
        gsl_vector_set(r, 2 * k + 1, cimag(res));
    }
    return GSL_SUCCESS;
}

/* Expanded monic coefficients of fit_den into c[0..nd]. */
static void den_coeffs(int nd, const double *g, double *c)
{
    double t[SIM_CTRL_MAX + 1] = {1.0};
    int deg = 0;
    for (int k = 0; k < nd;) {
        double f[3], c0, c1;
        int fd = den_factor_coeffs(nd, g, k, &c0, &c1);
        f[0] = c0, f[1] = c1, f[2] = 1;
        k += fd;
        double u[SIM_CTRL_MAX + 1] = {0};
        for (int i = 0; i <= deg; i++)
            for (int j = 0; j <= fd; j++)
                u[i + j] += t[i] * f[j];
        deg += fd;
        memcpy(t, u, sizeof t);
    }
    memcpy(c, t, sizeof(double) * (size_t)(nd + 1));
}

/* Stable factored parameters from a monic denominator c (right-half-plane
 * roots reflected, roots at the origin moved just off it). */
static void den_factor(int nd, const double *c, double *g)
{
    double complex r[SIM_CTRL_MAX];
    double z[2 * SIM_CTRL_MAX];
    if (nd == 1) {
        r[0] = -c[0];
    } else if (nd > 1) {
        gsl_poly_complex_workspace *w = gsl_poly_complex_workspace_alloc((size_t)nd + 1);
        int ok = w && gsl_poly_complex_solve(c, (size_t)nd + 1, w, z) == GSL_SUCCESS;
        gsl_poly_complex_workspace_free(w);
        for (int i = 0; i < nd; i++)
            r[i] = ok ? z[2 * i] + I * z[2 * i + 1] : -1.0;
    }
    for (int i = 0; i < nd; i++) {
        double re = -fabs(creal(r[i])), mag = cabs(r[i]);
        if (re > -1e-3 * mag)
            re = -1e-3 * mag; /* a pole on the axis: just inside */
        if (mag < 1e-6)
            re = -1e-6;
        r[i] = re + I * cimag(r[i]);
    }
    /* pair: conjugates first (positive imaginary parts take their partner) */
    int used[SIM_CTRL_MAX] = {0}, k = 0;
    double complex ord[SIM_CTRL_MAX];
    for (int i = 0; i < nd; i++) {
        if (used[i] || cimag(r[i]) <= 0)
            continue;
        used[i] = 1;
        ord[k++] = r[i];
        ord[k++] = conj(r[i]);
        for (int j = 0; j < nd; j++)
            if (!used[j] && cimag(r[j]) < 0) {
                used[j] = 1;
                break;
            }
    }
    for (int i = 0; i < nd; i++)
        if (!used[i])
            ord[k++] = creal(r[i]);
    /* invert the bounded maps, clamping into their ranges */
    for (int q = 0; q < nd;) {
        if (q + 1 < nd) {
            double c0 = creal(ord[q] * ord[q + 1]), c1 = -creal(ord[q] + ord[q + 1]);
            double rad = sqrt(c0), zeta = c1 / (2 * rad);
            double t = fmin(fmax(log(rad) / log(POLE_SPAN), -0.99), 0.99);
            double u = fmin(fmax((zeta - Z_MIN) / (Z_MAX - Z_MIN), 0.01), 0.99);
            g[q] = atanh(t);
            g[q + 1] = log(u / (1 - u));
            q += 2;
        } else {
            double t = fmin(fmax(log(-creal(ord[q])) / log(POLE_SPAN), -0.99), 0.99);
            g[q] = atanh(t);
            q += 1;
        }
    }
}

/* Sanathanan-Koerner: a few reweighted linear least-squares solves. */
static ml_status fit_start(const fit_data *f, double *th, ml_err *e)
{
    size_t m = 2 * f->n, np = (size_t)(f->nn + 1 + f->nd);
    gsl_matrix *X = gsl_matrix_alloc(m, np), *cov = gsl_matrix_alloc(np, np);
    gsl_vector *y = gsl_vector_alloc(m), *c = gsl_vector_alloc(np);
    gsl_multifit_linear_workspace *w = gsl_multifit_linear_alloc(m, np);
    ml_status st = ML_OK;
    if (!X || !cov || !y || !c || !w) {
        st = ml_err_set(e, ML_ENOMEM, "design: no memory for the fit");
        goto out;
    }
    for (size_t i = 0; i < np; i++)
        th[i] = 0;
    for (int it = 0; it < 12; it++) {
        for (size_t k = 0; k < f->n; k++) {
            double complex den = 1.0, p = f->p[k], pw = 1.0;
            if (it > 0)
                for (int i = f->nd - 1; i >= 0; i--)
                    den = den * p + th[f->nn + 1 + i];
            double wk = 1.0 / (cabs(f->h[k]) * cabs(den));
            for (int i = 0; i <= f->nd; i++, pw *= p) {
                if (i <= f->nn) {
                    gsl_matrix_set(X, 2 * k, (size_t)i, creal(pw) * wk);
                    gsl_matrix_set(X, 2 * k + 1, (size_t)i, cimag(pw) * wk);
                }
                double complex a = -f->h[k] * pw * wk;
                if (i < f->nd) {
                    gsl_matrix_set(X, 2 * k, (size_t)(f->nn + 1 + i), creal(a));
                    gsl_matrix_set(X, 2 * k + 1, (size_t)(f->nn + 1 + i), cimag(a));
                } else {
                    gsl_vector_set(y, 2 * k, -creal(a));
                    gsl_vector_set(y, 2 * k + 1, -cimag(a));
                }
            }
        }
        double chisq;
        if (gsl_multifit_linear(X, y, c, cov, &chisq, w) != GSL_SUCCESS) {
            st = ml_err_set(e, ML_ENUMERIC, "design: the linearised fit is singular");
            goto out;
        }
        for (size_t i = 0; i < np; i++)
            th[i] = gsl_vector_get(c, i);
    }
out:
    gsl_matrix_free(X);
    gsl_matrix_free(cov);
    gsl_vector_free(y);
    gsl_vector_free(c);
    gsl_multifit_linear_free(w);
    return st;
}

/* The numerator that best fits (relative error) for the denominator held
 * in th[nn+1..]: a linear least-squares problem. */
static ml_status fit_numerator(const fit_data *f, double *th, ml_err *e)
{
    size_t m = 2 * f->n, np = (size_t)(f->nn + 1);
    gsl_matrix *X = gsl_matrix_alloc(m, np), *cov = gsl_matrix_alloc(np, np);
    gsl_vector *y = gsl_vector_alloc(m), *c = gsl_vector_alloc(np);
    gsl_multifit_linear_workspace *w = gsl_multifit_linear_alloc(m, np);
    ml_status st = ML_OK;
    double chisq;
    if (!X || !cov || !y || !c || !w) {
        st = ml_err_set(e, ML_ENOMEM, "design: no memory for the fit");
        goto out;
    }
    for (size_t k = 0; k < f->n; k++) {
        double complex den = fit_den(f->nd, th + f->nn + 1, f->p[k]), pw = 1.0;
        double wk = 1.0 / cabs(f->h[k]);
        for (int i = 0; i <= f->nn; i++, pw *= f->p[k]) {
            double complex a = pw / den * wk;
            gsl_matrix_set(X, 2 * k, (size_t)i, creal(a));
            gsl_matrix_set(X, 2 * k + 1, (size_t)i, cimag(a));
        }
        gsl_vector_set(y, 2 * k, creal(f->h[k]) * wk);
        gsl_vector_set(y, 2 * k + 1, cimag(f->h[k]) * wk);
    }
    if (gsl_multifit_linear(X, y, c, cov, &chisq, w) != GSL_SUCCESS) {
        st = ml_err_set(e, ML_ENUMERIC, "design: the numerator fit is singular");
        goto out;
    }
    for (size_t i = 0; i < np; i++)
        th[i] = gsl_vector_get(c, i);
out:
    gsl_matrix_free(X);
    gsl_matrix_free(cov);
    gsl_vector_free(y);
    gsl_vector_free(c);
    gsl_multifit_linear_free(w);
    return st;
}

static double fit_max_err(const tf *h, const double *freq_hz, const double complex *target, size_t n)
{
    double m = 0;
    for (size_t k = 0; k < n; k++)
        m = fmax(m, cabs(tf_eval(h, I * 2 * M_PI * freq_hz[k]) - target[k]) / cabs(target[k]));
    return m;
}

ml_status design_fit(const double *freq_hz, const double complex *target, size_t n, int nn, int nd, tf *out,
                     double *fit_err, ml_err *e)
{
    if (nn < 0 || nd < nn || nd > SIM_CTRL_MAX)
        return ml_err_set(e, ML_EINVAL, "design: orders %d/%d are not 0 <= nn <= nd <= %d", nn, nd, SIM_CTRL_MAX);
    size_t np = (size_t)(nn + 1 + nd);
    if (n < np || n > 4096)
        return ml_err_set(e, ML_EINVAL, "design: %zu points cannot fit %zu coefficients", n, np);
    double fmin = INFINITY, fmax_ = 0;
    for (size_t k = 0; k < n; k++) {
        if (!(freq_hz[k] > 0) || !isfinite(freq_hz[k]) || !isfinite(creal(target[k])) ||
            !isfinite(cimag(target[k])) || cabs(target[k]) == 0)
            return ml_err_set(e, ML_EINVAL,
                              "design: point %zu (%g Hz) is not a positive frequency with a finite, "
                              "non-zero target",
                              k, freq_hz[k]);
        fmin = fmin < freq_hz[k] ? fmin : freq_hz[k];
        fmax_ = fmax_ > freq_hz[k] ? fmax_ : freq_hz[k];
    }
    double wc = 2 * M_PI * sqrt(fmin * fmax_);
    double complex pk[4096];
    for (size_t k = 0; k < n; k++)
        pk[k] = I * 2 * M_PI * freq_hz[k] / wc;
    fit_data fd = {n, nn, nd, pk, target};
    double th[2 * SIM_CTRL_MAX + 1];
    ml_status st = fit_start(&fd, th, e);
    if (st != ML_OK)
        return st;

    /* SK's denominator, made stable and factored; the numerator re-solved
     * for it (linear in the numerator); then the nonlinear refinement. */
    double c[SIM_CTRL_MAX + 1];
    for (int i = 0; i < nd; i++)
        c[i] = th[nn + 1 + i];
    c[nd] = 1.0;
    den_factor(nd, c, th + nn + 1);
    st = fit_numerator(&fd, th, e);
    if (st != ML_OK)
        return st;
    gsl_multifit_nlinear_parameters par = gsl_multifit_nlinear_default_parameters();
    gsl_multifit_nlinear_workspace *w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &par, 2 * n, np);
    if (!w)
        return ml_err_set(e, ML_ENOMEM, "design: no memory for the nonlinear fit");
    gsl_multifit_nlinear_fdf fdf = {fit_f, NULL, NULL, 2 * n, np, &fd, 0, 0, 0}; /* finite-difference Jacobian */
    gsl_vector_view x0 = gsl_vector_view_array(th, np);
    int info = 0;
    int gst = gsl_multifit_nlinear_init(&x0.vector, &fdf, w);
    if (gst == GSL_SUCCESS)
        gst = gsl_multifit_nlinear_driver(300, 1e-12, 1e-12, 0.0, NULL, NULL, &info, w);
    double best[2 * SIM_CTRL_MAX + 1];
    memcpy(best, th, sizeof(double) * np);
    gsl_vector *xr = gsl_multifit_nlinear_position(w);
    int refined = 1;
    for (size_t i = 0; i < np; i++)
        if (!isfinite(gsl_vector_get(xr, i)))
            refined = 0;
    /* GSL_EMAXITER / GSL_ENOPROG still leave the best point found */
    if (refined && (gst == GSL_SUCCESS || gst == GSL_EMAXITER || gst == GSL_ENOPROG))
        for (size_t i = 0; i < np; i++)
            best[i] = gsl_vector_get(xr, i);
    gsl_multifit_nlinear_free(w);
    den_coeffs(nd, best + nn + 1, c);

    /* back to s: num_i = b_i wc^(nd-i), den_i = a_i wc^(nd-i), den_nd = 1 */
    tf h;
    memset(&h, 0, sizeof h);
    h.nn = nn;
    h.nd = nd;
    for (int i = 0; i <= nn; i++)
        h.num[i] = best[i] * pow(wc, nd - i);
    for (int i = 0; i < nd; i++)
        h.den[i] = c[i] * pow(wc, nd - i);
    h.den[nd] = 1.0;
    while (h.nn > 0 && h.num[h.nn] == 0.0)
        h.nn--;
    *out = h;
    *fit_err = fit_max_err(&h, freq_hz, target, n);
    if (!isfinite(*fit_err))
        return ml_err_set(e, ML_ENUMERIC, "design: the fit did not converge to a finite H(s)");
    return ML_OK;
}

/* 1 if every root of den is in the open left half-plane. */
static int den_stable(const tf *h)
{
    int n = h->nd;
    if (n == 0)
        return 1;
    if (n == 1)
        return -h->den[0] / h->den[1] < 0;
    double z[2 * TF_MAX_DEG];
    gsl_poly_complex_workspace *w = gsl_poly_complex_workspace_alloc((size_t)n + 1);
    if (!w)
        return 0;
    int st = gsl_poly_complex_solve(h->den, (size_t)n + 1, w, z);
    gsl_poly_complex_workspace_free(w);
    if (st != GSL_SUCCESS)
        return 0;
    for (int i = 0; i < n; i++)
        if (!(z[2 * i] < 0))
            return 0;
    return 1;
}

ml_status design_check_current(const tf *h, double f1, double f2, double bias_a, double amp, ml_err *e)
{
    double peak = 0, fpk = f1;
    for (int k = 0; k < DESIGN_NPTS; k++) {
        double f = f1 * pow(f2 / f1, (double)k / (DESIGN_NPTS - 1));
        double a = cabs(tf_eval(h, I * 2 * M_PI * f)) * amp;
        if (a > peak)
            peak = a, fpk = f;
    }
    if (!(peak < bias_a))
        return ml_err_set(e, ML_EINTERLOCK,
                          "the current law needs %.3g A of oscillation at %.4g Hz, not below the "
                          "%.3g A bias",
                          peak, fpk, bias_a);
    if (bias_a + peak > MOUNT_COIL_RATING_A)
        return ml_err_set(e, ML_EINTERLOCK,
                          "bias %.3g A + oscillation %.3g A at %.4g Hz exceeds the coil's %.3g A "
                          "continuous rating",
                          bias_a, peak, fpk, MOUNT_COIL_RATING_A);
    if (bias_a + peak >= SWEEP_IL_GAP_A)
        return ml_err_set(e, ML_EINTERLOCK,
                          "bias %.3g A + oscillation %.3g A at %.4g Hz is not below the %.3g A "
                          "that closes the air gap (thesis 3.4)",
                          bias_a, peak, fpk, SWEEP_IL_GAP_A);
    return ML_OK;
}

typedef enum { KIND_STIFFNESS, KIND_TRANSMISSIBILITY } design_kind;

static ml_status design_once(const mount_params *p, const design_spec *s, design_kind kind, int nn, int nd,
                             design_result *r, ml_err *e)
{
    double fr[DESIGN_NPTS];
    double complex tg[DESIGN_NPTS];
    for (int k = 0; k < DESIGN_NPTS; k++) {
        fr[k] = s->f1 * pow(s->f2 / s->f1, (double)k / (DESIGN_NPTS - 1));
        double complex sk = I * 2 * M_PI * fr[k];
        tg[k] = kind == KIND_STIFFNESS ? mount_design_stiffness(p, sk, s->zeta)
                                       : mount_design_transmissibility(p, sk, s->zeta);
    }
    design_result res;
    memset(&res, 0, sizeof res);
    ml_status st = design_fit(fr, tg, DESIGN_NPTS, nn, nd, &res.h, &res.fit_err, e);
    if (st != ML_OK)
        return st;
    for (int k = 0; k < DESIGN_NPTS; k++) {
        double complex sk = I * 2 * M_PI * fr[k], hv = tf_eval(&res.h, sk), z;
        if (kind == KIND_STIFFNESS)
            z = mount_tuning(p, sk, hv) / mount_passive(p, sk);
        else
            z = mount_transmissibility(p, sk, hv) / mount_transmissibility(p, sk, 0);
        /* relative to the target; a 100% reduction (zeta 0) in absolute terms */
        res.achieved_err = fmax(res.achieved_err, cabs(z - s->zeta) / (s->zeta > 0 ? s->zeta : 1.0));
        double a = cabs(hv) * s->amp;
        if (a > res.peak_osc_a || k == 0)
            res.peak_osc_a = a, res.peak_freq_hz = fr[k];
    }
    res.stable = den_stable(&res.h);
    ml_err ce = {0};
    res.current_ok = design_check_current(&res.h, s->f1, s->f2, s->bias_a, s->amp, &ce) == ML_OK;
    if (!res.current_ok)
        snprintf(res.why, sizeof res.why, "%s", ce.msg);
    else if (!res.stable)
        snprintf(res.why, sizeof res.why, "the fitted H(s) has a pole in the right half-plane");
    *r = res;
    return ML_OK;
}

static ml_status design_run(const mount_params *p, const design_spec *s, design_kind kind, design_result *r,
                            ml_err *e)
{
    if (kind == KIND_TRANSMISSIBILITY ? !(s->zeta >= 0) || !(s->zeta < 1) : !(s->zeta > 0) || !isfinite(s->zeta))
        return ml_err_set(e, ML_EINVAL,
                          kind == KIND_TRANSMISSIBILITY
                              ? "design: zeta_Tr %g is not a factor in [0, 1) (0: a 100%% reduction)"
                              : "design: zeta %g is not a positive factor",
                          s->zeta);
    if (!(s->f1 > 0) || !(s->f2 > s->f1) || !isfinite(s->f2))
        return ml_err_set(e, ML_EINVAL, "design: band [%g, %g] Hz is not 0 < f1 < f2", s->f1, s->f2);
    if (!(s->bias_a > 0) || !isfinite(s->bias_a))
        return ml_err_set(e, ML_EINVAL, "design: bias %g A is not positive", s->bias_a);
    if (!(s->amp >= 0) || !isfinite(s->amp))
        return ml_err_set(e, ML_EINVAL, "design: amplitude %g is not >= 0", s->amp);
    if (s->nn != 0 || s->nd != 0) {
        if (s->nn < 0 || s->nd < s->nn || s->nd > SIM_CTRL_MAX)
            return ml_err_set(e, ML_EINVAL, "design: orders %d/%d are not 0 <= nn <= nd <= %d", s->nn, s->nd,
                              SIM_CTRL_MAX);
        return design_once(p, s, kind, s->nn, s->nd, r, e);
    }
    /* auto: the lowest equal order that is stable and within DESIGN_AUTO_TOL */
    design_result best;
    int have = 0;
    for (int o = 2; o <= SIM_CTRL_MAX; o++) {
        design_result t;
        ml_status st = design_once(p, s, kind, o, o, &t, e);
        if (st != ML_OK)
            continue;
        if (!have || (t.stable && !best.stable) || (t.stable == best.stable && t.achieved_err < best.achieved_err))
            best = t, have = 1;
        if (t.stable && t.achieved_err <= DESIGN_AUTO_TOL)
            break;
    }
    if (!have)
        return ml_err_set(e, ML_ENUMERIC, "design: no order from 2 to %d could be fitted", SIM_CTRL_MAX);
    *r = best;
    return ML_OK;
}

ml_status design_stiffness(const mount_params *p, const design_spec *s, design_result *r, ml_err *e)
{
    return design_run(p, s, KIND_STIFFNESS, r, e);
}

ml_status design_transmissibility(const mount_params *p, const design_spec *s, design_result *r, ml_err *e)
{
    return design_run(p, s, KIND_TRANSMISSIBILITY, r, e);
}
