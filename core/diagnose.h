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
 *  3. candidates: every effect of the catalogue added in turn to the model
 *     with the gains freed (G_s, K_r, B_r by the tests present), fitted on
 *     alternate frequency steps, and scored on all steps (gap, BIC) and on
 *     the steps held out of the fit;
 *  4. name: an effect earns its place only against the same model with the
 *     effect off and the same gains freed, with its parameters pinned down
 *     by the data; a beam search over the catalogue finds combinations
 *     (report.path); the verdict is `effect` when the combination closes
 *     the gap and beats the refit, `refit` when the refit does and a pinned
 *     parameter moved, `none` when nothing earns its place and the gap is
 *     near the noise (with detection limits), `ambiguous` when two or more
 *     explanations (combinations that each earn their place, or the refit)
 *     reach the noise with BICs within DIAG_DBIC of each other (report.alt,
 *     report.separate), `unexplained` otherwise (with the residual
 *     described); a refit that pins no parameter it moved is no rival to a
 *     combination that closes (it fits the noise, not a mechanism); interference is found in the samples
 *     (core/interfere.h) and taken out before anything else;
 *  5. adopt: diagnose_extended_model() gives the model to store as the new
 *     version (the caller stores it: core/ does no I/O).
 *
 * Written effects (core/ueff.h): every written effect registered on the
 * model in force (effects_add_user) and switched off there is a candidate
 * beside the catalogue, under the same rules; one switched on is part of
 * the model in force.  Their steps are predicted by the time-domain
 * predictor (core/steady.h).
 *
 * Everything is pure computation on caller memory; a diagnosis of a
 * 144-step session over the whole catalogue takes about a second of CPU
 * with one effect hidden, 5-20 s with a pair or a triple (the bench times
 * diagnose_session).  Code: diagnose.c (the workflow), diagnose_text.c
 * (words, JSON), diagnose_limits.c (detection limits), core/interfere.c.
 *
 * Usage:
 *     diag_data *dd;  diag_report rep;
 *     if (diagnose_prepare(ds, &dd, &e) != ML_OK) ...
 *     if (diagnose_run(dd, &p, &eff, NULL, &rep, &e) != ML_OK) ...
 *     char json[16384];  diagnose_json(&rep, json, sizeof json);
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
#define DIAG_GAP_NOISE 1.25  /* ceiling of `none`: at or below, and nothing earns its place */
#define DIAG_GAP_CLOSE 1.6   /* a fix must bring the gap at or below this */
#define DIAG_DBIC 10.0       /* "clearly better": BIC lower by at least this */
#define DIAG_MOVED_MIN 0.005 /* a refitted parameter "moved" only beyond 3 se and this fraction */
/* a gain of the model a newcomer extends moved beyond this fraction: the
 * newcomer is scanned at the model's gains too (docs/diagnose.md) */
#define DIAG_STANDIN 0.05
#define DIAG_MAX_EFFECTS 3 /* effects named together at most (interference apart) */
#define DIAG_BEAM 3        /* combinations carried from one round of the search to the next */
#define DIAG_MAX_WHERE 12
#define DIAG_MAX_PATH 8
#define DIAG_TEXT 200

typedef enum diag_verdict { DIAG_NONE, DIAG_REFIT, DIAG_EFFECT, DIAG_UNEXPLAINED, DIAG_AMBIGUOUS } diag_verdict;

#define DIAG_MAX_ALT 4 /* explanations an ambiguous verdict lists at most */

/* The session analysed once: per-step phasors and what the model needs. */
typedef struct diag_data diag_data;

/* A region where the residuals are significant. */
typedef struct diag_where {
    mount_test test;
    double f_lo, f_hi;    /* Hz */
    double b_lo, b_hi;    /* bias, A */
    char what[DIAG_TEXT]; /* "stiffness higher than predicted at every step" */
} diag_where;

/* How the model's prediction of a candidate's steps was made (the report
 * says which): closed forms (mount.h), harmonic balance or the drive's own
 * harmonics (predict.h), or the time-domain predictor (steady.h: dry
 * friction's stick-slip, every written effect). */
