/*
 * rawcsv.h - the raw sweep CSV of docs/raw-csv.md, read and written.
 *
 * The reader is strict: the first line must be "# mountlab-raw v1"; other
 * "# key=value" comments are metadata (sample_rate_hz goes to the dataset's
 * sample_rate_hz, the rest are kept verbatim in order; comments without '='
 * are ignored); the header must name run,test,step,freq_hz,bias_a,osc_a,
 * disp_amp_mm,t_s,current_a,displacement_mm,force_n in that order, then up to
 * DS_MAX_EXTRA extra channels (kept).  Every data line must have exactly the
 * header's column count, a positive integer run and step, a rig test of
 * physics.md, finite numbers everywhere, t_s strictly rising through the
 * file, the same test in every line of a run, the same set-points in every
 * line of a step, and each run (and each step in its run) in one block of
 * consecutive lines.  A blank line, a data line before the header or a file
 * without samples is refused too.  The first offence is reported as
 * ML_EPARSE with "NAME:LINE: what" and nothing is returned.
 *
 * The writer writes every number in the shortest of %.15g/%.16g/%.17g that
 * reads back to the same double (core/json.h's json_fmt_double, the
 * project's one round-trip format), so export -> import reproduces the
 * numbers exactly.
 *
 * Both work on memory (the reader on a buffer, which the fuzzer also drives;
 * the writer to a FILE*); the caller opens files, decompresses .gz, etc.
 */
#ifndef ML_RAWCSV_H
#define ML_RAWCSV_H

#include <stddef.h>
#include <stdio.h>

#include "core/dataset.h"
#include "core/ml_err.h"

#define RAWCSV_MAGIC "# mountlab-raw v1"

/* Parse len bytes of text (need not be NUL-terminated) into a new dataset
 * (*out, ds_free it).  name is the file name used in messages.  CRLF line
 * ends are accepted.  On failure *out is NULL and *e says "name:LINE: what". */
ml_status rawcsv_parse(const char *text, size_t len, const char *name, dataset **out, ml_err *e);

/* Read a whole stream (a file, a pipe from gzip -dc) and parse it. */
ml_status rawcsv_read(FILE *f, const char *name, dataset **out, ml_err *e);

/* Write d as raw CSV v1 to f: the magic line, sample_rate_hz (if known),
 * the metadata, the header with the extra channels, one row per sample.
 * ML_EIO (with strerror) if writing fails; ML_EINVAL if d cannot be
 * written as valid raw CSV (a metadata value with a newline, a test that is
 * not a rig test). */
ml_status rawcsv_write(FILE *f, const dataset *d, ml_err *e);

#endif
