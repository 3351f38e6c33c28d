/*
 * sine.c - multi-harmonic linear least squares at a known frequency.
 *
 * The workload: every recorded sweep step (about 1000 samples, three or
 * four channels) is fitted once on import and again by the diagnosis, and
 * the console fits the live window several times a second.  So the fit is
 * one pass over the samples with no allocation: the normal equations of the
 * m = 2*nharm + 1 unknowns (m <= 11) are accumulated on the stack and solved
 * by Cholesky.
 *
 * Why normal equations are safe here: the columns are an offset and
 * cos/sin of k*w*t, which over a window of a cycle or more are close to
 * orthogonal (cond(A) is a few, cond(A^T A) its square), so the squaring
 * costs at most a couple of digits.  Time is centred on the window's middle
 * so that the trigonometric arguments stay small for long records whose
 * timestamps are large; the phase is rotated back to the absolute time
 * origin afterwards.  The samples are shifted by y[0] before accumulating so
 * that a large offset (a 1 A bias, a preload) does not dominate y^T y in the
 * residual sum; when the one-pass residual still loses too many digits to
 * cancellation (an almost noiseless record) a second, exact pass is made.
 */
#include "core/sine.h"

#include <float.h>
#include <math.h>
#include <string.h>

#define SINE_M (2 * SINE_MAX_HARM + 1)
#define SINE_ANCHOR 32 /* samples between exact sincos anchors */

/* The basis at one centred time: a[0] = 1, a[2k-1] = cos(k th), a[2k] = sin(k th). */
static void sine_basis(double th, int nharm, double *a)
{
    double c1, s1;
    sincos(th, &s1, &c1);
    double c = c1, s = s1;
    a[0] = 1.0;
    for (int k = 1; k <= nharm; k++) {
        a[2 * k - 1] = c;
        a[2 * k] = s;
        double cn = c * c1 - s * s1;
        s = s * c1 + c * s1;
        c = cn;
    }
}

/* In-place Cholesky of the m x m symmetric matrix g (lower triangle used).
 * Returns -1 when a pivot falls below rel_tol times g[0][0] (= n, the
 * constant column's norm: every column has unit scale, so a column that
 * nearly vanishes, an aliased harmonic, is caught as well as a dependent one). */
static int sine_cholesky(double g[SINE_M][SINE_M], int m, double rel_tol)
{
    const double scale = g[0][0];
    for (int j = 0; j < m; j++) {
        double d = g[j][j];
        for (int k = 0; k < j; k++)
            d -= g[j][k] * g[j][k];
        if (!(d > rel_tol * scale))
            return -1;
        d = sqrt(d);
        g[j][j] = d;
        for (int i = j + 1; i < m; i++) {
            double v = g[i][j];
            for (int k = 0; k < j; k++)
                v -= g[i][k] * g[j][k];
            g[i][j] = v / d;
        }
    }
    return 0;
}

/* Solve L L^T x = b in place (b becomes x). */
static void sine_chol_solve(double l[SINE_M][SINE_M], int m, double *b)
{
    for (int i = 0; i < m; i++) {
        double v = b[i];
        for (int k = 0; k < i; k++)
            v -= l[i][k] * b[k];
        b[i] = v / l[i][i];
    }
    for (int i = m - 1; i >= 0; i--) {
        double v = b[i];
        for (int k = i + 1; k < m; k++)
            v -= l[k][i] * b[k];
        b[i] = v / l[i][i];
    }
}

/* The sums that make A^T A and A^T y.  Products of the basis functions are
 * themselves harmonics (cos j cos k = (cos(j-k) + cos(j+k))/2, ...), so the
 * Gram matrix needs only sum cos(m th), sum sin(m th) for m <= 2*nharm:
 * 2*(2*nharm) running sums per sample instead of (m^2 + m)/2. */
typedef struct sine_sums {
    double c[2 * SINE_MAX_HARM + 1], s[2 * SINE_MAX_HARM + 1]; /* sum cos/sin(m th) */
    double yc[SINE_MAX_HARM + 1], ys[SINE_MAX_HARM + 1];       /* sum y cos/sin(k th); yc[0] = sum y */
    double yy;                                                 /* sum y^2 */
} sine_sums;

