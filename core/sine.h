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
 * Pure and allocation-free: the caller passes a workspace.
 */
#ifndef ML_SINE_H
#define ML_SINE_H

#include <complex.h>
#include <stddef.h>

#include "core/ml_err.h"

#define SINE_MAX_HARM 5

typedef struct sine_fit {
    int nharm;                          /* harmonics fitted, 1..SINE_MAX_HARM */
    double offset;                      /* c0, channel units */
    double complex ph[SINE_MAX_HARM];   /* phasor of harmonic k+1 (sin reference), peak */
    double se[SINE_MAX_HARM];           /* standard error of Re and of Im of ph[k] (each) */
    double sigma;                       /* residual RMS (noise estimate), channel units */
    double thd;                         /* sqrt(sum_{k>=2}|ph_k|^2)/|ph_1| */
    size_t n;                           /* samples used */
} sine_fit;

/* Fit channel y[0..n) sampled at times t[0..n) (s) with fundamental freq_hz.
 * nharm in 1..SINE_MAX_HARM.  Needs n > 2*nharm+1 and at least ~1 cycle;
 * refuses (ML_EINVAL) otherwise or when the design is singular. */
ml_status sine_fit_channel(const double *t, const double *y, size_t n, double freq_hz, int nharm,
                           sine_fit *out, ml_err *e);

/* Ratio of two fitted phasors num/den (e.g. force over displacement) with
 * its standard error (first-order propagation, independent channels),
 * for harmonic index k (0 = fundamental) of num against den's fundamental. */
double complex sine_ratio(const sine_fit *num, int k, const sine_fit *den, double *se);

#endif
