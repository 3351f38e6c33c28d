/*
 * results.h - a stored session's per-step results, one row per step, with
 * the model's prediction beside each: what `export --results`, `export
 * --uff` and `report` all print, computed in one place.
 *
 * The measured value of a step is the store's: the result recorded with the
 * step (a live run's analysis) when there is one, otherwise the analysis of
 * its stored samples (core/phasor, SINE_MAX_HARM harmonics, as `identify`
 * and `diagnose` do), which is how an imported session's numbers are made.
 * THD always comes from the samples (the output channel's fit).
 *
 * The model is the one in force for the session: the parameters and effects
 * recorded with it (a live run), else the adopted model version, else the
 * nominal model.  Its value at a step is predict_response() at the step's
 * set-points (frequency, bias, drive amplitude: the shaker's mm for
 * stiffness and tuning, the coil's oscillation A for actuator and plunger),
 * exactly what `mountlab model TEST --freq F --bias B --amp A` prints for
 * the same model; a tuning step uses the measured current law I/X (the
 * controller the rig ran is not stored).
 *
 * Units: Hz, A, mm; the transfer function in mount_test_unit(test) (N/mm
 * for stiffness and tuning, N/A for actuator, (m/s^2)/A for plunger);
 * phases in degrees; the loss factor and THD are ratios (1).
 *
 * Usage:
 *     results_table *t;
 *     if (results_load(st, session, &t, &e) != ML_OK) return cli_fail(&e);
 *     for (size_t i = 0; i < t->nrows; i++) use(&t->rows[i]);
 *     results_free(t);
 */
#ifndef ML_RESULTS_H
#define ML_RESULTS_H

#include <complex.h>
#include <stddef.h>
#include <stdint.h>

#include "core/effects.h"
#include "core/ueffs.h"
#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"
#include "db/store.h"

typedef enum results_source {
    RESULTS_NONE,     /* not analysed (no samples, or the fit refused them) */
    RESULTS_STORED,   /* the result stored with the step */
    RESULTS_ANALYSED, /* analysed now from the stored samples */
} results_source;

typedef struct results_row {
    int run_no, step_no;
    mount_test test;
    double freq_hz, bias_a, osc_a, amp_mm; /* set-points: Hz, A, A, mm */
    double force_n;                        /* engine-force amplitude set-point, N (transmissibility) */
    size_t nsamples;
    results_source source;
    /* measured (NAN when source is RESULTS_NONE) */
    double complex meas; /* transfer function at the fundamental */
    double se;           /* standard error of Re and of Im (phasor.h) */
    double mag, mag_se;  /* |H| and its standard error */
    double phase_deg, phase_se_deg;
    double k_re, k_im;    /* K', K'' N/mm (stiffness, tuning; NAN otherwise), se = se */
    double loss, loss_se; /* loss factor K''/K' (stiffness, tuning; NAN otherwise) */
    double thd;           /* THD of the output channel; NAN if not analysed */
    /* the model in force at the set-points */
    double complex model; /* NAN when it has no prediction there */
    double resid;         /* |meas - model| / (sqrt(2) se): about 1 on pure noise */
    /* transmissibility (extension): the current law measured, I/F_e in A/N (0
     * when none ran; NAN if not analysed), and the reduction zeta_Tr = T_r
     * over the model's passive T_r (eq. 4.32), measured and as the model
     * predicts with that law; NAN for the other tests */
    double complex law;
    double complex zeta, zeta_model;
} results_row;

typedef struct results_run {
    int run_no;
    mount_test test;
    double bias_a, osc_a, amp_mm; /* the first step's set-points */
    double force_n;               /* engine-force amplitude, N (transmissibility) */
    char plan[STORE_TEXT];
    int appended;         /* 1: appended to the session later (`run --append`) */
    char started_iso[24]; /* when it began, UTC ("" when only the session's start is known) */
    int64_t rig_id;       /* the rig it was taken on when not the session's, else 0 */
    size_t first, n;      /* rows[first .. first + n) */
} results_run;

typedef struct results_table {
    store_detail *detail;     /* the session as stored (owned) */
    mount_params params;      /* the model in force */
    effect_set eff;           /* its written effects borrow from detail or `written` */
    ueffs written;            /* the adopted version's written effects (owned) */
    int64_t model_id;         /* its version, 0: none stored */
    const char *model_source; /* "recorded with the session", "adopted version", "nominal" */
    size_t nrows, nruns;
    results_row *rows;
    results_run *runs;
} results_table;

/* Load session's steps, results and samples and fill a table.  Refuses
 * (ML_ENOTFOUND) an unknown session and (ML_EINVAL) a session with no
 * steps.  A step that cannot be analysed is kept with source RESULTS_NONE. */
ml_status results_load(store *st, int64_t session, results_table **out, ml_err *e);
void results_free(results_table *t);

/* The model (p, eff) of test t at freq_hz with drive d, as `mountlab
 * model` computes it; NAN + NAN*I when there is none (a harmonic balance
 * that does not converge, say). */
double complex results_model_at(const mount_params *p, const effect_set *eff, mount_test t, double freq_hz,
                                const mount_drive *d);

/* The drive a row's model value is computed with (set-points; for tuning
 * the measured current law, given as h). */
mount_drive results_drive(const results_row *r, double complex h);

/* "stored", "analysed", "none". */
const char *results_source_name(results_source s);

#endif
