/*
 * phasor_testcsv.h - read the example sweeps of tests/data (gzip-compressed raw CSV).
 *
 * `gzip -dc` piped into db/rawcsv's strict reader (the product's own), for
 * the analysis tests that check the model against the independent data.
 */
#ifndef ML_PHASOR_TESTCSV_H
#define ML_PHASOR_TESTCSV_H

#include "core/dataset.h"

/* The dataset of the .csv.gz at path; NULL on failure with e filled. */
dataset *phasor_testcsv_read_gz(const char *path, ml_err *e);

/* path of file name in $MOUNTLAB_TESTDATA (scripts/runtests.sh sets it to the
 * repository's tests/data; default tests/data, relative to the top), in buf. */
const char *phasor_testcsv_data_path(const char *name, char *buf, size_t len);

#endif
