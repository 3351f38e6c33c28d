/*
 * predict.h - what the model says one sweep step measures, harmonics included.
 *
 * The diagnosis compares every recorded step with the model thousands of
 * times per session, so this module answers one question fast: for a rig
 * test at one set-point (frequency, bias, drive amplitude) and a model
 * (mount_params + effect_set), what are the phasors of the measured output's
 * fundamental and of its harmonics 2..PREDICT_NHARM, relative to the input's
 * fundamental?
 *
 *  - Only linear (closed-form) effects on: mount_response() (mount.h), exact,
 *    harmonics zero.
 *  - Effects whose nonlinearity acts on the drive only (square_law,
 *    core_saturation: the coil current is imposed in every rig test): the
 *    magnetic force's harmonics are computed from the imposed current and
 *    pushed through the linear mount at each harmonic's frequency: exact.
 *  - turbulent_track, whose nonlinearity acts on a state (the track flow q):
 *    harmonic balance.  The periodic steady state is sought as a truncated
 *    Fourier series of q (PREDICT_HB_HARM harmonics, q*|q| evaluated on
 *    4K+4 points per cycle), solved by Newton's method with an analytic
 *    Jacobian, warm-started from the caller's last solution.  It is the
 *    steady state a warm-started time simulation (sim.h) settles to, reached
 *    without integrating the transient: that is what makes a full-catalogue
 *    diagnosis take seconds.  Truncation error below 1e-6 of the fundamental
 *    (tests/test_predict.c checks it against a time integration).
 *  - bottom_out (a hard end stop on x_s): its force is a train of sharp
 *    pulses whose harmonics fall off slowly, where a truncated balance
 *    converges poorly, so the model is integrated in time (RK4) from its
 *    linear steady state past the transient and its last cycle analysed;
 *    only when the linear plunger travel comes near the stop (otherwise the
 *    stop never touches and the balance or closed form is exact).
 *    bottom_out with fixture_compliance or coulomb_friction is not
 *    modelled (ML_EINVAL).
 *  - coulomb_friction (-F_c*sign(v_s) on the plunger, the tanh's 0.01 mm/s
 *    width being far below any travel's velocity): the friction force is a
 *    square wave switching where the plunger's velocity crosses zero; its
 *    Fourier series follows in closed form from the crossing instants, and
 *    the velocity from the linear mount driven by it and the drive, so the
 *    two are iterated to a fixed point (started from the describing
 *    function's closed-form solution, which also gives the stuck plunger
 *    when the drive cannot overcome F_c).  With turbulent_track the
 *    friction is found first, from the mount without the track's loss.
 *  - stiffness_drift: K_r*(1 + rate*pt->t_s) (the step's window middle);
 *    interference is a line on the force channel, not a response, and is
 *    ignored here (core/diagnose takes it out of the samples).

 * Phasor convention (sine.h): a signal Y*sin(w t + phi) has phasor Y*e^{j phi}.
 * The outputs are h[k] = F_{k+1} / X_1 with the time origin where the input's
 * fundamental has phase 0: h[0] is the transfer function mount_response()
 * returns (N/mm for stiffness and tuning, N/A for actuator), h[k] the
 * (k+1)-th harmonic of the force per unit input amplitude.
 *
 * Pure and thread-safe; the caller owns any warm-start state.
 * Units: N, mm, s, A; Hz for frequencies.
 */
#ifndef ML_PREDICT_H
#define ML_PREDICT_H

#include <complex.h>

#include "core/effects.h"
#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"

#define PREDICT_NHARM 5    /* fundamental + harmonics 2..5 */
#define PREDICT_HB_HARM 12 /* harmonics kept in the balance */
#define PREDICT_HB_VARS 1  /* nonlinear states in the balance: q (turbulent_track) */
#define PREDICT_HB_N (2 * PREDICT_HB_HARM + 1)

/* One sweep step's set-point, as the model needs it. */
typedef struct predict_point {
    mount_test test;  /* TEST_STIFFNESS, TEST_ACTUATOR or TEST_TUNING */
    double freq_hz;   /* excitation frequency, Hz (> 0) */
    double bias_a;    /* coil bias current, A */
    double amp;       /* input amplitude: shaker mm (stiffness, tuning), coil A (actuator) */
    double complex h; /* tuning only: controller I_s/X_e at the fundamental, A/mm */
    double t_s;       /* the middle of the step's window on the session clock, s
                            (stiffness_drift) */
    /* the step's window, for the time-domain predictor (core/steady): the
     * sample instants win_t0 + m*win_dt, m < win_n (win_n 0: none known),
     * and the measured input's phase there (rad, sine reference, t = 0) */
    double win_t0, win_dt;
    int win_n;
    double in_phase;
} predict_point;

