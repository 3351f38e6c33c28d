/*
 * records.h - the one-shot commands' writes: each result of a command is
 * stored as one whole record, in one transaction, or not at all.
 *
 * The console writes through the shell's writer thread (app/shell.h); the
 * headless commands (`mountlab import`, `diagnose`, `identify`) have no
 * loop to keep live and write here, synchronously, on the connection they
 * read with.  ui/ calls these and never a store writer itself (the wall
 * scripts/layers.sh checks).
 *
 * Usage:
 *     records_store_diagnosis(st, sid, &report, json, 1, model_id, &new_id, &e);
 */
#ifndef ML_RECORDS_H
#define ML_RECORDS_H

#include <stdint.h>

#include "core/dataset.h"
#include "core/diagnose.h"
#include "core/ml_err.h"
#include "db/store.h"

/* A dataset (a raw CSV read) as a new session (store_import_dataset);
 * operator_ / note may be NULL. */
ml_status records_import(store *st, const dataset *d, const char *operator_, const char *note, int64_t *session,
                         ml_err *e);

/* The diagnosis r of session (json: diagnose_json's text of it) as its
 * "diagnose" report and, when adopt is set and r found something (verdict
 * not DIAG_NONE), the extended model core/diagnose makes of it as a new
 * version (parent: the one in force) adopted at once.  *new_id = that
 * version, 0 when none was adopted.  adopt with an unexplained verdict is
 * refused (ML_EINVAL, diagnose_adoptable's reason) and stores nothing: the
 * caller stores the report alone with adopt 0. */
ml_status records_store_diagnosis(store *st, int64_t session, const diag_report *r, const char *json, int adopt,
                                  int64_t parent, int64_t *new_id, ml_err *e);

/* An identified model p of session as a new version (parent: the one in
 * force, no effects), and the report that names it: report(id, arg, e)
 * makes its JSON (malloc'd; NULL with e set on failure), stored as the "identify"
 * report and handed back in *json (the caller frees it).  *model_id = the
 * new version.  Not adopted: identify proposes, the operator adopts. */
ml_status records_store_identification(store *st, int64_t session, int64_t parent, const mount_params *p,
                                       char *(*report)(long long model_id, void *arg, ml_err *e), void *arg,
                                       int64_t *model_id, char **json, ml_err *e);

#endif
