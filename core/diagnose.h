/*
 * diagnose.h - the discrepancy workflow: where model and data disagree, and why.
 *
 * Given a recorded session and the model in force (mount_params +
 * effect_set), the workflow of docs/effects.md and docs/diagnose.md:
 *
 *  1. gap and where: every step's measured phasors (core/phasor) against the
 *     model's (core/predict), noise-normalised; the gap is their RMS (about 1
 *     when the model explains the data to the noise), and the regions where
 *     the residuals are significant are described in a test engineer's words;
 *  2. refit: the nominal parameters refitted within their physical bounds
 *     (A_r, which no rig test identifies, held); if that closes the gap the
 *     verdict is `refit`;
 *  3. candidates: every effect of the catalogue added in turn, its
 *     parameters fitted with the nominal ones it interacts with, on
 *     alternate frequency steps, and scored on all steps (gap, BIC) and on
 *     the steps held out of the fit;
 *  4. name: the verdict is `effect` when the best candidate beats the refit
 *     and every other candidate clearly (BIC, and held-out gap) and brings the
 *     gap near the noise; the search then repeats on top of it, so that two
 *     effects present together are both found; `none` when the model in
 *     force already explains the data;
 *  5. adopt: diagnose_extended_model() gives the model to store as the new
 *     version (the caller stores it: core/ does no I/O).
 *
 * Everything is pure computation on caller memory; a diagnosis of a
 * 144-step session over the whole catalogue takes about a second on one core
 * (`mountlab bench`'s diagnose_s times diagnose_session; docs/performance.md).
 *
 * Usage:
 *     diag_data *dd;  diag_report rep;
 *     if (diagnose_prepare(ds, &dd, &e) != ML_OK) ...
 *     if (diagnose_run(dd, &p, &eff, NULL, &rep, &e) != ML_OK) ...
 *     char json[8192];  diagnose_json(&rep, json, sizeof json);
 *     diagnose_free(dd);
 *
 * Units: N, mm, s, A, Hz throughout; parameters in their table units.
 */
#ifndef ML_DIAGNOSE_H
#define ML_DIAGNOSE_H

#include <stddef.h>

#include "core/dataset.h"
#include "core/effects.h"
#include "core/fit.h"
#include "core/json.h"
#include "core/ml_err.h"
#include "core/params.h"

/* Thresholds (docs/diagnose.md says why). */
#define DIAG_GAP_NOISE 1.25   /* at or below: the model explains the data to its noise */
#define DIAG_GAP_CLOSE 1.6    /* a fix must bring the gap at or below this */
#define DIAG_DBIC 10.0        /* "clearly better": BIC lower by at least this */
#define DIAG_MAX_EFFECTS 3    /* effects named together at most */
#define DIAG_MAX_WHERE 12
#define DIAG_TEXT 160

typedef enum diag_verdict { DIAG_NONE, DIAG_REFIT, DIAG_EFFECT } diag_verdict;

/* The session analysed once: per-step phasors and what the model needs. */
typedef struct diag_data diag_data;

/* A region where the residuals are significant. */
typedef struct diag_where {
    mount_test test;
    double f_lo, f_hi;        /* Hz */
    double b_lo, b_hi;        /* bias, A */
    char what[DIAG_TEXT];     /* "force lags more than predicted, growing with frequency" */
} diag_where;

/* One scored candidate (an effect added to the model under test). */
typedef struct diag_candidate {
    effect_id id;
    int ok;                   /* 0: its fit failed (then only gap = bic = inf) */
    double gap;               /* over all steps, reported term set */
    double gap_held;          /* over the steps held out of its fit */
    double bic;               /* over all steps, every term */
    double v[EFFECT_MAX_PARAMS]; /* fitted effect parameters (table units) */
} diag_candidate;

/* A named effect with its fitted parameters. */
typedef struct diag_effect {
    effect_id id;
    double v[EFFECT_MAX_PARAMS];
    double ci_lo[EFFECT_MAX_PARAMS], ci_hi[EFFECT_MAX_PARAMS]; /* 95% */
} diag_effect;

