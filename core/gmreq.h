/*
 * gmreq.h - GM's powertrain-mount requirements (thesis Figure 2-15) checked
 * against a measured stiffness sweep.
 *
 * The table lists seven driving conditions, each with an engine-displacement
 * class (peak-to-peak), a frequency band and words for the stiffness and
 * damping wanted.  Only one criterion is a number: requirements 3 and 4 ask
 * that the "high frequency dynamic stiffness not ... exceed 3 times low
 * frequency dynamic stiffness".  That is checked, pass or fail, with the
 * numbers and bands used; the rest ("low stiffness", "high damping") give no
 * threshold, so they are reported as not measurable together with the
 * sweep's figures in their band, for a person to judge.  The reading of
 * every requirement is in gmreq_table[] (and docs/analysis.md).
 *
 * Input: the analysed steps of ONE sweep (one run: one test, bias and
 * amplitude), stiffness or tuning, in any order.  Units: Hz, mm, N/mm.
 */
#ifndef ML_GMREQ_H
#define ML_GMREQ_H

#include <stddef.h>

#include "core/ml_err.h"
#include "core/phasor.h"

#define GMREQ_COUNT 7
#define GMREQ_LOW_HZ 10.0     /* "low frequency": the sweep's steps at or below this */
#define GMREQ_RATIO_LIMIT 3.0 /* requirements 3 and 4 */
#define GMREQ_PP_TOL 0.1      /* relative tolerance on the displacement classes */

typedef struct gmreq_desc {
    int number;            /* 1..7, as Figure 2-15 numbers them */
    const char *condition; /* the customer application, shortened */
    double f_lo, f_hi;     /* the table's frequency band, Hz */
    double pp_min, pp_max; /* displacement class, peak-to-peak mm (0 / INFINITY: open) */
    const char *stiffness; /* the table's words */
    const char *damping;
    int ratio_check;     /* 1: the 3x criterion applies (requirements 3, 4) */
    const char *reading; /* how mountlab reads it, one sentence */
} gmreq_desc;

extern const gmreq_desc gmreq_table[GMREQ_COUNT];

typedef enum gmreq_verdict {
    GMREQ_PASS,           /* the numeric criterion holds */
    GMREQ_FAIL,           /* it does not */
    GMREQ_NOT_MEASURABLE, /* no numeric criterion: figures only */
    GMREQ_NOT_APPLICABLE, /* the sweep's displacement is outside the requirement's class */
    GMREQ_NO_DATA,        /* the sweep has no steps in a band the criterion needs */
} gmreq_verdict;

/* "pass", "fail", "not measurable", "not applicable", "no data". */
const char *gmreq_verdict_name(gmreq_verdict v);

typedef struct gmreq_check {
    int number;
    gmreq_verdict verdict;
    double pp_mm; /* the sweep's measured peak-to-peak displacement (median), mm */
    /* the requirement's band as covered by the sweep */
    double band_lo, band_hi;   /* lowest and highest step frequency inside the band, Hz */
    int nband;                 /* steps inside the band */
    int partial;               /* 1: the sweep covers only part of the table's band */
    double mag_min, mag_max;   /* |K| over the band, N/mm */
    double loss_min, loss_max; /* loss factor over the band */
    /* the ratio criterion (ratio_check only) */
    double low_lo, low_hi; /* steps used for the low-frequency reference, Hz */
    int nlow;
    double k_low, k_low_se;   /* mean |K| there, N/mm */
    double k_high, k_high_se; /* highest |K| in the band, N/mm */
    double f_high;            /* its frequency, Hz */
    double ratio, ratio_se;   /* k_high / k_low */
    double margin_sd;         /* (limit - ratio) / ratio_se: > 2 a clear pass, < -2 a clear fail */
    char note[200];           /* one sentence: what was compared, or why not */
} gmreq_check;

/* Check the steps[0..n) of one stiffness or tuning sweep against every
 * requirement.  k_low_ref > 0 replaces the low-frequency reference (N/mm),
 * e.g. from a passive sweep when a tuning sweep covers only 35-60 Hz; 0 to
 * take it from the steps.  Refuses (ML_EINVAL) an empty sweep or steps of
 * another test. */
ml_status gmreq_evaluate(const phasor_step *steps, size_t n, double k_low_ref, gmreq_check out[GMREQ_COUNT],
                         ml_err *e);

#endif
