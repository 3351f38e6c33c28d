/*
 * interfere.c - a fixed-frequency line in the steps' force residuals.
 *
 * Work: about 150 steps of 400-1200 samples.  One FFT per step for the
 * screen, a few hundred thousand complex rotations for the coherent search,
 * and a handful of sine fits per step for the joint fit: tens of
 * milliseconds for a session.
 */
#include "core/interfere.h"

#include <complex.h>
#include <gsl/gsl_fft_real.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/sine.h"

#define COARSE_DF 0.05   /* Hz: grid of the per-step sums (windows <= a few s: smooth on it) */
#define HALF_BAND 0.75   /* Hz: the coherent search around the screen's peak */

typedef struct istep {
    const double *t, *y;
    size_t n;
    double f;            /* the drive's frequency, Hz */
    double t0, dt;       /* first sample, spacing */
    double w;            /* 1/sigma^2 of the step's plain harmonic fit */
    double sigma;        /* that sigma, N */
    double *r0;          /* residual of the plain harmonic fit (no line) */
    double *e;           /* y minus the harmonics fitted to (y - line): the line plus noise */
} istep;

double interfere_value(double amp, double f_hz, double phase, double t)
{
    return amp * sin(2 * M_PI * f_hz * t + phase);
}

/* Harmonic fit of y - line (line given around t_ref as a sin + b cos);
 * out[m] = y - harmonics (so it still holds the line); *sig the fit's sigma. */
static ml_status harm_remove(const istep *s, int nharm, double a, double b, double fl, double t_ref, double *buf,
                             double *out, double *sig)
{
    double om = 2 * M_PI * fl;
    for (size_t m = 0; m < s->n; m++) {
        double x = om * (s->t[m] - t_ref);
        buf[m] = s->y[m] - (a * sin(x) + b * cos(x));
    }
    sine_fit f;
    ml_err e = {0};
    ml_status st = sine_fit_channel(s->t, buf, s->n, s->f, nharm, &f, &e);
    if (st != ML_OK)
        return st;
    double ow = 2 * M_PI * s->f;
    for (size_t m = 0; m < s->n; m++) {
        double v = f.offset;
        double complex u = cexp(I * ow * s->t[m]), z = u;
        for (int k = 0; k < nharm; k++, z *= u)
            v += cimag(f.ph[k] * z);
        out[m] = s->y[m] - v;
    }
    if (sig)
        *sig = f.sigma;
    return ML_OK;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n)
{
    if (n <= 0)
        return NAN;
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* Sum over the samples of x[m]*e^{-j 2 pi f (t_m - t0)} (uniform spacing). */
static double complex dft_at(const istep *s, const double *x, double f)
{
    double complex z = 1, rot = cexp(-I * 2 * M_PI * f * s->dt), acc = 0;
    for (size_t m = 0; m < s->n; m++) {
        acc += x[m] * z;
        z *= rot;
        if ((m & 63) == 63) /* re-anchor: no drift of |z| */
            z = cexp(-I * 2 * M_PI * f * (double)(m + 1) * s->dt);
    }
    return acc;
}

/* Solve the 3x3 symmetric system g x = b (Gauss with pivoting); inverse into inv. */
static int solve3(double g[3][3], double b[3], double x[3], double inv[3][3])
{
    double a[3][6];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 6; j++)
            a[i][j] = j < 3 ? g[i][j] : (j - 3 == i);
    for (int c = 0; c < 3; c++) {
        int p = c;
        for (int r = c + 1; r < 3; r++)
            if (fabs(a[r][c]) > fabs(a[p][c]))
                p = r;
        if (!(fabs(a[p][c]) > 0))
            return -1;
        for (int j = 0; j < 6; j++) {
            double t = a[c][j];
            a[c][j] = a[p][j];
            a[p][j] = t;
        }
        for (int r = 0; r < 3; r++) {
            if (r == c)
                continue;
            double f = a[r][c] / a[c][c];
            for (int j = 0; j < 6; j++)
                a[r][j] -= f * a[c][j];
        }
    }
    for (int i = 0; i < 3; i++) {
        double d = a[i][i];
        for (int j = 0; j < 3; j++)
            inv[i][j] = a[i][j + 3] / d;
    }
    for (int i = 0; i < 3; i++)
        x[i] = inv[i][0] * b[0] + inv[i][1] * b[1] + inv[i][2] * b[2];
    return 0;
}