typedef enum diag_predictor { DIAG_PRED_CLOSED, DIAG_PRED_BALANCE, DIAG_PRED_TIME } diag_predictor;

/* One scored candidate (an effect added to the model under test). */
typedef struct diag_candidate {
    effect_id id; /* a catalogue id, or EFF_COUNT.. for a written effect */
    diag_predictor predictor;
    int ok;                      /* 0: its fit failed (then only gap = bic = inf) */
    double gap;                  /* over all steps, reported term set */
    double gap_held;             /* over the steps held out of its fit */
    double bic;                  /* over all steps, every term */
    double v[EFFECT_MAX_PARAMS]; /* fitted effect parameters (table units) */
    double dbic;                 /* bic minus that of the same model with the effect off and the
                                 same gains freed: it earns its place at <= -DIAG_DBIC */
    int pinned;                  /* its parameters pinned down by the data (95% interval within
                                 half the physical range, off every bound, excluding zero) */
} diag_candidate;

/* A named effect with its fitted parameters. */
typedef struct diag_effect {
    effect_id id;
    double v[EFFECT_MAX_PARAMS];
    double ci_lo[EFFECT_MAX_PARAMS], ci_hi[EFFECT_MAX_PARAMS]; /* 95% */
} diag_effect;

/* One step of the search's path: the combination it went to. */
typedef struct diag_path {
    unsigned mask;         /* effects (bit per effect_id) */
    int refit;             /* 1: with the nominal parameters refitted too */
    double gap, bic, dbic; /* dbic against the step before */
} diag_path;

/* The smallest value of an effect's first parameter this session could
 * have told from the effect switched off (BIC lower by DIAG_DBIC with the
 * gains refitted): for `none`. */
typedef struct diag_limit {
    effect_id id;
    int shown;       /* 0: this session cannot show the effect at any value */
    int whole_range; /* 1: it would show at every value of its range (v is the range's end) */
    int below;       /* 1: values at or below v show (the effect fades as the value grows:
                                 bottom_out's gap, fixture_compliance's k_f); else at or above */
    double v;        /* table units */
} diag_limit;

/* interference found in the samples (core/interfere.h), in the report. */
typedef struct diag_line {
    int found, named;        /* named: not in the model in force, so the verdict's */
    double amp, f_hz, phase; /* N, Hz, rad */
    double ci_lo[3], ci_hi[3];
    double dchi2, threshold, amp_limit;
    double sigma_raw, sigma_clean; /* median force residual RMS before/after its removal, N */
    double gap_raw;                /* the model in force's gap with the line left in */
} diag_line;

/* One explanation of the data: effects (mask) and/or the nominal
 * parameters refitted, fitted on every step.  An `ambiguous` verdict lists
 * every explanation that reaches the noise; the design of the next
 * experiment (core/nextexp.h) tells them apart with their models. */
typedef struct diag_alt {
    unsigned mask; /* effects (bit per effect_id) */
    int refit;     /* 1: the nominal parameters refitted (refit_* say which moved) */
    int neffects;
    diag_effect effects[DIAG_MAX_EFFECTS];
    int nrefit;
    int refit_idx[PARAM_COUNT];
    double refit_val[PARAM_COUNT];
    double gap, bic;
    mount_params p; /* the fitted model */
    effect_set eff;
} diag_alt;

