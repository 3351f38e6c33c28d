/*
 * phasor_testcsv.h - a small raw-CSV reader for the analysis tests only.
 *
 * Reads shared/data's gzip-compressed raw CSV (raw-csv.md) into a dataset
 * through `gzip -dc`, trusting the file (no validation beyond numbers):
 * a stand-in until db/rawcsv is published, then the tests switch to it.
 */
#ifndef ML_PHASOR_TESTCSV_H
#define ML_PHASOR_TESTCSV_H

#include "core/dataset.h"

/* NULL on failure with e filled. */
dataset *phasor_testcsv_read_gz(const char *path, ml_err *e);

#endif