ml_status interfere_find(const dataset *d, int nharm, interfere_line *out, ml_err *e)
{
    memset(out, 0, sizeof *out);
    size_t cap = ds_count_steps(d);
    istep *st = calloc(cap ? cap : 1, sizeof *st);
    size_t nmax = 0;
    for (size_t r = 0; r < d->nruns; r++)
        for (size_t i = 0; i < d->runs[r].nsteps; i++)
            nmax = d->runs[r].steps[i].n > nmax ? d->runs[r].steps[i].n : nmax;
    size_t nfft = 4096;
    while (nfft < 2 * nmax)
        nfft *= 2;
    double *buf = malloc(sizeof(double) * (nfft > nmax ? nfft : nmax)), *pw = calloc(nfft / 2 + 1, sizeof(double));
    double *sig = malloc(sizeof(double) * (cap ? cap : 1));
    double complex *coarse = NULL;
    ml_status rc = ML_OK;
    if (!st || !buf || !pw || !sig) {
        rc = ml_err_set(e, ML_ENOMEM, "interference: out of memory");
        goto done;
    }
    int ns = 0;
    double rate = 0, t_lo = INFINITY, t_hi = -INFINITY;
    for (size_t r = 0; r < d->nruns; r++) {
        const ds_run *run = &d->runs[r];
        if (run->test != TEST_STIFFNESS && run->test != TEST_ACTUATOR)
            continue;
        for (size_t i = 0; i < run->nsteps; i++) {
            const ds_step *dst = &run->steps[i];
            if (dst->n < 64 || !(dst->t[dst->n - 1] > dst->t[0]))
                continue;
            istep *s = &st[ns];
            s->t = dst->t;
            s->y = dst->force_n;
            s->n = dst->n;
            s->f = dst->freq_hz;
            s->t0 = dst->t[0];
            s->dt = (dst->t[dst->n - 1] - dst->t[0]) / (double)(dst->n - 1);
            if (rate == 0)
                rate = 1 / s->dt;
            if (fabs(1 / s->dt - rate) > 0.01 * rate) /* one sample rate: one set of bins */
                continue;
            s->r0 = malloc(sizeof(double) * s->n);
            s->e = malloc(sizeof(double) * s->n);
            if (!s->r0 || !s->e) {
                free(s->r0);
                free(s->e);
                s->r0 = s->e = NULL;
                rc = ml_err_set(e, ML_ENOMEM, "interference: out of memory");
                goto done;
            }
            double sg;
            if (harm_remove(s, nharm, 0, 0, 0, 0, buf, s->r0, &sg) != ML_OK || !(sg > 0)) {
                free(s->r0);
                free(s->e);
                s->r0 = s->e = NULL;
                continue;
            }
            s->sigma = sg;
            s->w = 1 / (sg * sg);
            sig[ns] = sg;
            t_lo = fmin(t_lo, s->t[0]);
            t_hi = fmax(t_hi, s->t[s->n - 1]);
            ns++;
        }
    }
    out->nsteps = ns;
    if (ns < 2) {
        rc = ml_err_set(e, ML_EINVAL, "interference: fewer than two usable steps");
        goto done;
    }
    double f_hi = 0.5 * rate - 2, span = t_hi - t_lo, dsum = 0;
    for (int i = 0; i < ns; i++)
        dsum += st[i].w * (double)st[i].n / 2;
    double trials = fmax((f_hi - INTERFERE_F_MIN) * span, 1);
    out->threshold = 2 * log(trials) + INTERFERE_MARGIN;
    out->amp_limit = sqrt(out->threshold / dsum);
    out->sigma_raw = out->sigma_clean = median(sig, ns);

    /* 1. the incoherent screen */
    for (int i = 0; i < ns; i++) {
        memset(buf, 0, sizeof(double) * nfft);
        memcpy(buf, st[i].r0, sizeof(double) * st[i].n);
        gsl_fft_real_radix2_transform(buf, 1, nfft);
        double norm = st[i].w / (double)st[i].n;
        for (size_t k = 1; k < nfft / 2; k++)
            pw[k] += (buf[k] * buf[k] + buf[nfft - k] * buf[nfft - k]) * norm;
    }
    double best = -INFINITY;
    size_t kbest = 0;
    for (size_t k = 1; k < nfft / 2; k++) {
        double f = (double)k * rate / (double)nfft;
        if (f < INTERFERE_F_MIN || f > f_hi)
            continue;
        if (pw[k] > best) {
            best = pw[k];
            kbest = k;
        }
    }
    out->zscore = (best - ns) / sqrt((double)ns);
    if (!(out->zscore >= INTERFERE_Z))
        goto done;
    out->candidate = 1;
    double f0 = (double)kbest * rate / (double)nfft;

    /* 2. coherent: per-step sums on a coarse grid, interpolated onto a fine one */
    int nc = (int)ceil(2 * HALF_BAND / COARSE_DF) + 4;
    double g0 = f0 - HALF_BAND - COARSE_DF;
    coarse = malloc(sizeof(double complex) * (size_t)nc * (size_t)ns);
    if (!coarse) {
        rc = ml_err_set(e, ML_ENOMEM, "interference: out of memory");
        goto done;
    }
    for (int i = 0; i < ns; i++)
        for (int j = 0; j < nc; j++)
            coarse[(size_t)i * nc + j] = dft_at(&st[i], st[i].r0, g0 + j * COARSE_DF);
    double dfine = 1 / (8 * span), fbest = f0, pbest = -1;
    for (double f = f0 - HALF_BAND; f <= f0 + HALF_BAND; f += dfine) {
        double x = (f - g0) / COARSE_DF;
        int j = (int)floor(x) - 1;
        if (j < 0)
            j = 0;
        if (j > nc - 4)
            j = nc - 4;
        double u = x - j, l0 = (u - 1) * (u - 2) * (u - 3) / -6.0, l1 = u * (u - 2) * (u - 3) / 2.0,
               l2 = u * (u - 1) * (u - 3) / -2.0, l3 = u * (u - 1) * (u - 2) / 6.0;
        double complex c = 0;
        for (int i = 0; i < ns; i++) {
            const double complex *cs = &coarse[(size_t)i * nc + j];
            double complex sv = l0 * cs[0] + l1 * cs[1] + l2 * cs[2] + l3 * cs[3];
            c += st[i].w * cexp(-I * 2 * M_PI * f * st[i].t0) * sv;
        }
        double p = creal(c) * creal(c) + cimag(c) * cimag(c);
        if (p > pbest) {
            pbest = p;
            fbest = f;
        }
    }

    /* 3. the joint fit: harmonics per step and (a, b, f) around t_ref */
    double t_ref = 0.5 * (t_lo + t_hi), a = 0, b = 0, fl = fbest, cov[3][3] = {{0}};
    {
        double complex c = 0;
        for (int i = 0; i < ns; i++)
            c += st[i].w * cexp(-I * 2 * M_PI * fl * (st[i].t0 - t_ref)) * dft_at(&st[i], st[i].r0, fl);
        c /= dsum;
        b = creal(c);
        a = -cimag(c);
    }
    double chi2_line = 0;
    for (int it = 0; it < 8; it++) {
        for (int i = 0; i < ns; i++)
            if (harm_remove(&st[i], nharm, a, b, fl, t_ref, buf, st[i].e, NULL) != ML_OK)
                memcpy(st[i].e, st[i].r0, sizeof(double) * st[i].n);
        double g[3][3] = {{0}}, rhs[3] = {0}, dx[3];
        chi2_line = 0;
        for (int i = 0; i < ns; i++) {
            const istep *s = &st[i];
            for (size_t m = 0; m < s->n; m++) {
                double tt = s->t[m] - t_ref, x = 2 * M_PI * fl * tt, sn = sin(x), cs = cos(x);
                double res = s->e[m] - (a * sn + b * cs);
                double j[3] = {sn, cs, 2 * M_PI * tt * (a * cs - b * sn)};
                for (int p = 0; p < 3; p++) {
                    rhs[p] += s->w * j[p] * res;
                    for (int q = 0; q < 3; q++)
                        g[p][q] += s->w * j[p] * j[q];
                }
                chi2_line += s->w * res * res;
            }
        }
        if (solve3(g, rhs, dx, cov) != 0)
            break;
        a += dx[0];
        b += dx[1];
        fl += dx[2];
        if (fabs(dx[2]) < 1e-9 && fabs(dx[0]) + fabs(dx[1]) < 1e-9 * (fabs(a) + fabs(b)))
            break;
    }
    double chi2_0 = 0;
    for (int i = 0; i < ns; i++) {
        const istep *s = &st[i];
        double ss = 0;
        for (size_t m = 0; m < s->n; m++) {
            chi2_0 += s->w * s->r0[m] * s->r0[m];
            double x = 2 * M_PI * fl * (s->t[m] - t_ref), res = s->e[m] - (a * sin(x) + b * cos(x));
            ss += res * res;
        }
        sig[i] = sqrt(ss / (double)(s->n > (size_t)(2 * nharm + 4) ? s->n - (size_t)(2 * nharm + 4) : 1));
    }
    out->dchi2 = chi2_0 - chi2_line;
    double amp = hypot(a, b), ph_ref = atan2(b, a);
    /* absolute phase: amp*sin(w (t - t_ref) + ph_ref) = amp*sin(w t + ph_ref - w t_ref) */
    double ph = remainder(ph_ref - 2 * M_PI * fl * t_ref, 2 * M_PI);
    /* errors: d amp = (a da + b db)/amp, d ph_ref = (a db - b da)/amp^2, d ph = d ph_ref - 2 pi t_ref df */
    double ja[3] = {a / amp, b / amp, 0}, jp[3] = {-b / (amp * amp), a / (amp * amp), -2 * M_PI * t_ref};
    double va = 0, vp = 0;
    for (int p = 0; p < 3; p++)
        for (int q = 0; q < 3; q++) {
            va += ja[p] * cov[p][q] * ja[q];
            vp += jp[p] * cov[p][q] * jp[q];
        }
    out->amp = amp;
    out->f_hz = fl;
    out->phase = ph;
    out->se_amp = sqrt(fmax(va, 0));
    out->se_f = sqrt(fmax(cov[2][2], 0));
    out->se_phase = sqrt(fmax(vp, 0));
    out->sigma_clean = median(sig, ns);

    /* 4. one line in every step: each step's own (a, b) against the common one,
     * where no drive harmonic shares the line's frequency */
    double cons = 0;
    int ncons = 0;
    for (int i = 0; i < ns; i++) {
        const istep *s = &st[i];
        double tw = s->dt * (double)s->n, near = 1.5 / tw;
        int clash = fl < near;
        for (int k = 1; k <= nharm && !clash; k++)
            clash = fabs(fl - k * s->f) < near;
        if (clash)
            continue;
        double complex c = dft_at(s, s->e, fl) * cexp(-I * 2 * M_PI * fl * (s->t0 - t_ref)) / ((double)s->n / 2);
        double complex c_all = b - I * a;
        double dd = cabs(c - c_all);
        cons += dd * dd * s->w * (double)s->n / 2 / 2;
        ncons++;
    }
    out->consistency = ncons > 1 ? cons / (ncons - 1) : NAN;
    out->found = out->dchi2 > out->threshold && amp > 3 * out->se_amp && fl > INTERFERE_F_MIN && fl < f_hi &&
                 !(out->consistency > 3);
done:
    for (int i = 0; st && i < (int)cap; i++) {
        free(st[i].r0);
        free(st[i].e);
    }
    free(st);
    free(buf);
    free(pw);
    free(sig);
    free(coarse);
    return rc;
}