typedef struct diag_report {
    diag_verdict verdict;
    double gap_before, gap_after; /* effects.md's gap: fundamentals + resolved harmonics */
    double gap_sd;                /* the gap's expected scatter about 1 for a true model here */
    double gap_fund_before;       /* fundamentals only, output-channel errors (the data README's figure) */
    double gap_refit, bic_before, bic_refit;
    double gap_best;                /* unexplained: the best gap any model reached */
    unsigned best_mask;             /* ... with these effects */
    int best_refit;                 /* ... and the nominal parameters refitted */
    mount_params p_before, p_after; /* the model in force, and the model the verdict proposes */
    effect_set eff_before, eff_after;
    int neffects; /* verdict effect: the effects named */
    diag_effect effects[DIAG_MAX_EFFECTS + 1];
    int nrefit; /* nominal parameters that moved (index into params_table) */
    int refit_idx[PARAM_COUNT];
    double refit_val[PARAM_COUNT], refit_lo[PARAM_COUNT], refit_hi[PARAM_COUNT];
    int nwhere; /* where the model in force misses (unexplained: where the
                                        best model still does) */
    diag_where where[DIAG_MAX_WHERE];
    int ncand; /* the first round's candidates, best (lowest BIC) first */
    diag_candidate cand[EFF_ALL];
    int nwritten;         /* written effects that were candidates (registered on the
                                        model in force, switched off) */
    double gap_catalogue; /* with written candidates: the best gap the catalogue's
                                        effects alone reached (the gap "without" the files) */
    int npath;            /* the search's path, first step first */
    diag_path path[DIAG_MAX_PATH];
    int nlimits; /* none: per-effect detection limits */
    diag_limit limits[EFF_ALL];
    diag_line line;
    int nalt; /* ambiguous: the explanations that reach the noise, best (lowest BIC) first;
                 otherwise the first round's two best candidates when their BICs are within
                 DIAG_DBIC of each other (the hypotheses an experiment should separate) */
    diag_alt alt[DIAG_MAX_ALT];
    char separate[DIAG_TEXT * 2]; /* ambiguous: which tests and frequencies would separate them */
    size_t nsteps, nterms;        /* steps used, terms of the reported gap */
    size_t nskipped;              /* steps left out (input within the noise) */
    int tests_seen;               /* EFF_SHOWS_* bits of the tests in the data */
    int fits;                     /* model fits the search made */
    char summary[DIAG_TEXT * 4];  /* for a human */
} diag_report;

typedef struct diag_opts {
    int no_candidates; /* 1: gap, where and refit only (fast) */
    int max_effects;   /* 0: DIAG_MAX_EFFECTS */
} diag_opts;

/* Analyse every stiffness and actuator step of d (phasors with five
 * harmonics; tuning and plunger runs are skipped: the catalogue's models of
 * them are not compared here; so is a step whose input the analysis finds
 * within the noise).  Refuses a dataset with no usable step (ML_EINVAL,
 * says why). */
ml_status diagnose_prepare(const dataset *d, diag_data **out, ml_err *e);
void diagnose_free(diag_data *dd);
size_t diagnose_nsteps(const diag_data *dd);   /* steps compared */
size_t diagnose_nskipped(const diag_data *dd); /* steps left out */

/* The steps' predictions on n threads (C11 threads; clamped to 1 ..
 * DIAG_MAX_THREADS and to the steps; 1 after diagnose_prepare, and when
 * the memory to put steps back is not to be had).  Each step keeps its own
 * warm start, and a step after one that fails is put back as it was, as
 * one thread, which stops there, leaves it: every answer is bit-identical
 * for any n, threads change the time only. */
#define DIAG_MAX_THREADS 64
void diagnose_set_threads(diag_data *dd, int n);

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

/* "closed form", "harmonic balance", "time domain". */
const char *diagnose_predictor_name(diag_predictor p);

/* "effect", "none", "refit", "unexplained", "ambiguous". */
const char *diagnose_verdict_name(diag_verdict v);

/* Whether the verdict's model may be adopted: ML_OK for effect and refit;
 * ML_EINVAL with the reason for none (nothing to adopt), unexplained
 * (no model explains the data: effects.md says --adopt refuses it) and
 * ambiguous (several do and the data cannot tell which: refused until an
 * experiment has told them apart). */
ml_status diagnose_adoptable(const diag_report *r, ml_err *e);

/* The cli.md object, one line, written into w (core/json.h: strings escaped,
 * numbers at 6 significant digits, non-finite ones as null). */
void diagnose_json_write(const diag_report *r, json_w *w);

/* The same object into buf[len] (len 0: buf may be NULL).  Returns the
 * length it needed (snprintf semantics: retry with a larger buffer if
 * >= len), or -1 if out of memory (buf then holds ""). */
int diagnose_json(const diag_report *r, char *buf, size_t len);

#endif