static inline __attribute__((always_inline)) void sine_accumulate(const double *t, const double *y, size_t n,
                                                                  double w, double t0, double y0, const int nh,
                                                                  sine_sums *sm)
{
    double c[2 * SINE_MAX_HARM + 1] = {0}, s[2 * SINE_MAX_HARM + 1] = {0};
    double yc[SINE_MAX_HARM + 1] = {0}, ys[SINE_MAX_HARM + 1] = {0};
    double yy = 0.0;
    /* e^{j th} for evenly spaced samples by rotation (z <- z e^{j w dt}),
     * re-anchored with sincos every SINE_ANCHOR samples and wherever a
     * sample's time departs from the even grid by more than a few ulps of
     * the timestamps (below that the grid is as good as the timestamp
     * itself): the sincos was the loop's main cost.  Uneven times simply
     * fall back to sincos at every sample. */
    const double dt = (t[n - 1] - t[0]) / (double)(n - 1);
    const double tol = 8.0 * DBL_EPSILON * fmax(fabs(t[0]), fabs(t[n - 1]));
    double rs, rc;
    sincos(w * dt, &rs, &rc);
    double c1 = 1.0, s1 = 0.0, ta = 0.0;
    size_t ia = 0;
    for (size_t i = 0; i < n; i++) {
        /* Powers of z = e^{j th} by halving, z^m = z^(m/2) z^(m - m/2): a
         * dependency chain of depth log2(2 nh) rather than 2 nh. */
        double zc[2 * SINE_MAX_HARM + 1], zs[2 * SINE_MAX_HARM + 1];
        const double ti = t[i] - t0;
        if (i % SINE_ANCHOR == 0 || !(fabs(ti - (ta + (double)(i - ia) * dt)) <= tol)) {
            sincos(w * ti, &s1, &c1);
            ta = ti;
            ia = i;
        } else {
            const double cn = c1 * rc - s1 * rs;
            s1 = s1 * rc + c1 * rs;
            c1 = cn;
        }
        zc[1] = c1;
        zs[1] = s1;
#pragma GCC unroll 10
        for (int m = 2; m <= 2 * nh; m++) {
            const int h = m / 2, l = m - h;
            zc[m] = zc[h] * zc[l] - zs[h] * zs[l];
            zs[m] = zs[h] * zc[l] + zc[h] * zs[l];
        }
        const double yi = y[i] - y0;
        yy += yi * yi;
        yc[0] += yi;
        for (int k = 1; k <= 2 * nh; k++) {
            c[k] += zc[k];
            s[k] += zs[k];
        }
        for (int k = 1; k <= nh; k++) {
            yc[k] += yi * zc[k];
            ys[k] += yi * zs[k];
        }
    }
    for (int k = 0; k <= 2 * nh; k++)
        sm->c[k] = c[k], sm->s[k] = s[k];
    for (int k = 0; k <= nh; k++)
        sm->yc[k] = yc[k], sm->ys[k] = ys[k];
    sm->yy = yy;
}

/* Assemble the lower triangle of A^T A and A^T y from the sums; column
 * order 1, cos th, sin th, cos 2th, sin 2th, ... */
static void sine_gram(const sine_sums *sm, double n, int nharm, double g[SINE_M][SINE_M], double *aty)
{
    /* C(m), S(m) for any integer m: C(-m) = C(m), S(-m) = -S(m), C(0) = n. */
#define SC(m) ((m) == 0 ? n : sm->c[(m) < 0 ? -(m) : (m)])
#define SS(m) ((m) == 0 ? 0.0 : ((m) < 0 ? -sm->s[-(m)] : sm->s[(m)]))
    g[0][0] = n;
    aty[0] = sm->yc[0];
    for (int j = 1; j <= nharm; j++) {
        const int cj = 2 * j - 1, sj = 2 * j;
        g[cj][0] = SC(j);
        g[sj][0] = SS(j);
        aty[cj] = sm->yc[j];
        aty[sj] = sm->ys[j];
        for (int k = 1; k <= j; k++) {
            const int ck = 2 * k - 1, sk = 2 * k;
            g[cj][ck] = 0.5 * (SC(j - k) + SC(j + k));
            g[sj][sk] = 0.5 * (SC(j - k) - SC(j + k));
            g[sj][ck] = 0.5 * (SS(j + k) + SS(j - k)); /* sin j cos k */
            if (k < j)
                g[cj][sk] = 0.5 * (SS(j + k) - SS(j - k)); /* cos j sin k */
        }
    }
#undef SC
#undef SS
}

