/*
 * nextexp.h - the next experiment: the steps that would tell what a
 * diagnosis left open, within a budget of rig time and the interlocks.
 *
 * From a diagnosis (core/diagnose.h: the session's data, already prepared,
 * and the report of diagnose_run on it), one of three goals:
 *
 *  - NX_SEPARATE: the verdict is `ambiguous`, or the first round's two best
 *    candidates are within the naming margin (report.alt): maximise the
 *    difference of the two hypotheses' predictions in units of the noise,
 *    each hypothesis allowed to refit its own parameters and gains to the
 *    other's predictions (T-optimal design, Atkinson and Fedorov 1975,
 *    linearised: the rival's refit is the projection onto its Jacobian's
 *    columns over the recorded and the proposed steps together).  Both
 *    directions count (either may be the truth); the expected figure is the
 *    smaller chi-square difference, about the BIC difference the diagnosis
 *    will then see;
 *  - NX_PIN: an effect is named (or a refit): shrink its parameters' 95%
 *    intervals (A-optimal on the fitted scale: the sum of the parameters'
 *    relative variances from the Fisher information of the recorded and the
 *    proposed steps);
 *  - NX_DETECT: the verdict is `none`: lower the detection limit of one
 *    effect (or of every catalogue effect, weighted equally: the mean
 *    position of the limits in their ranges, on the fitted scale) the most
 *    per second of rig time; the limits are docs/diagnose.md's (a chi-square
 *    of DIAG_DBIC + k ln n against the model in force with the gains
 *    projected out), extended over the proposed steps.
 *
 * The proposal is chosen greedily, one step at a time, the step that gains
 * the most per second of rig time (its settle time plus its window), from a
 * grid of candidate steps that pass every interlock (core/sweep.h):
 * stiffness and actuator tests, biases 0.5/1/1.5 A, oscillations 0.2/0.4 A
 * (below the bias), shaker amplitudes 0.05/0.25/0.5 mm, 18 frequencies from
 * 4 to 120 Hz, windows of 6 cycles (at least 0.4 s), 1 s and 2 s.  A
 * candidate's noise comes from the session's own: each channel's residual
 * noise measured in its steps, scaled to the candidate's window and
 * amplitude, calibrated against the recorded steps' standard errors.
 *
 * The proposal is a script (docs/script.md) that `mountlab run --append`
 * executes; nextexp_script writes it and sweep_program_duration of its
 * parse is the rig time (within the budget).
 *
 * Pure computation on caller memory (no I/O); a few hundred model
 * evaluations per hypothesis (the bench times design_s).
 *
 * Units: Hz, A, mm, s; parameters in their table units.
 */
#ifndef ML_NEXTEXP_H
#define ML_NEXTEXP_H

#include <stddef.h>

#include "core/diagnose.h"
#include "core/json.h"
#include "core/ml_err.h"
#include "core/sweep.h"

#define NX_MAX_STEPS 64
#define NX_MAX_PIN 8
#define NX_BUDGET_S 60.0 /* default rig time, s */

typedef enum nx_goal { NX_SEPARATE, NX_PIN, NX_DETECT } nx_goal;

/* One proposed step. */
typedef struct nx_step {
    mount_test test; /* TEST_STIFFNESS or TEST_ACTUATOR */
    double bias_a;   /* A */
    double osc_a;    /* A (actuator; 0 for stiffness) */
    double amp_mm;   /* mm (stiffness; 0 for actuator) */
    double freq_hz;  /* Hz */
    double window_s; /* recorded window, s (at least 6 cycles) */
    int base;        /* 1: the window is 6 cycles or the dwell, whichever is longer (the
                        script's `set dwell DWELL 6 cycles`); 0: window_s itself */
    double seconds;  /* rig time: settle + window, s */
    double gain;     /* what it added to the goal's figure when chosen */
} nx_step;

/* An interval a NX_PIN proposal shrinks. */
typedef struct nx_pin {
    int effect;                /* effect_id, or -1: a nominal parameter (params_table index idx) */
    int idx;                   /* parameter index */
    char name[32];             /* "tau_e", "C1" */
    double v;                  /* fitted value, table units */
    double lo_now, hi_now;     /* the diagnosis's 95% interval */
    double lo_pred, hi_pred;   /* this model's 95% interval from the recorded steps alone */
    double lo_after, hi_after; /* expected after the proposed steps */
} nx_pin;

/* A detection limit a NX_DETECT proposal lowers. */
typedef struct nx_limit {
    effect_id id;
    int shown_before, shown_after; /* 0: not shown at any value of its range */
    double before, after;          /* table units (NAN when not shown) */
    int below;                     /* 1: values at or below show (the effect fades as it grows) */
} nx_limit;

typedef struct nx_opts {
    double budget_s;             /* rig time at most this, s (0: NX_BUDGET_S) */
    int for_id;                  /* NX_DETECT: the effect whose limit to lower; -1: every catalogue effect */
    const sweep_settings *start; /* the settings the script starts from (settle, dwell); NULL:
                                    sweep_settings_default */
} nx_opts;

typedef struct nx_plan {
    nx_goal goal;
    int nsteps;
    nx_step step[NX_MAX_STEPS];
    double seconds;  /* rig time of the script (sweep_program_duration), s */
    double budget_s; /* the budget it was made for, s */
    double dwell_s;  /* the settings' dwell a base window is at least, s */
    /* NX_SEPARATE: the hypotheses (indices into report.alt) and the
     * chi-square difference each would leave the other: now (from the
     * recorded steps, linearised) and expected after */
    int a, b;
    double dchi2_now_ab, dchi2_now_ba;     /* a true, b refitted; b true, a refitted */
    double dchi2_after_ab, dchi2_after_ba; /* after the proposed steps */
    /* NX_PIN */
    int npin;
    nx_pin pin[NX_MAX_PIN];
    /* NX_DETECT */
    int nlim;
    nx_limit lim[EFF_COUNT];
    char summary[600]; /* for a human: the steps' shape, what they are for, the expected gain */
} nx_plan;

/* The goal a report leads to: NX_SEPARATE for ambiguous or two close
 * hypotheses (report.nalt >= 2), NX_PIN for effect and refit, NX_DETECT
 * for none; ML_EINVAL (says why) for unexplained with no close
 * hypotheses: there is nothing yet to test (write an effect file). */
ml_status nextexp_goal(const diag_report *r, nx_goal *goal, ml_err *e);

/* Propose the next experiment for the diagnosis r of dd (dd as
 * diagnose_run left it).  o may be NULL.  Refuses (ML_EINVAL, says why) a
 * budget too small for one step, an o->for_id this session's tests and the
 * grid cannot show or that is not a catalogue effect, and a report nextexp_goal
 * refuses; ML_ENUMERIC when the model cannot be evaluated on the grid. */
ml_status nextexp_design(diag_data *dd, const diag_report *r, const nx_opts *o, nx_plan *out, ml_err *e);

/* The proposal as a script (docs/script.md) into buf[len] (snprintf
 * semantics).  Comments say what it is for; the steps are grouped into
 * sweeps at listed frequencies, one per test, set-points and window. */
int nextexp_script(const nx_plan *p, const diag_report *r, char *buf, size_t len);

/* The proposal as one JSON object (docs/cli.md, `design --json`). */
void nextexp_json_write(const nx_plan *p, const diag_report *r, json_w *w);

/* "separate", "pin", "detect". */
const char *nextexp_goal_name(nx_goal g);

#endif
