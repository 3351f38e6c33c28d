/*
 * design.h - controller design: the current law that tunes the mount.
 *
 * Two designers, both "ask the model what current law would do it, then fit
 * something a controller can run":
 *
 *  - design_stiffness (eq. 4.28): make the active dynamic stiffness zeta_k
 *    times the passive one (eq. 4.26) over a band [f1, f2]; the exact
 *    requirement I_s/X_e (A/mm) at each frequency is mount_design_stiffness();
 *  - design_transmissibility (eq. 4.32): scale the transmissibility of the
 *    engine on the mount by zeta_Tr; the requirement I_s/F_e (A/N) is
 *    mount_design_transmissibility().
 *
 * The requirement is sampled at DESIGN_NPTS log-spaced frequencies over the
 * band and fitted by a proper rational H(s) of the chosen orders: a
 * Sanathanan-Koerner iteration of weighted linear least squares for the
 * start, its poles reflected into the left half-plane, then GSL's
 * trust-region nonlinear least squares (gsl_multifit_nlinear) on the
 * relative complex error (H(jw) - h(jw))/|h(jw)|, in frequency normalised by
 * the band's geometric centre so the coefficients are of order one.  The
 * denominator is parameterised as quadratic factors p^2 + 2 z r p + r^2 (and
 * p + r) with r within a factor 20 of the band's centre and the damping z in
 * [0.05, 2]: the fitted H is stable by construction, and no pole hides far
 * outside the band (every pole within a factor 75 of the centre) where nothing constrains it (a near-integrator there
 * would ask for amperes per micrometre of drift).
 *
 * Why not always second order: over the bands of interest the requirement's
 * phase rises with frequency (the mount's actuator path has its resonance at
 * ~65 Hz), which a STABLE 2/2 fits only to ~7-9%; an unstable 2/2 fits it
 * better and would be useless.  Orders nn = nd = 0 in the spec therefore mean
 * "auto": the lowest equal order from 2 up to SIM_CTRL_MAX that is stable and
 * achieves the factor within DESIGN_AUTO_TOL (typically 4 or 5).  The result reports the fit
 * error, what the fitted H achieves in the model (mount_tuning /
 * mount_transmissibility), whether its poles are stable, and the current it
 * needs at the given drive amplitude against physics.md's interlocks: the
 * oscillation amplitude |H|*X must stay below the bias, and bias + amplitude
 * within the coil's continuous rating MOUNT_COIL_RATING_A (core/mount.h).
 *
 * A fit is only as good as the band allows: a wide band with a requirement
 * that turns through a resonance needs higher orders (nn, nd up to
 * SIM_CTRL_MAX).  The designers never refuse a poor fit; they report it.
 *
 * Signs are physics.md's: H = (i - i_bias)/x_e with positive x_e expanding
 * the pumping chamber.  zeta_k < 1 softens.  (The thesis's eq. 4.35, entered
 * as printed, stiffens: docs/model.md.)
 */
#ifndef ML_DESIGN_H
#define ML_DESIGN_H

#include <complex.h>
#include <stddef.h>

#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"
#include "core/tf.h"

#define DESIGN_NPTS 64       /* frequencies the requirement is sampled at */
#define DESIGN_AUTO_TOL 0.02 /* auto order: achieved factor within 2% */

typedef struct design_spec {
    double zeta;   /* target factor: zeta_k (stiffness), > 0, or zeta_Tr (transmissibility) in
                      [0, 1): 0.7 is the thesis's 30% reduction, 0 its 100% (Figure 4-12) */
    double f1, f2; /* band, Hz, 0 < f1 < f2 */
    double bias_a; /* coil bias current, A (> 0) */
    double amp;    /* drive amplitude: X in mm (stiffness) or F_e in N (transmissibility), >= 0 */
    int nn, nd;    /* fitted orders, 0 <= nn <= nd <= SIM_CTRL_MAX; 0, 0 means auto */
} design_spec;

typedef struct design_result {
    tf h;                /* the fitted controller, A/mm or A/N */
    double fit_err;      /* max over the band of |H - h_req|/|h_req| */
    double achieved_err; /* max over the band of |zeta_achieved - zeta|/zeta, in the model
                            (|zeta_achieved| for zeta 0) */
    double peak_osc_a;   /* max over the band of |H(j w)| * amp: the oscillation amplitude, A */
    double peak_freq_hz; /* where that maximum is */
    int stable;          /* 1: every pole of H in the open left half-plane */
    int current_ok;      /* 1: peak_osc_a < bias_a, bias_a + peak_osc_a <= MOUNT_COIL_RATING_A
                            and below the gap-closing SWEEP_IL_GAP_A (the interlocks) */
    char why[160];       /* when current_ok == 0 or stable == 0: which limit, where */
} design_result;

/* Eq. 4.28 over the band.  ML_EINVAL on a bad spec (names the field);
 * ML_ENUMERIC if the fit fails outright.  A fit that is poor, unstable or
 * over the current limits is ML_OK with the result saying so. */
ml_status design_stiffness(const mount_params *p, const design_spec *s, design_result *r, ml_err *e);

/* Eq. 4.32 over the band; as design_stiffness, amp being the engine force. */
ml_status design_transmissibility(const mount_params *p, const design_spec *s, design_result *r, ml_err *e);

/* The fitter alone: a proper H of orders nn/nd fitted to target[k] at
 * freq_hz[k] (k < n, n >= nn + nd + 1), minimising the relative complex
 * error.  *fit_err receives the maximum relative error. */
ml_status design_fit(const double *freq_hz, const double complex *target, size_t n, int nn, int nd, tf *out,
                     double *fit_err, ml_err *e);

/* The interlocks for a current law H at amplitude amp over [f1, f2]:
 * ML_EINTERLOCK with a message naming the limit and the frequency, or ML_OK. */
ml_status design_check_current(const tf *h, double f1, double f2, double bias_a, double amp, ml_err *e);

#endif
