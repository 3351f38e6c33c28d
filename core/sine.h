/*
 * sine.h - multi-harmonic least-squares sine fits of sampled channels.
 *
 * Fits y(t) = c0 + sum_{k=1..nh} (a_k cos(k w t) + b_k sin(k w t)) at a known
 * fundamental w to n samples (any spacing, any window length; integer cycles
 * are not required), and reports each harmonic as a phasor with its standard
 * error estimated from the residual.  Phasor convention throughout the
 * project: a signal Y*sin(w t + phi) has phasor Y*e^{j*phi} (peak amplitude,
 * phase relative to sin), so a transfer function is the ratio of phasors.
 *
 * Pure and allocation-free: one pass over the samples building the normal
 * equations (at most 11 unknowns), solved on the stack; the caller provides
 * only the samples and the result struct.
 */
#ifndef ML_SINE_H
#define ML_SINE_H

#include <complex.h>
#include <stddef.h>

#include "core/ml_err.h"

#define SINE_MAX_HARM 5

typedef struct sine_fit {
    int nharm;                        /* harmonics fitted, 1..SINE_MAX_HARM */
    double offset;                    /* c0, channel units */
    double complex ph[SINE_MAX_HARM]; /* phasor of harmonic k+1 (sin reference), peak */
    double se[SINE_MAX_HARM];         /* standard error of ph[k] per component: the
                                           root mean square of the Re and Im standard
                                           errors, sqrt((var_re + var_im)/2), so that
                                           E|error|^2 = 2*se^2 exactly (docs/analysis.md) */
    double var_re[SINE_MAX_HARM];     /* variance of Re ph[k], channel units^2 */
    double var_im[SINE_MAX_HARM];     /* variance of Im ph[k] */
    double cov_reim[SINE_MAX_HARM];   /* covariance of Re and Im of ph[k] */
    double sigma;                     /* residual RMS (noise estimate), channel units */
    double thd;                       /* sqrt(sum_{k>=2}|ph_k|^2)/|ph_1| */
    size_t n;                         /* samples used */
} sine_fit;

/* Fit channel y[0..n) sampled at times t[0..n) (s, rising) with fundamental
 * freq_hz.  nharm in 1..SINE_MAX_HARM.  Needs n > 2*nharm+1 and a window of
 * at least 0.75 cycle; refuses (ML_EINVAL) otherwise, on a non-finite sample,
 * or when the design is singular (a harmonic at Nyquist, say).  Phases refer
 * to t = 0 (not to the window's start).  Variances are sigma^2 (A^T A)^{-1},
 * sigma^2 = RSS/(n - 2*nharm - 1): honest for white noise.  Example:
 *     sine_fit f;
 *     if (sine_fit_channel(st->t, st->force_n, st->n, st->freq_hz, 5, &f, &e) != ML_OK) ...
 *     double amp = cabs(f.ph[0]), phase = carg(f.ph[0]);   (N, rad) */
ml_status sine_fit_channel(const double *t, const double *y, size_t n, double freq_hz, int nharm, sine_fit *out,
                           ml_err *e);

/* Ratio of two fitted phasors num/den (e.g. force over displacement) with
 * its standard error (first-order propagation, independent channels),
 * for harmonic index k (0 = fundamental) of num against den's fundamental.
 * *se (may be NULL) is per component in the sense of sine_fit.se:
 * se^2 = (se_num^2 + |ratio|^2 se_den^2)/|den|^2.  k < num->nharm. */
double complex sine_ratio(const sine_fit *num, int k, const sine_fit *den, double *se);

#endif
