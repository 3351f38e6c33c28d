/*
 * phasor.h - per-step analysis: measured transfer functions with standard errors.
 *
 * One recorded sweep step (a steady-state window of samples at one
 * frequency) becomes the numbers the thesis plots and the diagnosis and the
 * identification fit: the output's fundamental and harmonics 2..5 against
 * the input's fundamental, each a complex phasor with a standard error, and
 * the derived quantities of eqs. 2.14-2.18 (K', K'', |K|, phase, loss
 * factor, damping).  Given a model, it also holds the prediction and the
 * noise-normalised residual that effects.md's gap is made of.
 *
 * Which channels (physics.md, the rig's tests):
 *   stiffness, tuning   output force_n (N)           over input disp_mm (mm):   N/mm
 *   actuator            output force_n (N)           over input current_a (A):  N/A
 *   plunger             output extra "accel_ms2"     over input current_a (A):  (m/s^2)/A
 *   transmissibility    output force_n (N)           over input extra "fe_n" (N): 1
 *                       (extension: the engine force F_e; the current law I/F_e in ctrl)
 * Harmonic k of the output is divided by the input's fundamental (so h[1] is
 * the force's second harmonic per mm of displacement, not a ratio of second
 * harmonics).  The input amplitude is the measured one, never the set-point.
 *
 * Standard errors (docs/analysis.md): for a complex phasor the project
 * reports ONE number per harmonic, se, the root mean square of the Re and Im
 * standard errors: se^2 = (var(Re) + var(Im))/2.  Then E|error|^2 = 2 se^2
 * whatever the shape of the covariance, and the squared normalised residual
 * |measured - predicted|^2 / (2 se^2) has expectation 1 when the model is the
 * truth: the gap sqrt(mean of those) scores about 1 on pure noise.  The full
 * 2x2 covariances are kept too (var_re, var_im, cov_reim).  Errors of the
 * ratio are propagated to first order from both channels, taken independent
 * (separate sensors with separate noise).
 *
 * Pure computation, no allocation; phasor_step is a plain value.
 */
#ifndef ML_PHASOR_H
#define ML_PHASOR_H

#include <complex.h>
#include <stddef.h>

#include "core/dataset.h"
#include "core/effects.h"
#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"
#include "core/sine.h"

/* A complex phasor with its uncertainty (units of the transfer function). */
typedef struct phasor_c {
    double complex v;
    double se; /* per component: sqrt((var_re + var_im)/2) */
    double var_re, var_im, cov_reim;
    double se_out; /* per component, from the output channel alone
                                      (input taken exact): what the data README's
                                      gaps use; see docs/analysis.md */
} phasor_c;

/* A real derived quantity and its standard error. */
typedef struct phasor_q {
    double v, se;
} phasor_q;

typedef struct phasor_step {
    mount_test test;
    int step_no;
    double freq_hz; /* set-point frequency, Hz (the fit's frequency) */
    double omega;   /* 2*pi*freq_hz, rad/s */
    double bias_a;  /* bias current set-point, A */
    double in_amp;  /* measured input amplitude |fundamental|: mm or A */
    double in_amp_se;
    int nharm;                 /* harmonics fitted and held, 1..SINE_MAX_HARM */
    sine_fit in, out;          /* the two channel fits (channel units) */
    phasor_c h[SINE_MAX_HARM]; /* output harmonic k+1 over input fundamental: the
                                  complex ratio, NOT rotated by k times the input's
                                  phase (so for k >= 1 it depends on where the window
                                  starts); core/diagnose rotates it to the input's
                                  phase before comparing with core/predict */
    double thd;                /* THD of the output channel (force or acceleration), 1 */
    phasor_c ctrl;             /* the measured current law: I/X in A/mm (tuning), I/F_e in A/N
                                (transmissibility); else 0 */

    /* Derived from h[0] (eqs. 2.14-2.18); meaningful as stiffness for
     * stiffness/tuning, as plain Re/Im/|.|/phase for actuator/plunger. */
    phasor_q k_re;      /* K' = Re K, N/mm (2.17) */
    phasor_q k_im;      /* K'' = Im K, N/mm */
    phasor_q mag;       /* |K| (2.18) */
    phasor_q phase_deg; /* arg K, degrees, in (-180, 180] */
    phasor_q loss;      /* loss factor K''/K', 1 */
    phasor_q damping;   /* B = K''/omega, N*s/mm (2.17) */

    /* Model prediction (phasor_predict, or filled by a caller that simulates
     * harmonics): pred[k] in the unit of h[k]. */
    int has_pred;
    double complex pred[SINE_MAX_HARM];
} phasor_step;

/* Analyse one step of a run of dataset d: fit input and output channels
 * (and, for tuning, the current) with nharm harmonics at the step's
 * set-point frequency and form everything above.  Refuses (ML_EINVAL) a test
 * that has no rig channels, a plunger step without an "accel_ms2" channel,
 * a step the sine fit refuses, or a zero input.  Example:
 *     phasor_step ps;
 *     if (phasor_analyse(d, run, &run->steps[i], 5, &ps, &e) != ML_OK) ...
 *     // ps.mag.v N/mm at ps.phase_deg.v degrees, each with its .se */
ml_status phasor_analyse(const dataset *d, const ds_run *run, const ds_step *st, int nharm, phasor_step *out,
                         ml_err *e);

/* The same from channel arrays already chosen (the console's live window,
 * the bench): in[] and outp[] sampled at t[0..n), ctrl_in (tuning's current,
 * may be NULL).  test only decides how the quantities are labelled and
 * predicted. */
ml_status phasor_analyse_arrays(mount_test test, double freq_hz, double bias_a, const double *t, const double *in,
                                const double *outp, const double *ctrl_in, size_t n, int nharm, phasor_step *out,
                                ml_err *e);

/* Fill ps->pred from the closed form: pred[0] = mount_response(p, eff,
 * ps->test, j*omega, drive) with drive = {set-point bias, measured input
 * amplitude, the measured current law for tuning}; pred[1..] = 0 (a linear
 * model makes no harmonics; effects that do need sim.h and a caller that
 * fills pred itself).  Sets has_pred. */
void phasor_predict(phasor_step *ps, const mount_params *p, const effect_set *eff);

/* The squared noise-normalised residual of one phasor,
 * |meas - pred|^2 / (2 se^2): expectation 1 when pred is the truth.
 * se <= 0 gives +inf unless meas == pred. */
double phasor_nres2(double complex meas, double se, double complex pred);

/* |h[k] - pred[k]| / se[k] normalised as above: sqrt(phasor_nres2). */
double phasor_nresid(const phasor_step *ps, int k);

/* Whether harmonic k (0-based, k >= 1) is resolved by the data: the measured
 * or the predicted harmonic stands at least PHASOR_RESOLVED standard errors
 * above zero (pure noise gets there with P ~ 3e-4).  The fundamental always
 * counts.  core/diagnose uses the same threshold for the harmonics it
 * compares. */
#define PHASOR_RESOLVED 4.0
int phasor_resolved(const phasor_step *ps, int k);

/* effects.md's gap over steps[0..n) (each with has_pred): the root mean
 * square of phasor_nresid over the fundamentals and, when max_harm > 1, over
 * the harmonics 2..max_harm that phasor_resolved() admits.  *nterms (may be
 * NULL) receives the number of terms.  Returns NAN when there is none. */
double phasor_gap(const phasor_step *steps, size_t n, int max_harm, size_t *nterms);

#endif
