/*
 * identify.h - fit the nominal parameters of physics.md to measured sweeps.
 *
 * Input: measured transfer-function phasors with their standard errors
 * (phasor.h's convention: se per component), one per sweep step.  Output:
 * the parameters, honest 95% intervals, the parameters the data cannot
 * identify (fixed, with the reason), and the fit's gap (effects.md).
 *
 * Two problems (what):
 *   IDENTIFY_PASSIVE  from stiffness sweeps (eq. 4.23; or eq. 2.13 points,
 *                     TEST_PASSIVE): K_r, B_r, C1, C2, I_i, R_i; A_r always
 *                     held (physics.md: only combinations with A_r^2 show).
 *   IDENTIFY_SOLENOID from actuator sweeps (eq. 4.24: G_s, b_s, k_s, m_s) or
 *                     bare-plunger sweeps (eq. 3.19: G_s, b_s, k_s, m_s_bare).
 *   IDENTIFY_ALL      both at once on every such point: the stiffness test
 *                     depends on the plunger and the actuator test on the
 *                     hydraulics, so a joint fit is the consistent one (the
 *                     diagnosis's "refit").
 * Every other parameter is held at the value in *start.
 *
 * Method (docs/analysis.md): weighted least squares on the real and
 * imaginary parts, r = (model - measured)/se, in log-parameters, solved by
 * GSL's trust-region Levenberg-Marquardt with analytic Jacobians of the
 * closed forms.  After each fit the Jacobian's singular values in
 * log-parameters are examined; a direction the data leave undetermined
 * (condition number past 1e8, or a parameter whose log standard error
 * exceeds IDENTIFY_MAX_LOGSD) gets one of its parameters fixed at its start
 * value, by a physical preference order, and the fit is repeated.  A
 * parameter that leaves params_table's bounds is fixed at the bound.  When
 * the first fit is poor (gap > 3) or leaves the bounds, a fixed design of
 * restarts is tried and the best kept (resonances in the wrong place).
 * Intervals: log p +- t(0.975, dof) * sd, the covariance scaled by the
 * reduced chi^2, mapped back (so they are asymmetric in p).
 *
 * Pure computation; allocates only GSL's workspace for the fit.
 */
#ifndef ML_IDENTIFY_H
#define ML_IDENTIFY_H

#include <complex.h>
#include <stddef.h>

#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"
#include "core/phasor.h"

typedef enum identify_what {
    IDENTIFY_PASSIVE,
    IDENTIFY_SOLENOID,
    IDENTIFY_ALL,
} identify_what;

/* One measured point: the in-memory input (the bench times this path). */
typedef struct identify_point {
    mount_test test;  /* TEST_STIFFNESS, TEST_PASSIVE, TEST_ACTUATOR or TEST_PLUNGER */
    double freq_hz;   /* Hz */
    double complex h; /* measured transfer function, mount_test_unit(test) */
    double se;        /* its standard error per component (> 0) */
} identify_point;

#define IDENTIFY_MAX_LOGSD 0.7 /* a 95% interval wider than about x/4 is "not identified" */
#define IDENTIFY_WHY 160

typedef enum identify_role {
    IDENTIFY_HELD = 0, /* not a candidate of this problem: kept from start */
    IDENTIFY_FITTED,   /* fitted, with an interval */
    IDENTIFY_FIXED,    /* a candidate the data could not identify: held, see why[] */
} identify_role;

typedef struct identify_result {
    mount_params p;                                /* start with the fitted values put in */
    identify_role role[PARAM_COUNT];               /* per params_table index */
    double ci_lo[PARAM_COUNT], ci_hi[PARAM_COUNT]; /* 95%, parameter units (FITTED only) */
    double sd_log[PARAM_COUNT];                    /* standard error of ln p (FITTED only) */
    char why[PARAM_COUNT][IDENTIFY_WHY];           /* for FIXED: the reason, one sentence */
    double gap_before;                             /* gap of the start parameters */
    double gap;                                    /* gap of the fit: sqrt(chi2 / (2 n)) */
    double chi2, chi2_red;                         /* sum r^2; chi2 / dof */
    int dof;                                       /* 2 n - fitted */
    int nfit;                                      /* parameters fitted */
    int iterations;                                /* LM iterations, all refits included */
    int restarted;                                 /* 1: the first fit was poor and a design of
                                           restarts was tried (the best is kept) */
    size_t npoints;
} identify_result;

/* Fit on pts[0..n).  Points whose test does not belong to `what` are
 * ignored; none left, or fewer real values than candidates, is refused
 * (ML_EINVAL).  ML_ENUMERIC if the fit fails to converge. */
ml_status identify_fit(const identify_point *pts, size_t n, identify_what what, const mount_params *start,
                       identify_result *out, ml_err *e);

/* The same from analysed steps (their fundamentals, h[0] and se). */
ml_status identify_steps(const phasor_step *steps, size_t n, identify_what what, const mount_params *start,
                         identify_result *out, ml_err *e);

/* The model of a point and its derivatives d model / d p_i for every
 * params_table index i (dmodel may be NULL): the closed forms of mount.h,
 * eqs. 4.23, 2.13, 4.24 and 3.19.  Exposed for the tests and the bench. */
double complex identify_model(mount_test test, const mount_params *p, double freq_hz,
                              double complex dmodel[PARAM_COUNT]);

/* Whether the test of a point belongs to the problem. */
int identify_uses(identify_what what, mount_test test);

#endif
