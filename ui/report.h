/*
 * report.h - a stored session as one self-contained HTML test report.
 *
 * What a test ends in and what goes to a colleague, a customer or a thesis
 * (issue 16, docs/report.md): one HTML file with no network references, no
 * scripts and no fonts to fetch, every chart inline SVG drawn by ui/chart,
 * and a print stylesheet that fits A4 and Letter.  Contents, in order:
 *
 *   - header: session, dates, operator, rig (its descriptor), the model in
 *     force and its lineage, notes and events;
 *   - per run: Bode magnitude and phase (and K', K'' for stiffness and
 *     tuning runs) of the measured points with 95% error bars (1.96 se)
 *     beside the model curve, log frequency; a table of every step
 *     (ui/results: set-points, measured value, standard error, model,
 *     normalised residual, THD);
 *   - the GM requirement check (thesis Figure 2-15, core/gmreq) of every
 *     stiffness and tuning run, with its numbers;
 *   - the stored diagnosis, if any: verdict and gap before and after, the
 *     model before and after drawn over the points, then every field of the
 *     stored report (ui/report_tree, so new fields need no change here);
 *   - the stored identification, if any: parameters with their intervals.
 *
 * Each chart is an <svg class="chart"> inside <figure class="panel"
 * data-run="N" data-panel="mag|phase|kre|kim|diag">, which is what tests and
 * scripts count.  Reading the store only; nothing is written to it.
 */
#ifndef ML_REPORT_H
#define ML_REPORT_H

#include <stdint.h>

#include "core/ml_err.h"
#include "db/store.h"
#include "ui/svg.h"

/* Append the report of session to o.  ML_ENOTFOUND: no such session;
 * ML_EINVAL: a session without steps; ML_ENOMEM; a store failure. */
ml_status report_render(store *st, int64_t session, svg_out *o, ml_err *e);

/* Render and write to path ("-": stdout) through a temporary file renamed
 * into place: on any refusal or failure no file appears at path. */
ml_status report_write(store *st, int64_t session, const char *path, ml_err *e);

#endif
