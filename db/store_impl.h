/*
 * store_impl.h - what db/store.c and db/store_records.c share; not part of
 * the store's contract (that is store.h).  Helpers return ML_EDB with
 * SQLite's text in *e, like the public functions.
 */
#ifndef ML_STORE_IMPL_H
#define ML_STORE_IMPL_H

#include <sqlite3.h>
#include <stdint.h>

#include "db/store.h"

enum { Q_CHUNK, Q_STEP, Q_RUN, Q_CHUNK_SEQ, Q_COUNT };

struct store {
    sqlite3 *db;
    int readonly;
    int in_tx;                /* an explicit store_tx_begin is open */
    sqlite3_stmt *q[Q_COUNT]; /* cached hot statements */
    unsigned char *buf;       /* chunk encoding buffer */
    size_t bufcap;
};

/* "what: SQLite's message" as ML_EDB. */
ml_status store_fail_db(store *st, ml_err *e, const char *what);
double store_now(void); /* wall clock, Unix s */
ml_status store_exec(store *st, const char *sql, ml_err *e);
ml_status store_prep(store *st, const char *sql, sqlite3_stmt **q, ml_err *e);
/* Cached statement number which (Q_*), reset with bindings cleared. */
sqlite3_stmt *store_cached(store *st, int which, const char *sql, ml_err *e);
/* Step an INSERT/UPDATE to completion and reset it. */
ml_status store_done(store *st, sqlite3_stmt *q, const char *what, ml_err *e);
/* NULL binds NULL; invalid UTF-8 is bound with U+FFFD in its place. */
void store_bind_text(sqlite3_stmt *q, int i, const char *s);
void store_copy_col(char *dst, size_t cap, sqlite3_stmt *q, int col);
/* A write outside store_tx_begin is its own transaction: begin one if none
 * is open (*began says so), and end it with the write's status. */
ml_status store_begin_auto(store *st, int *began, ml_err *e);
ml_status store_end_auto(store *st, int began, ml_status s, ml_err *e);
/* Little-endian integers of 4 or 8 bytes. */
void store_put_le(unsigned char *p, uint64_t u, int bytes);
uint64_t store_get_le(const unsigned char *p, int bytes);
/* mount_params as {"K_r":180,...} (core/json's compact form: names from
 * params_table, numbers that read back exactly, a non-finite one as null;
 * cap PARAM_COUNT * 48 always fits) and back (fields not named, or null,
 * keep their nominal value; -1 if malformed). */
void store_params_json(const mount_params *p, char *buf, size_t cap);
int store_params_from_json(const char *js, mount_params *p);

#endif
