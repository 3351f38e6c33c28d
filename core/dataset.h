/*
 * dataset.h - a session's recorded sweeps in memory: runs, steps, samples.
 *
 * The one in-memory shape of measured data: the raw CSV reader fills it
 * (db/rawcsv), the store saves and loads it (db/store), the analysis, the
 * identification and the diagnosis read it (core/), the exporter writes it.
 * Plain data with owned arrays; ds_free releases everything.
 *
 * Units: s, A, mm, N; freq in Hz; extra channels in their own units.
 */
#ifndef ML_DATASET_H
#define ML_DATASET_H

#include <stddef.h>
#include <stdint.h>

#include "core/ml_err.h"
#include "core/mount.h"

#define DS_MAX_EXTRA 4 /* optional channels beyond the three of raw-csv.md */
#define DS_NAME_LEN 32
#define DS_MAX_META 32

typedef struct ds_step {
    int step_no;                 /* numbers the frequency steps within a run, from 1 */
    double freq_hz;              /* excitation frequency set-point, Hz */
    double bias_a;               /* bias current set-point, A */
    double osc_a;                /* oscillation amplitude set-point, A */
    double disp_amp_mm;          /* shaker amplitude set-point, mm */
    double force_amp_n;          /* engine-force amplitude set-point, N (transmissibility; 0 otherwise;
                             ds_add_step sets 0, the reader and the store set it after) */
    size_t n, cap;               /* samples held, allocated */
    double *t;                   /* s, rising */
    double *current_a;           /* A */
    double *disp_mm;             /* mm */
    double *force_n;             /* N */
    double *extra[DS_MAX_EXTRA]; /* the dataset's extra channels, in order */
} ds_step;

typedef struct ds_run {
    int run_no;      /* numbers a sweep within the session, from 1 */
    mount_test test; /* one of the rig's tests */
    int64_t started; /* when the run began, Unix s (UTC); 0: not known apart from its
                          session's start (ds_add_run sets 0) */
    int appended;    /* 1: appended to its session after the session was recorded
                          (`mountlab run --append`); started is then its own */
    size_t nsteps, cap;
    ds_step *steps;
} ds_run;

typedef struct dataset {
    double sample_rate_hz;                      /* 0 if unknown */
    int nextra;                                 /* extra channels, 0..DS_MAX_EXTRA */
    char extra_name[DS_MAX_EXTRA][DS_NAME_LEN]; /* e.g. "accel_ms2" */
    int nmeta;                                  /* other "# key=value" metadata */
    char meta_key[DS_MAX_META][DS_NAME_LEN];
    char *meta_val[DS_MAX_META]; /* owned strings */
    size_t nruns, cap;
    ds_run *runs;
} dataset;

/* A new empty dataset *out (zeroed, owned by the caller; ds_free it, NULL is
 * fine).  ML_ENOMEM, and *out NULL, if memory is short. */
ml_status ds_new(dataset **out, ml_err *e);
void ds_free(dataset *d);

/* Append a run / a step / a sample; return NULL / ML_ENOMEM on failure.
 * Pointers returned stay valid until the next ds_add_run (runs) or
 * ds_add_step on the same run (steps). */
ds_run *ds_add_run(dataset *d, int run_no, mount_test test);
ds_step *ds_add_step(ds_run *r, int step_no, double freq_hz, double bias_a, double osc_a, double disp_amp_mm);
/* extra may be NULL when nextra == 0. */
ml_status ds_add_sample(const dataset *d, ds_step *s, double t, double current_a, double disp_mm, double force_n,
                        const double *extra);

/* Set (or replace) a metadata value; key must be < DS_NAME_LEN. */
ml_status ds_set_meta(dataset *d, const char *key, const char *val);
const char *ds_get_meta(const dataset *d, const char *key);

/* Totals, for reports. */
size_t ds_count_steps(const dataset *d);
size_t ds_count_samples(const dataset *d);

#endif
