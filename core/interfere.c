/*
 * interfere.c - a fixed-frequency line in the steps' force residuals.
 *
 * Work: about 150 steps of 400-1200 samples.  One FFT per step for the
 * screen, a few hundred thousand complex rotations for the coherent search,
 * and three sine fits per step for each Gauss-Newton step of the joint fit
 * (two passes of 3-5 steps): about a tenth of a second for a session.
 */
#include "core/interfere.h"

#include <complex.h>
#include <gsl/gsl_fft_real.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/sine.h"

#define COARSE_DF 0.05      /* Hz: grid of the per-step sums (windows <= a few s: smooth on it) */
#define HALF_BAND 0.75      /* Hz: the coherent search around the screen's peak */
#define INTERFERE_ITER 12   /* Gauss-Newton steps of the joint fit (3-5 from the coherent peak) */
#define INTERFERE_KEEP 0.05 /* a step's line regressors keep this much (det, of (n/2)^2) off its harmonics */

typedef struct istep {
    const double *t, *y;
    size_t n;
    double f;      /* the drive's frequency, Hz */
    double t0, dt; /* first sample, spacing */
    double w;      /* 1/sigma^2 of the step's plain harmonic fit */
    double sigma;  /* that sigma, N */
    double *r0;    /* residual of the plain harmonic fit (no line) */
} istep;

double interfere_value(double amp, double f_hz, double phase, double t)
{
    return amp * sin(2 * M_PI * f_hz * t + phase);
}

/* out = x minus its fit by the step's drive harmonics 1..nharm and an offset:
 * x projected off the harmonic span (P x, least squares, core/sine).  P y is
 * the plain residual; P of the line's regressors is what of them a step can
 * tell apart from its own harmonics.  *sig (may be NULL): the fit's sigma. */
