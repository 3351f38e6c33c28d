/*
 * interfere.h - a fixed-frequency line on the force channel (effects.md's
 * `interference`: mains hum, a pump), found in the sweep steps' residuals.
 *
 * The line amp*sin(2*pi*f_i*t + phase) rides on the session clock, not on
 * the drive: it is not in any transfer function, only in the samples.  Each
 * step's force is fitted with the drive's harmonics (core/sine); what is left
 * holds the line at the same absolute frequency, amplitude and phase in
 * every step.  The search:
 *
 *  1. incoherent: the residuals' periodograms (zero-padded FFT, 4096
 *     points), each normalised by its step's noise, summed over the steps;
 *     under pure noise the sum at a frequency is Gamma(N, 1) for N steps, so
 *     a peak is a candidate at z = (P - N)/sqrt(N) >= INTERFERE_Z;
 *  2. coherent: around the peak, one line with one phase across every step
 *     (the session clock ties them together): the frequency resolution is
 *     then 1/(session length), not 1/(window), found on a fine grid;
 *  3. joint least squares: the drive's harmonics of every step and the
 *     line's (amp, f_i, phase) fitted together by variable projection (each
 *     step's harmonics eliminated exactly: a line on a step's harmonic is
 *     shared fairly, that step weighing little), every step weighed alike
 *     and then by its noise with the line out (a strong line inflates the
 *     sigma of the steps that show it), with standard errors from the
 *     weighted normal equations;
 *  4. accepted when the line's chi-square reduction on the samples beats the
 *     look-elsewhere threshold 2 ln(trials) + INTERFERE_MARGIN (trials: the
 *     independent frequencies searched, range x session length) and the
 *     steps agree with one line: each step's own least-squares (a, b) on the
 *     same projected regressors, weighed by its information (a harmonic of
 *     the drive that happens to sit at one frequency in a few steps does
 *     not agree).
 *
 * Pure computation on the caller's dataset (stiffness and actuator steps);
 * allocates scratch and frees it.  Units: N, Hz, rad, s.
 */
#ifndef ML_INTERFERE_H
#define ML_INTERFERE_H

#include "core/dataset.h"
#include "core/ml_err.h"

#define INTERFERE_Z 8.0       /* incoherent screen, standard deviations of the summed periodogram */
#define INTERFERE_MARGIN 20.0 /* chi-square beyond the look-elsewhere term */
#define INTERFERE_F_MIN 0.8   /* Hz: the catalogue's 1 Hz with room for the estimate's error */
#define INTERFERE_F_EDGE 0.2  /* Hz: the search stops this far below half the sample rate */

typedef struct interfere_line {
    int found;               /* 1: accepted (amp, f_hz, phase meaningful) */
    int candidate;           /* 1: the incoherent screen found a peak (f_hz its place) */
    double amp, f_hz, phase; /* N, Hz, rad: amp*sin(2*pi*f_hz*t + phase), t the session clock */
    double se_amp, se_f, se_phase;
    double dchi2;                  /* chi-square reduction of the line on the samples */
    double threshold;              /* what dchi2 had to beat */
    double zscore;                 /* the incoherent peak, sigmas */
    double consistency;            /* chi2/dof of the steps' own estimates about the one line (~1) */
    double amp_limit;              /* the smallest amplitude this session could have found, N */
    double sigma_raw, sigma_clean; /* median per-step force residual RMS before/after removal, N */
    int nsteps;                    /* steps searched */
} interfere_line;

/* Search the stiffness and actuator steps of d (force channel) for a line
 * between INTERFERE_F_MIN and INTERFERE_F_EDGE below the Nyquist frequency
 * (on a harmonic of some steps or not, below the lowest drive or not), with the
 * drive's harmonics 1..nharm fitted in each step.  Always fills *out
 * (found = 0 when there is none, amp_limit always); ML_EINVAL when no step
 * is usable, ML_ENOMEM. */
ml_status interfere_find(const dataset *d, int nharm, interfere_line *out, ml_err *e);

/* The line's value at session time t (s), N. */
double interfere_value(double amp, double f_hz, double phase, double t);

#endif
