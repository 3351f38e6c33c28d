/*
 * steady.h - the time-domain predictor: a step's periodic steady state from
 * the time simulation, analysed as the measurement is.
 *
 * Harmonic balance (core/predict) is exact and fast where it applies; it
 * cannot describe a plunger that sticks and slips, nor an effect a person
 * wrote (core/ueff).  For those steps this module runs the project's own
 * time-domain model, core/sim (the equations the virtual rig runs, RK4 with
 * the substeps their stiffness needs), at the step's set-point, finds its
 * periodic steady state by shooting (Newton on the state after one period,
 * with the monodromy matrix by finite differences, kept between calls so a
 * fit's next evaluation converges in one or two periods), records one
 * period on STEADY_NPER points, and takes from it what the rig's analysis
 * takes from a window:
 *
 *  - with the step's window (predict_point.win_n > 0): the period is laid
 *    out on the window's sample instants (its harmonics up to
 *    STEADY_KSYNTH) and both channels are sine-fitted with the same fit,
 *    harmonics and window as the measurement (core/sine), so the leakage of
 *    a window of non-integer cycles is the measurement's too;
 *  - without one: the period's own Fourier coefficients.
 *
 * The result is predict.h's h[0..PREDICT_NHARM): harmonic k+1 of the force
 * over the input's fundamental, the input's phase at 0.  sensor_delay is
 * applied to the force's harmonics, stiffness_drift to K_r at the window's
 * middle; interference is not a response and is ignored (as in predict.h).
 * An effect that reads the clock t (a written one) is not periodic: then
 * the step is simulated from its linear start through a settling time and
 * its window, on the session clock.
 *
 * Pure, single-threaded per call; the caller owns warm.
 * Units: N, mm, s, A; Hz.
 */
#ifndef ML_STEADY_H
#define ML_STEADY_H

#include <complex.h>

#include "core/effects.h"
#include "core/ml_err.h"
#include "core/params.h"
#include "core/predict.h"

#define STEADY_NPER PREDICT_TD_NPER     /* output points per period */
#define STEADY_KSYNTH PREDICT_TD_KSYNTH /* harmonics laid out on the window */

/* Whether eff needs the time-domain predictor (a written effect on). */
int steady_needed(const effect_set *eff);

/* h[0..PREDICT_NHARM) for one step (see above).  warm may be NULL.
 * Refuses (ML_EINVAL) a test other than stiffness or actuator, or a
 * non-positive frequency or amplitude; ML_ENUMERIC, with the file, line,
 * point and step, when a written term is not finite or the state blows up;
 * ML_ENUMERIC when no periodic steady state is found. */
ml_status steady_point_response(const mount_params *p, const effect_set *eff, const predict_point *pt,
                                predict_warm *warm, double complex h[PREDICT_NHARM], ml_err *e);

/* Periods integrated by the calls so far on this warm state (the bench's
 * and the tests' measure of the shooting's cost). */
long steady_periods(const predict_warm *warm);

#endif
