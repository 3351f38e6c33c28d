/*
 * schema.h - the store's SQL schema and its migrations, in one place.
 *
 * The schema is versioned with PRAGMA user_version.  SCHEMA_VERSION is the
 * version this build writes; schema_migrate() brings a file of any older
 * version up to it in place, one step at a time, inside one transaction (an
 * interrupted upgrade leaves the file at its old version).  Every step is
 * kept verbatim: step 1 is the original CREATE script, step v takes a file
 * from v-1 to v, and a new file is made by running steps 1..SCHEMA_VERSION,
 * so fresh and upgraded files go through the same SQL and a test can build
 * a file of any older version (steps 1..v) and check it upgrades.
 */
#ifndef ML_SCHEMA_H
#define ML_SCHEMA_H

#include <sqlite3.h>

#include "core/ml_err.h"

#define SCHEMA_VERSION 6

/* The SQL of step v (1..SCHEMA_VERSION), or NULL.  Does not set
 * user_version. */
const char *schema_step(int v);

/* The file's version (PRAGMA user_version); -1 on error. */
int schema_version(sqlite3 *db);

/* Create the current schema in an empty file, or upgrade an older one;
 * refuses a file newer than this build (ML_EDB). */
ml_status schema_migrate(sqlite3 *db, ml_err *e);

#endif