ml_status sine_fit_channel(const double *t, const double *y, size_t n, double freq_hz, int nharm, sine_fit *out,
                           ml_err *e)
{
    if (!t || !y || !out)
        return ml_err_set(e, ML_EINVAL, "sine fit: null argument");
    if (nharm < 1 || nharm > SINE_MAX_HARM)
        return ml_err_set(e, ML_EINVAL, "sine fit: %d harmonics requested (1..%d)", nharm, SINE_MAX_HARM);
    const int m = 2 * nharm + 1;
    if (n <= (size_t)m)
        return ml_err_set(e, ML_EINVAL, "sine fit: %zu samples for %d unknowns", n, m);
    if (!(isfinite(freq_hz) && freq_hz > 0.0))
        return ml_err_set(e, ML_EINVAL, "sine fit: frequency %g Hz is not positive", freq_hz);
    const double span = t[n - 1] - t[0];
    /* Less than ~a cycle leaves the offset and the fundamental's cosine
     * nearly collinear: the numbers would be noise-amplified guesses. */
    if (!(span * freq_hz >= 0.75))
        return ml_err_set(e, ML_EINVAL, "sine fit: window of %g s holds %.3g cycles at %g Hz (need about 1)", span,
                          span * freq_hz, freq_hz);

    const double w = 2.0 * M_PI * freq_hz;
    const double t0 = 0.5 * (t[0] + t[n - 1]);
    const double y0 = y[0];
    sine_sums sm;
    switch (nharm) { /* constant nh: each case unrolls into registers */
    case 1:
        sine_accumulate(t, y, n, w, t0, y0, 1, &sm);
        break;
    case 2:
        sine_accumulate(t, y, n, w, t0, y0, 2, &sm);
        break;
    case 3:
        sine_accumulate(t, y, n, w, t0, y0, 3, &sm);
        break;
    case 4:
        sine_accumulate(t, y, n, w, t0, y0, 4, &sm);
        break;
    default:
        sine_accumulate(t, y, n, w, t0, y0, 5, &sm);
        break;
    }
    const double yty = sm.yy;
    if (!isfinite(yty) || !isfinite(sm.c[1]) || !isfinite(sm.s[1]))
        return ml_err_set(e, ML_EINVAL, "sine fit: non-finite sample or time");
    double g[SINE_M][SINE_M];
    double aty[SINE_M];
    double a[SINE_M];
    sine_gram(&sm, (double)n, nharm, g, aty);

    double coef[SINE_M];
    memcpy(coef, aty, sizeof coef);
    if (sine_cholesky(g, m, 1e-10) != 0)
        return ml_err_set(e, ML_EINVAL,
                          "sine fit: singular design at %g Hz with %d harmonics over %zu samples "
                          "(aliased harmonic or too short a window)",
                          freq_hz, nharm, n);
    sine_chol_solve(g, m, coef);

    /* Residual sum of squares: one-pass form, exact second pass if it cancels. */
    double ctaty = 0.0;
    for (int r = 0; r < m; r++)
        ctaty += coef[r] * aty[r];
    double rss = yty - ctaty;
    if (!(rss > 1e-8 * yty)) {
        rss = 0.0;
        for (size_t i = 0; i < n; i++) {
            sine_basis(w * (t[i] - t0), nharm, a);
            double f = 0.0;
            for (int r = 0; r < m; r++)
                f += coef[r] * a[r];
            const double d = (y[i] - y0) - f;
            rss += d * d;
        }
    }
    const double s2 = rss / (double)(n - (size_t)m);

    /* The 2x2 blocks of (A^T A)^{-1} for each (cos, sin) pair: solve for
     * the two unit vectors of the pair. */
    memset(out, 0, sizeof *out);
    out->nharm = nharm;
    out->n = n;
    out->offset = coef[0] + y0;
    out->sigma = sqrt(s2);
    double p2 = 0.0;
    for (int k = 1; k <= nharm; k++) {
        const int ic = 2 * k - 1, is = 2 * k;
        double ec[SINE_M] = {0}, es[SINE_M] = {0};
        ec[ic] = 1.0;
        es[is] = 1.0;
        sine_chol_solve(g, m, ec);
        sine_chol_solve(g, m, es);
        const double vaa = ec[ic], vbb = es[is], vab = ec[is];
        /* a cos + b sin = Im{(b + j a) e^{j k w tc}}, and tc = t - t0. */
        double sr, cr;
        sincos(k * w * t0, &sr, &cr);
        const double complex pc = coef[is] + I * coef[ic];
        const double complex ph = pc * (cr - I * sr);
        /* Rotation maps (Re, Im) covariance by R S R^T: the trace is
         * invariant, so the mean variance needs no rotation; the full
         * components do. */
        const double vre = s2 * (cr * cr * vbb + sr * sr * vaa + 2.0 * cr * sr * vab);
        const double vim = s2 * (sr * sr * vbb + cr * cr * vaa - 2.0 * cr * sr * vab);
        const double cri = s2 * (cr * sr * (vaa - vbb) + (cr * cr - sr * sr) * vab);
        out->ph[k - 1] = ph;
        out->se[k - 1] = sqrt(0.5 * s2 * (vaa + vbb));
        out->var_re[k - 1] = vre;
        out->var_im[k - 1] = vim;
        out->cov_reim[k - 1] = cri;
        if (k >= 2)
            p2 += creal(ph) * creal(ph) + cimag(ph) * cimag(ph);
    }
    const double a1 = cabs(out->ph[0]);
    out->thd = a1 > 0.0 ? sqrt(p2) / a1 : 0.0;
    return ML_OK;
}

double complex sine_ratio(const sine_fit *num, int k, const sine_fit *den, double *se)
{
    const double complex d = den->ph[0];
    const double complex r = num->ph[k] / d;
    if (se) {
        /* First order: dR = dN/D - R dD/D.  With se^2 the mean of the Re and
         * Im variances, E|dR|^2 = (E|dN|^2 + |R|^2 E|dD|^2)/|D|^2 holds
         * exactly to first order whatever the shape of the covariances. */
        const double dd = creal(d) * creal(d) + cimag(d) * cimag(d);
        const double rr = creal(r) * creal(r) + cimag(r) * cimag(r);
        const double sn = num->se[k], sd = den->se[0];
        *se = sqrt((sn * sn + rr * sd * sd) / dd);
    }
    return r;
}
