/*
 * diagnose_priv.h - what core/diagnose.c (the workflow) and
 * core/diagnose_text.c (where, residual descriptions, summaries, JSON) and
 * core/diagnose_limits.c (detection limits) and core/nextexp.c (the next
 * experiment, which predicts steps not yet recorded from the same data)
 * share.  Not a public interface: nothing else includes it.
 */
#ifndef ML_DIAGNOSE_PRIV_H
#define ML_DIAGNOSE_PRIV_H

#include <complex.h>

#include "core/diagnose.h"
#include "core/interfere.h"
#include "core/phasor.h"
#include "core/predict.h"

#define NH PREDICT_NHARM
#define RESOLVED PHASOR_RESOLVED /* a harmonic counts when measured at >= 4 se (P ~ 3e-4 on noise) */

typedef struct dstep {
    mount_test test;
    int run_no, step_no, held; /* held: odd step numbers, kept out of the fits */
    double freq_hz, bias_a, osc_a, disp_mm;
    double t_mid; /* the middle of the window on the session clock, s */
    predict_point pt;
    double complex raw[NH];        /* harmonic k+1 per input amplitude, input phase 0, as recorded */
    double complex ls[NH], lc[NH]; /* the detected line's share of raw per unit amplitude of
                                      sin(2 pi f t), cos(2 pi f t) (zero without a line) */
    double complex meas[NH];       /* raw minus the line in use: what models are compared with */
    double se[NH], se_out0;        /* per component (the line taken out); se_out0: output-only */
    int use[NH];                   /* in the reported gap */
    double complex pred[NH];       /* scratch: the model under evaluation */
    double sig_out, sig_in;        /* residual noise RMS of the output (force) and input channels */
    double sig_other;              /* RMS of the input channel this test does not drive (the
                                      current in a stiffness step, the blocked shaker's displacement
                                      in an actuator step): the other test's input noise */
    double dt;                     /* sample interval, s (0: unknown) */
    size_t nsamp;                  /* samples in the window */
    predict_warm warm;
} dstep;

struct diag_data {
    size_t n;
    dstep *s;
    unsigned tests;         /* EFF_SHOWS_* bits present */
    size_t nterms;          /* reported-gap terms */
    size_t nskipped;        /* steps the analysis refused */
    char skip_msg[200];     /* why, for the last of them */
    interfere_line line;    /* the samples' line search */
    double t_first, t_last; /* session clock span of the steps, s */
    int threads;            /* the steps' predictions on this many threads (>= 1) */
    struct diag_bak *bak;   /* with threads > 1: each step as it was (diagnose.c) */
};

enum { SUB_ALL, SUB_TRAIN, SUB_HELD };

unsigned diag_test_bit(mount_test t);

/* Predictions into s->pred for every step (all tests). */
ml_status diag_predict_all(diag_data *dd, const mount_params *p, const effect_set *eff, ml_err *e);

/* The gains every candidate frees (params_table indices, at most 3). */
int diag_gain_params(unsigned tests, const effect_set *eff, int idx[3]);

/* The nominal parameters a refit frees (params_table indices). */
int diag_refit_params(unsigned tests, const effect_set *eff, int idx[PARAM_COUNT]);

/* r->limits for the model in force (diagnose_limits.c). */
void diag_detection_limits(diag_data *dd, const mount_params *p0, const effect_set *e0, diag_report *r);

/* Where the model (p, eff) misses, into r->where (appended). */
void diag_describe(diag_data *dd, const mount_params *p, const effect_set *eff, diag_report *r);

/* r->summary from the rest of the report. */
void diag_summarise(diag_report *r);

/* r->separate for an ambiguous verdict: which steps would tell r->alt[0]
 * from r->alt[1] (core/nextexp.c). */
void diag_separation(diag_data *dd, diag_report *r);

/* "eddy_lag + sensor_delay" for a mask, into buf. */
const char *diag_mask_names(const effect_set *s, unsigned mask, char *buf, size_t len);

#endif
