/*
 * uff.h - Universal File Format dataset 58 ("Function at Nodal DOF"), the
 * ASCII form that NVH tools (Simcenter Testlab, ME'scope, pyuff, MATLAB
 * readers) take: `mountlab export SESSION --uff FILE` writes one record
 * per run, the measured frequency response over frequency.
 *
 * The layout follows the published description of dataset 58 (SDRC, as
 * kept by UC-SDRL) record by record; every record is at most 80 columns:
 *
 *     "    -1"                                  I6 delimiter
 *     "    58"                                  I6 dataset number
 *     records 1-5   ID lines                    80A1 (never blank: "NONE")
 *                   (3: "DD-MMM-YY HH:MM:SS", the run's date)
 *     record 6      DOF identification          2(I5,I10),2(1X,10A1,I10,I4)
 *                   function type 4 (FRF), id, version, load case 0,
 *                   response entity/node/direction, reference ones
 *     record 7      data form                   3I10,3E13.5
 *                   6 (complex double), N pairs, 0 (uneven), 0, 0, z
 *     records 8-11  abscissa, ordinate numerator, ordinate denominator,
 *                   z-axis characteristics      I10,3I5,2(1X,20A1)
 *     record 12     data, case 8 (complex double, uneven abscissa):
 *                   one line per point          E13.5,2E20.12
 *                   frequency (Hz), Re, Im
 *     "    -1"
 *
 * Numbers are written as Fortran's Ew.d edit descriptor writes them: a
 * mantissa 0.ddd...d, then E and a signed two-digit exponent (three digits
 * without the E past 99), right-justified in w columns.
 */
#ifndef ML_UFF_H
#define ML_UFF_H

#include <complex.h>
#include <stddef.h>
#include <stdio.h>

#include "core/ml_err.h"

#define UFF_LINE 80

/* Specific data types of records 8-11 (the published table). */
enum {
    UFF_DT_UNKNOWN = 0,
    UFF_DT_GENERAL = 1,
    UFF_DT_DISPLACEMENT = 8,
    UFF_DT_REACTION_FORCE = 9,
    UFF_DT_ACCELERATION = 12,
    UFF_DT_EXCITATION_FORCE = 13,
    UFF_DT_FREQUENCY = 18,
};

/* One axis' characteristics (records 8-11). */
typedef struct uff_axis {
    int data_type; /* UFF_DT_* */
    int len_exp, force_exp, temp_exp;
    const char *label, *units; /* at most 20 characters shown; NULL: "NONE" */
} uff_axis;

/* One dataset 58 record: a frequency response function. */
typedef struct uff_frf {
    const char *id[5];       /* ID lines 1-5 (NULL or "": "NONE"), cut to 80 */
    int func_id, version;    /* record 6 fields 2 and 3 */
    const char *resp_entity; /* 10 characters at most, e.g. "MOUNT" */
    int resp_node, resp_dir;
    const char *ref_entity;
    int ref_node, ref_dir;
    double z;                  /* record 7 z-axis value */
    uff_axis x, num, den, zax; /* records 8, 9, 10, 11 */
    size_t n;                  /* points, >= 1 */
    const double *freq_hz;
    const double complex *h;
} uff_frf;

/* Fortran Ew.d of v into out (w + 1 bytes at least): e.g. w=13, d=5:
 * "  0.12346E+02".  Non-finite values are written as w asterisks, as
 * Fortran does for what it cannot represent. */
void uff_fortran_e(double v, int w, int d, char *out);

/* Write r as one dataset 58 (delimiters included) to f.  Refuses
 * (ML_EINVAL) n == 0 or a non-finite value; ML_EIO if f fails. */
ml_status uff_write_frf(FILE *f, const uff_frf *r, ml_err *e);

#endif