/* Warm start for the harmonic balance: the last solution found for a step.
 * Zero it (or set valid = 0) for a cold start; predict_point_response()
 * updates it.  Reusing it while a fit moves the parameters a little cuts the
 * Newton iterations to one or two. */
#define PREDICT_TD_NZ 32     /* the time simulation's state vector (sim_state_len) */
#define PREDICT_TD_M 16      /* states that move, at most, for the shooting's Jacobian */
#define PREDICT_TD_NPER 256  /* output points per period (core/steady) */
#define PREDICT_TD_KSYNTH 40 /* harmonics of the period laid out on a step's window (core/steady) */

typedef struct predict_warm {
    int valid;
    unsigned on;                             /* effect bits the solution belongs to */
    int K;                                   /* harmonics of the solution */
    double z[PREDICT_HB_VARS][PREDICT_HB_N]; /* Fourier coefficients (DC, cos, sin ...) */
    /* the time-domain predictor's (core/steady): the periodic state at
     * phase 0 and the SVD of its shooting Jacobian (a conserved quantity, the
     * fluid's volume, makes it singular: the step is the minimum-norm one) */
    int td_valid, td_jac, td_m, td_nsub;
    int td_sticky; /* this step's dry friction sticks and slips:
                                                   predicted in the time domain from now on */
    int td_coarse; /* set by the caller: a coarse scan, where the
                                                   balance's describing function will do */
    int td_quick;  /* set by the caller (core/nextexp's scans of steps not yet
                                                   recorded): bottom_out's integration settles 0.1 s
                                                   (at least a period) instead of 0.3 s (at least
                                                   three) before its period is taken */
    unsigned td_on;
    const void *td_user[4]; /* the written effects it belongs to */
    double td_z[PREDICT_TD_NZ];
    /* the step's window fit as a linear map (core/steady): the measurement's
     * sine fit of sin(k theta) and cos(k theta) on the window's instants,
     * theta = 2 pi f t + in_phase, for k = 1..PREDICT_TD_KSYNTH; built on
     * first use, kept while the window (td_wkey) is the same */
    int td_wvalid;
    double td_wkey[5];
    double complex td_ws[PREDICT_TD_KSYNTH + 1][PREDICT_NHARM], td_wc[PREDICT_TD_KSYNTH + 1][PREDICT_NHARM];
    double complex td_wm[PREDICT_NHARM][PREDICT_TD_NPER]; /* the same from the period's points:
                                                              the table after the period's Fourier sums */
    double td_u[PREDICT_TD_M * PREDICT_TD_M], td_v[PREDICT_TD_M * PREDICT_TD_M];
    double td_s[PREDICT_TD_M], td_sc[PREDICT_TD_M]; /* its SVD (scaled by td_sc) */
    long td_periods;                                /* periods integrated, all calls */
} predict_warm;

/* Whether eff needs more than mount_response (harmonic or state-nonlinear
 * effects on). */
int predict_needs_balance(const effect_set *eff);

/* Predicted h[0..PREDICT_NHARM) for one step (see above).  warm may be NULL.
 * Refuses (ML_EINVAL) a test other than stiffness/actuator/tuning when a
 * nonlinear effect is on, a non-positive frequency or amplitude;
 * ML_ENUMERIC when the balance does not converge (a plunger driven into
 * instability, say). */
ml_status predict_point_response(const mount_params *p, const effect_set *eff, const predict_point *pt,
                                 predict_warm *warm, double complex h[PREDICT_NHARM], ml_err *e);

/* The fundamental transfer function test t measures at freq_hz with drive
 * d (d->amp the drive amplitude, mm or A; d->bias_a; d->h for tuning), with
 * every effect of eff, closed-form or not: `mountlab model` calls this.
 * For closed-form effect sets it is mount_response(); otherwise the harmonic
 * balance at amplitude d->amp (which must then be > 0).  *out in
 * mount_test_unit(t). */
ml_status predict_response(const mount_params *p, const effect_set *eff, mount_test t, double freq_hz,
                           const mount_drive *d, double complex *out, ml_err *e);

#endif
