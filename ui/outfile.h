/*
 * outfile.h - an output file that appears whole or not at all.
 *
 * Reports and exports are written to "<path>.tmp<pid>" in the same folder
 * and renamed over path only when everything was written and closed, so a
 * failure (a full disk, a bad session found half-way, a signal) never
 * leaves a partial file under the name the user asked for.  "-" writes
 * stdout directly.
 *
 * Usage:
 *     outfile of;
 *     if (outfile_open(&of, path, &e) != ML_OK) return cli_fail(&e);
 *     fputs(text, of.f);
 *     if (outfile_commit(&of, &e) != ML_OK) return cli_fail(&e);  // or outfile_abort(&of)
 */
#ifndef ML_OUTFILE_H
#define ML_OUTFILE_H

#include <stdio.h>

#include "core/ml_err.h"

typedef struct outfile {
    FILE *f;   /* write here */
    char *tmp; /* the temporary name (NULL for stdout) */
    const char *path;
} outfile;

/* Create the temporary file next to path; ML_EIO naming the folder and the
 * OS reason when it cannot be created. */
ml_status outfile_open(outfile *of, const char *path, ml_err *e);
/* Flush, close and rename into place; on any failure the temporary file is
 * removed and ML_EIO says why. */
ml_status outfile_commit(outfile *of, ml_err *e);
/* Close and remove the temporary file (nothing appears at path). */
void outfile_abort(outfile *of);

#endif