typedef struct diag_report {
    diag_verdict verdict;
    double gap_before, gap_after;    /* effects.md's gap: fundamentals + resolved harmonics */
    double gap_fund_before;          /* fundamentals only, output-channel errors (the data README's figure) */
    double gap_refit, bic_before, bic_refit;
    mount_params p_before, p_after;  /* the model in force, and the model the verdict proposes */
    effect_set eff_before, eff_after;
    int neffects;                    /* verdict effect: the effects named */
    diag_effect effects[DIAG_MAX_EFFECTS];
    int nrefit;                      /* nominal parameters that moved (index into params_table) */
    int refit_idx[PARAM_COUNT];
    double refit_val[PARAM_COUNT], refit_lo[PARAM_COUNT], refit_hi[PARAM_COUNT];
    int nwhere;
    diag_where where[DIAG_MAX_WHERE];
    int ncand;                       /* the first round's candidates, best (lowest BIC) first */
    diag_candidate cand[EFF_COUNT];
    size_t nsteps, nterms;           /* steps used, terms of the reported gap */
    size_t nskipped;                 /* steps left out (input within the noise) */
    int tests_seen;                  /* EFF_SHOWS_* bits of the tests in the data */
    char summary[DIAG_TEXT * 2];     /* one line for a human */
} diag_report;

typedef struct diag_opts {
    int no_candidates;    /* 1: gap, where and refit only (fast) */
    int max_effects;      /* 0: DIAG_MAX_EFFECTS */
} diag_opts;

/* Analyse every stiffness and actuator step of d (phasors with five
 * harmonics; tuning and plunger runs are skipped: the catalogue's models of
 * them are not compared here; so is a step whose input the analysis finds
 * within the noise).  Refuses a dataset with no usable step (ML_EINVAL,
 * says why). */
ml_status diagnose_prepare(const dataset *d, diag_data **out, ml_err *e);
void diagnose_free(diag_data *dd);
size_t diagnose_nsteps(const diag_data *dd);    /* steps compared */
size_t diagnose_nskipped(const diag_data *dd);  /* steps left out */

/* The gap of a model on the data: effects.md's (fundamentals + the
 * harmonics the data resolve, full errors), or with fund_only the data
 * README's (fundamentals, output-channel errors). */
ml_status diagnose_gap(diag_data *dd, const mount_params *p, const effect_set *eff, int fund_only, double *gap,
                       ml_err *e);

/* The whole workflow against the model (p, eff) in force.  opts may be NULL. */
ml_status diagnose_run(diag_data *dd, const mount_params *p, const effect_set *eff, const diag_opts *opts,
                       diag_report *r, ml_err *e);

/* prepare + run + free in one call, against (p, eff): what the bench times
 * on the 144-step synthetic session (synth_session with the default plan;
 * about 1-2 s on one core with one closed-form or turbulent effect hidden,
 * 3-5 s with bottom_out). */
ml_status diagnose_session(const dataset *d, const mount_params *p, const effect_set *eff, diag_report *r,
                           ml_err *e);

/* The verdict's model: p_after/eff_after (for `--adopt`: the caller stores
 * it as a new version whose parent is the model in force). */
void diagnose_extended_model(const diag_report *r, mount_params *p, effect_set *eff);

/* "effect", "none", "refit". */
const char *diagnose_verdict_name(diag_verdict v);

/* The cli.md object, one line, written into w (core/json.h: strings escaped,
 * numbers at 6 significant digits, non-finite ones as null). */
void diagnose_json_write(const diag_report *r, json_w *w);

/* The same object into buf[len] (len 0: buf may be NULL).  Returns the
 * length it needed (snprintf semantics: retry with a larger buffer if
 * >= len), or -1 if out of memory (buf then holds ""). */
int diagnose_json(const diag_report *r, char *buf, size_t len);

#endif