static ml_status harm_project(const istep *s, int nharm, const double *x, double *out, double *sig)
{
    sine_fit f;
    ml_err e = {0};
    ml_status st = sine_fit_channel(s->t, x, s->n, s->f, nharm, &f, &e);
    if (st != ML_OK)
        return st;
    double ow = 2 * M_PI * s->f;
    for (size_t m = 0; m < s->n; m++) {
        double v = f.offset;
        double complex u = cexp(I * ow * s->t[m]), z = u;
        for (int k = 0; k < nharm; k++, z *= u)
            v += cimag(f.ph[k] * z);
        out[m] = x[m] - v;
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

/* The line's regressors at step s, around t_ref: bs[0] sin, bs[1] cos,
 * bs[2] P sin, bs[3] P cos, bs[4] P of the derivative in f of
 * a sin + b cos (harm_project). */
static ml_status line_basis(const istep *s, int nharm, double a, double b, double fl, double t_ref, double *bs[5])
{
    for (size_t m = 0; m < s->n; m++) {
        double tt = s->t[m] - t_ref, x = 2 * M_PI * fl * tt, sn = sin(x), cs = cos(x);
        bs[0][m] = sn;
        bs[1][m] = cs;
        bs[4][m] = 2 * M_PI * tt * (a * cs - b * sn);
    }
    ml_status st = harm_project(s, nharm, bs[0], bs[2], NULL);
    if (st == ML_OK)
        st = harm_project(s, nharm, bs[1], bs[3], NULL);
    if (st == ML_OK)
        st = harm_project(s, nharm, bs[4], bs[4], NULL);
    return st;
}

/* Gauss-Newton on (a, b, f) of the line around t_ref against the steps'
 * plain residuals r0, their harmonics eliminated (line_basis), weights
 * s->w; *a, *b, *f start and end it, cov the last step's inverse normal
 * matrix.  Returns the weighted chi-square of what the line leaves. */
static double joint_fit(const istep *st, int ns, int nharm, double t_ref, double *a, double *b, double *f,
                        double cov[3][3], double *bs[5])
{
    double chi2 = 0;
    int conv = 0;
    for (int it = 0; it < INTERFERE_ITER && !conv; it++) {
        double g[3][3] = {{0}}, rhs[3] = {0}, dx[3];
        chi2 = 0;
        for (int i = 0; i < ns; i++) {
            const istep *s = &st[i];
            if (line_basis(s, nharm, *a, *b, *f, t_ref, bs) != ML_OK)
                continue; /* a step whose fit fails says nothing of the line */
            for (size_t m = 0; m < s->n; m++) {
                double j[3] = {bs[2][m], bs[3][m], bs[4][m]};
                double res = s->r0[m] - (*a * j[0] + *b * j[1]);
                for (int p = 0; p < 3; p++) {
                    rhs[p] += s->w * j[p] * res;
                    for (int q = 0; q < 3; q++)
                        g[p][q] += s->w * j[p] * j[q];
                }
                chi2 += s->w * res * res;
            }
        }
        if (solve3(g, rhs, dx, cov) != 0)
            break;
        *a += dx[0];
        *b += dx[1];
        *f += dx[2];
        conv = fabs(dx[2]) < 1e-9 && fabs(dx[0]) + fabs(dx[1]) <= 1e-9 * (fabs(*a) + fabs(*b));
    }
    return chi2;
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
    double *bs[5] = {NULL};
    for (int k = 0; k < 5; k++)
        bs[k] = malloc(sizeof(double) * (nmax ? nmax : 1));
    ml_status rc = ML_OK;
    if (!st || !buf || !pw || !sig || !bs[0] || !bs[1] || !bs[2] || !bs[3] || !bs[4]) {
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
            if (!s->r0) {
                free(s->r0);
                s->r0 = NULL;
                rc = ml_err_set(e, ML_ENOMEM, "interference: out of memory");
                goto done;
            }
            double sg;
            if (harm_project(s, nharm, s->y, s->r0, &sg) != ML_OK || !(sg > 0)) {
                free(s->r0);
                s->r0 = NULL;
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
    double f_hi = 0.5 * rate - INTERFERE_F_EDGE, span = t_hi - t_lo, dsum = 0;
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
    /* The steps' own sigmas hold the line itself: a strong line in a step
     * whose harmonics cannot take it inflates its sigma, and weighing by it
     * would leave the line to the steps that hide it (issue 22: a 3 N line
     * on harmonics of some steps was found 0.14 Hz off).  So the search and
     * the first fit weigh every step alike, the second by the noise left
     * once the line is out. */
    double w_all = 1 / (out->sigma_raw * out->sigma_raw), dsum_all = 0;
    for (int i = 0; i < ns; i++) {
        st[i].w = w_all;
        dsum_all += w_all * (double)st[i].n / 2;
    }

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
    double f_from = fmax(f0 - HALF_BAND, 0.5 * INTERFERE_F_MIN), f_to = fmin(f0 + HALF_BAND, 0.5 * rate);
    for (double f = f_from; f <= f_to; f += dfine) {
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

    /* 3. the joint fit of every step's harmonics and the one line (a, b, f)
     * around t_ref, by variable projection: the harmonics are eliminated
     * exactly (the line's regressors projected off each step's harmonic
     * span) and (a, b, f) fitted by Gauss-Newton to the plain residuals.  A
     * step whose harmonic shares the line's frequency then weighs nothing
     * for it by itself.  (Alternating the two fits, as before, converged
     * slowly there and left the line short: issue 22, a line on the 5 Hz
     * steps' 2nd harmonic came out at 0.6 of its amplitude, the steps
     * disagreed with it and the session was unexplained.) */
    double t_ref = 0.5 * (t_lo + t_hi), a = 0, b = 0, fl = fbest, cov[3][3] = {{0}};
    {
        double complex c = 0;
        for (int i = 0; i < ns; i++)
            c += st[i].w * cexp(-I * 2 * M_PI * fl * (st[i].t0 - t_ref)) * dft_at(&st[i], st[i].r0, fl);
        c /= dsum_all;
        b = creal(c);
        a = -cimag(c);
    }
    double chi2_line = 0;
    for (int pass = 0; pass < 2; pass++) {
        if (pass == 1) /* reweigh: each step by its noise with the line out */
            for (int i = 0; i < ns; i++) {
                istep *s = &st[i];
                if (line_basis(s, nharm, a, b, fl, t_ref, bs) != ML_OK)
                    continue;
                double ss = 0;
                for (size_t m = 0; m < s->n; m++) {
                    double res = s->r0[m] - (a * bs[2][m] + b * bs[3][m]);
                    ss += res * res;
                }
                size_t dof = s->n > (size_t)(2 * nharm + 4) ? s->n - (size_t)(2 * nharm + 4) : 1;
                double sg = sqrt(ss / (double)dof);
                if (sg > 0)
                    s->w = 1 / (sg * sg);
            }
        chi2_line = joint_fit(st, ns, nharm, t_ref, &a, &b, &fl, cov, bs);
    }
    /* What the line leaves per step, and (4.) each step's own least-squares
     * (a, b) on the same projected regressors against the common one: its
     * deviation weighed by the step's own information (a step whose
     * harmonics share the line's frequency has little, and says little).
     * A DFT of the step's window, as before, leaked a strong line's other
     * half into it and made the steps disagree with the very line they hold. */
    double chi2_0 = 0, cons = 0;
    int ncons = 0;
    for (int i = 0; i < ns; i++) {
        const istep *s = &st[i];
        double ss = 0, g11 = 0, g12 = 0, g22 = 0, r1 = 0, r2 = 0;
        int have = line_basis(s, nharm, a, b, fl, t_ref, bs) == ML_OK;
        for (size_t m = 0; m < s->n; m++) {
            chi2_0 += s->w * s->r0[m] * s->r0[m];
            double ps = have ? bs[2][m] : 0, pc = have ? bs[3][m] : 0, res = s->r0[m] - (a * ps + b * pc);
            ss += res * res;
            g11 += ps * ps, g12 += ps * pc, g22 += pc * pc;
            r1 += ps * s->r0[m], r2 += pc * s->r0[m];
        }
        sig[i] = sqrt(ss / (double)(s->n > (size_t)(2 * nharm + 4) ? s->n - (size_t)(2 * nharm + 4) : 1));
        double det = g11 * g22 - g12 * g12, half = (double)s->n / 2;
        if (!have || !(det > INTERFERE_KEEP * half * half))
            continue; /* the step cannot tell the line from its harmonics (or, low, from its offset) */
        /* nor judge it near a drive harmonic: there a fundamental of 100 N
           that moves at all in its window (a drift, settling) leaks more
           than a weak line (a virtual-rig session: one 54 Hz step put a 55 Hz
           line's consistency at 3.7, every other step at 1) */
        double tw = s->dt * (double)s->n, near = 1.5 / tw;
        int clash = fl < near;
        for (int k = 1; k <= nharm && !clash; k++)
            clash = fabs(fl - k * s->f) < near;
        if (clash)
            continue;
        double da = (g22 * r1 - g12 * r2) / det - a, db = (g11 * r2 - g12 * r1) / det - b;
        cons += s->w * (g11 * da * da + 2 * g12 * da * db + g22 * db * db) / 2;
        ncons++;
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

    out->consistency = ncons > 1 ? cons / (ncons - 1) : NAN;
    out->found = out->dchi2 > out->threshold && amp > 3 * out->se_amp && fl > INTERFERE_F_MIN && fl < f_hi &&
                 !(out->consistency > 3);
done:
    for (int i = 0; st && i < (int)cap; i++) {
        free(st[i].r0);
    }
    free(st);
    free(buf);
    free(pw);
    free(sig);
    free(coarse);
    for (int k = 0; k < 5; k++)
        free(bs[k]);
    return rc;
}
