/*
 * tf.h - rational transfer functions: an operator's controller H(s).
 *
 * The console and `mountlab model --controller` take a controller as text,
 * "(s+90)^2/(s*(s+240))" (eq. 4.35), "(0.3*s^2 + 4*s + 5000)/(0.3*s^2+4*s+5200)"
 * (eq. 4.33), "1e3/(s+1e3)", "-2.5".  tf_parse turns it into one ratio of real
 * polynomials in s (expanded: fine for controllers of low order, NOT for the
 * mount itself, whose polynomial form loses every digit; mount.h evaluates
 * that in rational form).  From there:
 *
 *   tf_eval      H(s) at a complex s (Horner), for the model's predictions;
 *   tf_to_ss     a state-space realisation for the time simulation (sim.h);
 *   tf_tustin    the discrete filter the rig's firmware runs: Tustin with
 *                pre-warping, as second-order sections (sim_ctrl_sos);
 *   tf_sos_eval / tf_sos_response
 *                that filter's response, alone and as the rig applies it
 *                (sampled, zero-order hold), so predictions of a tuning test
 *                can use exactly what the rig runs.
 *
 * Units are the caller's: for the tuning test H is I_s/X_e in A/mm, for the
 * transmissibility I_s/F_e in A/N; s in rad/s throughout.
 *
 * Grammar accepted by tf_parse (blanks anywhere between tokens):
 *     expr    := term (('+' | '-') term)*
 *     term    := unary (('*' | '/') unary | implicit)*      implicit: "2s", "(s+1)(s+2)"
 *     unary   := ('+' | '-') unary | power
 *     power   := primary ('^' digits)?                      a non-negative integer
 *     primary := number | 's' | '(' expr ')'
 * A number is anything strtod reads starting with a digit or '.' ("5", "0.3",
 * "1e3", "2.5E-4"), and must be finite.  Implicit multiplication binds like
 * '*', so "1/2s" is (1/2)*s.
 */
#ifndef ML_TF_H
#define ML_TF_H

#include <complex.h>

#include "core/ml_err.h"
#include "core/sim.h"

#define TF_MAX_DEG 12 /* numerator or denominator degree after expansion */

/* H(s) = (num[0] + num[1] s + ... + num[nn] s^nn) / (den[0] + ... + den[nd] s^nd).
 * Coefficients in ascending powers; num[nn] != 0 unless H == 0 (then nn = 0),
 * den[nd] != 0.  tf_parse normalises den[nd] to 1. */
typedef struct tf {
    int nn, nd;
    double num[TF_MAX_DEG + 1];
    double den[TF_MAX_DEG + 1];
} tf;

/* Parse text into *h.  Malformed input is refused with ML_EPARSE and a
 * message naming the 1-based column and what was expected there
 * ("H(s) column 7: expected a number, 's' or '(' but found '*'"); a degree
 * beyond TF_MAX_DEG or an exponent above it with ML_ERANGE; a denominator
 * that is identically zero ("1/(s-s)") with ML_EINVAL.  *h is unchanged on
 * failure.  Common factors of s (zero roots shared by numerator and
 * denominator) are cancelled; other common factors are kept. */
ml_status tf_parse(tf *h, const char *text, ml_err *e);

/* H(s) at a complex s, by Horner's rule on both polynomials.  Returns inf or
 * nan at a pole. */
double complex tf_eval(const tf *h, double complex s);

/* 1 if deg num <= deg den (H realisable: finite at infinity), else 0. */
int tf_is_proper(const tf *h);

/* A realisation x' = A x + B u, y = C x + D u of a proper H of degree
 * <= SIM_CTRL_MAX, in controllable canonical form after scaling frequency by
 * w0 = the Cauchy bound of the denominator's roots (so A's entries are of
 * the order of the poles, not of their product: (s+1e3)^3 has entries ~1e3,
 * not 1e9).  Refuses an improper H or one of too high an order (ML_ERANGE).
 * A constant H gives n = 0, d = H. */
ml_status tf_to_ss(const tf *h, sim_ctrl_ss *out, ml_err *e);

/* H(s) at s for a state-space controller: C (sI - A)^{-1} B + D, by a complex
 * linear solve.  For tests and for checking realisations. */
double complex tf_ss_eval(const sim_ctrl_ss *c, double complex s);

/* Tustin (bilinear) discretisation at sample rate fs (Hz) with pre-warping at
 * f_warp (Hz; 0 = no pre-warping, s = 2 fs (z-1)/(z+1)): the discrete filter
 * matches H exactly at f_warp.  Poles and zeros are found with GSL's
 * gsl_poly_complex_solve, mapped z = (c + r)/(c - r), the zeros at infinity
 * of a strictly proper H become zeros at z = -1; conjugates are paired into
 * second-order sections (a real pair or a first-order section otherwise).
 * Refuses an improper H, an order above 2*SIM_SOS_MAX, f_warp at or above
 * fs/2, or a pole at s = c (mapped to z = infinity).  A constant H gives one
 * trivial section. */
ml_status tf_tustin(const tf *h, double fs, double f_warp, sim_ctrl_sos *out, ml_err *e);

/* The discrete filter's transfer function at z: gain * prod b_k(z)/a_k(z),
 * b_k(z) = b0 + b1 z^-1 + b2 z^-2. */
double complex tf_sos_eval(const sim_ctrl_sos *c, double complex z);

/* What the plant sees at freq_hz (Hz) from the discrete filter run at fs on
 * samples of its input, its output held for each sample period (zero-order
 * hold, as sim.h's discrete controller and the rig's firmware):
 * H_d(e^{jwT}) * (1 - e^{-jwT})/(jwT), T = 1/fs.  The fundamental only (the
 * images at w + 2 pi k/T are the plant's to filter). */
double complex tf_sos_response(const sim_ctrl_sos *c, double fs, double freq_hz);

/* The same output as a channel sampled at the controller's ticks reads it:
 * the sample at t_{k+1} sees the value held since t_k, H_d(e^{jwT}) e^{-jwT}.
 * Why it matters: the mount's force has a direct term G_s*i (eq. 4.24 tends
 * to G_s), which the load cell, sampled in lockstep, reads as samples of the
 * staircase rather than as its fundamental.  The tuning test's sampled
 * F_T/X_e is then C_FTXe + (C_FTIs - G_s)*tf_sos_response + G_s*tf_sos_sampled
 * (tests/test_tf.c checks it against sim.h to 1e-4); using tf_sos_response
 * alone is within ~0.5% at 40 Hz, 2 kHz. */
double complex tf_sos_sampled(const sim_ctrl_sos *c, double fs, double freq_hz);

/* Write H as text that tf_parse reads back to the same coefficients
 * ("(0.3*s^2+4*s+5000)/(s^2+13.33*s+17333)", %.17g).  Returns the length
 * written, snprintf semantics. */
int tf_format(const tf *h, char *buf, int len);

#endif
