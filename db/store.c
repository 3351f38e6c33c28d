/*
 * store.c - sessions, runs, steps and samples in SQLite (see store.h).
 *
 * Hot path: store_append_samples during live recording (db/ingest) and
 * store_import_dataset; both encode chunks into one reusable buffer and bind
 * them to cached prepared statements.  Everything else is rare and simple.
 * The records beside the samples (listings, details, results, events,
 * models, reports) are in store_records.c; what both share is in
 * store_impl.h.
 */
#include "db/store.h"

#include <math.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/time.h>

#include "core/json.h"
#include "db/schema.h"
#include "db/store_impl.h"

/* ---- small helpers ----------------------------------------------------- */

ml_status store_fail_db(store *st, ml_err *e, const char *what)
{
    return ml_err_set(e, ML_EDB, "%s: %s", what, sqlite3_errmsg(st->db));
}

double store_now(void)
{
    struct timeval tv;
    gettimeofday(&tv, NULL);
    return tv.tv_sec + tv.tv_usec * 1e-6;
}

ml_status store_exec(store *st, const char *sql, ml_err *e)
{
    char *msg = NULL;
    if (sqlite3_exec(st->db, sql, NULL, NULL, &msg) == SQLITE_OK)
        return ML_OK;
    ml_err_set(e, ML_EDB, "%s: %s", sql, msg ? msg : sqlite3_errmsg(st->db));
    sqlite3_free(msg);
    return ML_EDB;
}

ml_status store_prep(store *st, const char *sql, sqlite3_stmt **q, ml_err *e)
{
    if (sqlite3_prepare_v2(st->db, sql, -1, q, NULL) != SQLITE_OK)
        return store_fail_db(st, e, "prepare");
    return ML_OK;
}

/* A cached statement, reset and with its bindings cleared. */
sqlite3_stmt *store_cached(store *st, int which, const char *sql, ml_err *e)
{
    if (!st->q[which]) {
        if (sqlite3_prepare_v3(st->db, sql, -1, SQLITE_PREPARE_PERSISTENT, &st->q[which], NULL) != SQLITE_OK) {
            store_fail_db(st, e, "prepare");
            return NULL;
        }
    }
    sqlite3_reset(st->q[which]);
    sqlite3_clear_bindings(st->q[which]);
    return st->q[which];
}

/* Step q to completion (an INSERT/UPDATE); ML_EDB with what on failure. */
ml_status store_done(store *st, sqlite3_stmt *q, const char *what, ml_err *e)
{
    int rc = sqlite3_step(q);
    if (rc != SQLITE_DONE && rc != SQLITE_ROW) {
        ml_status s = store_fail_db(st, e, what);
        sqlite3_reset(q);
        return s;
    }
    sqlite3_reset(q);
    return ML_OK;
}

/* Text from outside (a rig's firmware name, an operator typed on a terminal
 * in another encoding, a CSV's metadata) is stored as valid UTF-8: SQLite's
 * json functions and every reader expect it (issue 14: invalid bytes in
 * rigs.name were stored as they came). */
void store_bind_text(sqlite3_stmt *q, int i, const char *s)
{
    size_t n = s ? strlen(s) : 0;
    if (!s) {
        sqlite3_bind_null(q, i);
    } else if (json_utf8_valid(s, n)) {
        sqlite3_bind_text(q, i, s, (int)n, SQLITE_TRANSIENT);
    } else {
        size_t need = json_utf8_clean(NULL, 0, s, n);
        char *c = malloc(need + 1);
        if (c) {
            json_utf8_clean(c, need + 1, s, n);
            sqlite3_bind_text(q, i, c, (int)need, free);
        } else {
            sqlite3_bind_null(q, i); /* out of memory: NOT NULL columns refuse the row */
        }
    }
}

void store_copy_col(char *dst, size_t cap, sqlite3_stmt *q, int col)
{
    const unsigned char *s = sqlite3_column_text(q, col);
    snprintf(dst, cap, "%s", s ? (const char *)s : "");
}

/* Implicit transactions: a write outside store_tx_begin is its own. */
ml_status store_begin_auto(store *st, int *began, ml_err *e)
{
    *began = 0;
    if (st->readonly)
        return ml_err_set(e, ML_EINVAL, "the store is open read-only");
    if (st->in_tx)
        return ML_OK;
    if (store_exec(st, "BEGIN IMMEDIATE", e) != ML_OK)
        return ML_EDB;
    *began = 1;
    st->in_tx = 1; /* calls made inside join this transaction */
    return ML_OK;
}

ml_status store_end_auto(store *st, int began, ml_status s, ml_err *e)
{
    if (!began)
        return s;
    st->in_tx = 0;
    if (s == ML_OK && store_exec(st, "COMMIT", e) == ML_OK)
        return ML_OK;
    sqlite3_exec(st->db, "ROLLBACK", NULL, NULL, NULL);
    return s == ML_OK ? ML_EDB : s;
}

/* ---- open / close / transactions ----------------------------------------- */

ml_status store_open(store **out, const char *path, unsigned flags, ml_err *e)
{
    *out = NULL;
    store *st = calloc(1, sizeof *st);
    if (!st)
        return ml_err_set(e, ML_ENOMEM, "open store %s: out of memory", path);
    st->readonly = (flags & STORE_READONLY) != 0;
    int oflags = st->readonly ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE;
    if (sqlite3_open_v2(path, &st->db, oflags | SQLITE_OPEN_NOMUTEX, NULL) != SQLITE_OK) {
        ml_err_set(e, ML_EDB, "open store %s: %s", path, st->db ? sqlite3_errmsg(st->db) : "out of memory");
        store_close(st);
        return ML_EDB;
    }
    sqlite3_busy_timeout(st->db, 5000);
    sqlite3_extended_result_codes(st->db, 1);
    ml_status s = ML_OK;
    /* WAL: readers never block the writer; FULL: a returned commit is on disk. */
    if (!st->readonly)
        s = store_exec(st, "PRAGMA journal_mode=WAL", e);
    if (s == ML_OK)
        s = store_exec(st, "PRAGMA foreign_keys=ON; PRAGMA synchronous=FULL", e);
    if (s == ML_OK && (flags & STORE_NO_AUTOCHECKPOINT))
        s = store_exec(st, "PRAGMA wal_autocheckpoint=0", e);
    if (s == ML_OK && !st->readonly)
        s = schema_migrate(st->db, e);
    if (s == ML_OK && st->readonly) {
        int v = schema_version(st->db);
        if (v != SCHEMA_VERSION)
            s = ml_err_set(e, ML_EDB,
                           v < 0 ? "%s: not a mountlab store (%d)"
                                 : "%s has schema version %d; this mountlab reads %d "
                                   "(open it read-write once to upgrade)",
                           path, v, SCHEMA_VERSION);
    }
    if (s != ML_OK) {
        if (s == ML_EDB && !strstr(e ? e->msg : "", path))
            ml_err_prefix(e, "open store %s: ", path);
        store_close(st);
        return s;
    }
    *out = st;
    return ML_OK;
}

void store_close(store *st)
{
    if (!st)
        return;
    for (int i = 0; i < Q_COUNT; i++)
        sqlite3_finalize(st->q[i]);
    if (st->in_tx)
        sqlite3_exec(st->db, "ROLLBACK", NULL, NULL, NULL);
    sqlite3_close(st->db);
    free(st->buf);
    free(st);
}

ml_status store_checkpoint(store *st, ml_err *e)
{
    int rc = sqlite3_wal_checkpoint_v2(st->db, NULL, SQLITE_CHECKPOINT_PASSIVE, NULL, NULL);
    return rc == SQLITE_OK || rc == SQLITE_BUSY ? ML_OK : store_fail_db(st, e, "checkpoint");
}

int store_schema_version(store *st) { return schema_version(st->db); }

ml_status store_tx_begin(store *st, ml_err *e)
{
    if (st->in_tx)
        return ml_err_set(e, ML_EINVAL, "store transaction already open");
    if (st->readonly)
        return ml_err_set(e, ML_EINVAL, "the store is open read-only");
    if (store_exec(st, "BEGIN IMMEDIATE", e) != ML_OK)
        return ML_EDB;
    st->in_tx = 1;
    return ML_OK;
}

ml_status store_tx_commit(store *st, ml_err *e)
{
    if (!st->in_tx)
        return ml_err_set(e, ML_EINVAL, "no store transaction open");
    ml_status s = store_exec(st, "COMMIT", e);
    if (s != ML_OK)
        sqlite3_exec(st->db, "ROLLBACK", NULL, NULL, NULL);
    st->in_tx = 0;
    return s;
}

void store_tx_rollback(store *st)
{
    if (st->in_tx)
        sqlite3_exec(st->db, "ROLLBACK", NULL, NULL, NULL);
    st->in_tx = 0;
}

/* ---- rigs -------------------------------------------------------------- */

ml_status store_add_rig(store *st, const char *name, const char *descriptor_json, int64_t *rig_id, ml_err *e)
{
    int began;
    if (!descriptor_json)
        return ml_err_set(e, ML_EINVAL, "add rig: no descriptor");
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st,
                   "INSERT INTO rigs(name, descriptor, first_seen) VALUES(?1, ?2, ?3)"
                   " ON CONFLICT(descriptor) DO UPDATE SET name = name RETURNING id",
                   &q, e);
    if (s == ML_OK) {
        store_bind_text(q, 1, name ? name : "");
        store_bind_text(q, 2, descriptor_json);
        sqlite3_bind_int64(q, 3, (int64_t)store_now());
        int rc = sqlite3_step(q);
        if (rc == SQLITE_ROW)
            *rig_id = sqlite3_column_int64(q, 0);
        else if (rc == SQLITE_CONSTRAINT_CHECK)
            s = ml_err_set(e, ML_EINVAL, "add rig: the descriptor is not valid JSON");
        else
            s = store_fail_db(st, e, "add rig");
        sqlite3_finalize(q);
    }
    return store_end_auto(st, began, s, e);
}

/* ---- sample chunks ----------------------------------------------------- */

static int fits_float(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if ((double)(float)v[i] != v[i])
            return 0;
    return 1;
}

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
#define LITTLE_ENDIAN_HOST 1
#else
#define LITTLE_ENDIAN_HOST 0
#endif

void store_put_le(unsigned char *p, uint64_t u, int bytes)
{
    for (int b = 0; b < bytes; b++)
        p[b] = (unsigned char)(u >> (8 * b));
}

uint64_t store_get_le(const unsigned char *p, int bytes)
{
    uint64_t u = 0;
    for (int b = 0; b < bytes; b++)
        u |= (uint64_t)p[b] << (8 * b);
    return u;
}

/* Encode nch channels of n values into st->buf; returns its size, 0 on ENOMEM. */
static size_t chunk_encode(store *st, const double *const *ch, int nch, size_t n, unsigned *enc)
{
    size_t need = (size_t)nch * n * 8;
    if (need > st->bufcap) {
        unsigned char *p = realloc(st->buf, need);
        if (!p)
            return 0;
        st->buf = p;
        st->bufcap = need;
    }
    size_t off = 0;
    *enc = 0;
    for (int c = 0; c < nch; c++) {
        int f32 = fits_float(ch[c], n);
        *enc |= (unsigned)f32 << c;
        if (f32) {
            for (size_t i = 0; i < n; i++, off += 4) {
                float f = (float)ch[c][i];
                uint32_t u;
                memcpy(&u, &f, 4);
                store_put_le(st->buf + off, u, 4);
            }
        } else if (LITTLE_ENDIAN_HOST) { /* the file's byte order already */
            memcpy(st->buf + off, ch[c], n * 8);
            off += n * 8;
        } else {
            for (size_t i = 0; i < n; i++, off += 8) {
                uint64_t u;
                memcpy(&u, &ch[c][i], 8);
                store_put_le(st->buf + off, u, 8);
            }
        }
    }
    return off;
}

/* Decode one chunk into the step's channels (nch must match the dataset). */
static ml_status chunk_decode(const dataset *d, ds_step *s, const unsigned char *p, size_t len, size_t n, int nch,
                              unsigned enc, ml_err *e)
{
    size_t need = 0;
    for (int c = 0; c < nch; c++)
        need += n * ((enc >> c & 1) ? 4 : 8);
    if (nch != 4 + d->nextra || need != len)
        return ml_err_set(e, ML_EDB, "corrupt sample chunk (%zu bytes for %zu x %d values)", len, n, nch);
    size_t off = 0;
    double row[4 + DS_MAX_EXTRA] = {0};
    size_t base = s->n;
    for (size_t i = 0; i < n; i++) /* grow the step, then fill column by column */
        if (ds_add_sample(d, s, 0, 0, 0, 0, row + 4) != ML_OK)
            return ml_err_set(e, ML_ENOMEM, "load samples: out of memory");
    for (int c = 0; c < nch; c++) {
        double *dst = c == 0   ? s->t
                      : c == 1 ? s->current_a
                      : c == 2 ? s->disp_mm
                      : c == 3 ? s->force_n
                               : s->extra[c - 4];
        int w = (enc >> c & 1) ? 4 : 8;
        if (w == 8 && LITTLE_ENDIAN_HOST) {
            memcpy(&dst[base], p + off, n * 8);
            off += n * 8;
            continue;
        }
        for (size_t i = 0; i < n; i++, off += w) {
            uint64_t u = store_get_le(p + off, w);
            if (w == 4) {
                uint32_t u32 = (uint32_t)u;
                float f;
                memcpy(&f, &u32, 4);
                dst[base + i] = f;
            } else {
                memcpy(&dst[base + i], &u, 8);
            }
        }
    }
    return ML_OK;
}

static ml_status insert_chunk(store *st, int64_t step, int64_t seq, const double *const *ch, int nch, size_t n,
                              ml_err *e)
{
    unsigned enc;
    size_t len = chunk_encode(st, ch, nch, n, &enc);
    if (!len)
        return ml_err_set(e, ML_ENOMEM, "store samples: out of memory");
    sqlite3_stmt *q = store_cached(st, Q_CHUNK,
                                   "INSERT OR REPLACE INTO samples(step_id, seq, n, nch, enc, data)"
                                   " VALUES(?1, ?2, ?3, ?4, ?5, ?6)",
                                   e);
    if (!q)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, step);
    sqlite3_bind_int64(q, 2, seq);
    sqlite3_bind_int64(q, 3, (int64_t)n);
    sqlite3_bind_int(q, 4, nch);
    sqlite3_bind_int(q, 5, (int)enc);
    sqlite3_bind_blob(q, 6, st->buf, (int)len, SQLITE_STATIC);
    return store_done(st, q, "store samples", e);
}

/* ---- model parameters as JSON ------------------------------------------ */

void store_params_json(const mount_params *p, char *buf, size_t cap)
{
    json_w w;
    json_init_buf(&w, JSON_COMPACT, buf, cap);
    json_open_object(&w);
    for (int i = 0; i < PARAM_COUNT; i++)
        json_member_num(&w, params_table[i].name, params_get(p, i));
    json_close_object(&w);
}

/* {"K_r":180,...} as written by insert_session / store_add_model. */
int store_params_from_json(const char *js, mount_params *p)
{
    *p = params_nominal();
    if (!js || *js != '{')
        return -1;
    const char *c = js + 1;
    while (*c == '"') {
        const char *name = c + 1, *q = strchr(name, '"');
        if (!q || q[1] != ':')
            return -1;
        char key[32], num[64];
        snprintf(key, sizeof key, "%.*s", (int)(q - name), name);
        c = q + 2;
        size_t len = strcspn(c, ",}");
        snprintf(num, sizeof num, "%.*s", (int)len, c);
        double v;
        int i = params_find(key);
        if (i >= 0 && params_parse_double(num, &v) == 0)
            params_set(p, i, v);
        c += len;
        if (*c == ',')
            c++;
    }
    return *c == '}' ? 0 : -1;
}

/* ---- sessions, runs, steps ----------------------------------------------- */

/* ended: 1 for an import (complete when committed), 0 for a live session. */
static ml_status insert_session(store *st, const store_session_spec *sp, int ended, int64_t *sid, ml_err *e)
{
    char channels[DS_MAX_EXTRA * DS_NAME_LEN + DS_MAX_EXTRA] = "";
    for (int k = 0; k < sp->nextra && k < DS_MAX_EXTRA; k++) {
        if (k)
            strcat(channels, ",");
        strncat(channels, sp->extra_name[k] ? sp->extra_name[k] : "", DS_NAME_LEN - 1);
    }
    char params[PARAM_COUNT * 48 + 4];
    if (sp->params)
        store_params_json(sp->params, params, sizeof params);
    char effects[2048] = "";
    if (sp->effects)
        effects_format(sp->effects, effects, sizeof effects);
    sqlite3_stmt *q;
    if (store_prep(st,
                   "INSERT INTO sessions(started, operator, note, rig_id, model_id, sample_rate_hz,"
                   " channels, params, effects, ended)"
                   " VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, CASE WHEN ?10 THEN ?1 END)",
                   &q, e) != ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, (int64_t)store_now());
    store_bind_text(q, 2, sp->operator_ ? sp->operator_ : "");
    store_bind_text(q, 3, sp->note ? sp->note : "");
    if (sp->rig_id)
        sqlite3_bind_int64(q, 4, sp->rig_id);
    if (sp->model_id)
        sqlite3_bind_int64(q, 5, sp->model_id);
    sqlite3_bind_double(q, 6, sp->sample_rate_hz);
    store_bind_text(q, 7, channels);
    store_bind_text(q, 8, sp->params ? params : NULL);
    store_bind_text(q, 9, sp->effects ? effects : NULL);
    sqlite3_bind_int(q, 10, ended);
    ml_status s = store_done(st, q, "begin session", e);
    sqlite3_finalize(q);
    if (s == ML_OK)
        *sid = sqlite3_last_insert_rowid(st->db);
    return s;
}

ml_status store_begin_session(store *st, const store_session_spec *spec, int64_t *session_id, ml_err *e)
{
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s == ML_OK)
        s = insert_session(st, spec, 0, session_id, e);
    return store_end_auto(st, began, s, e);
}

ml_status store_end_session(store *st, int64_t session, ml_err *e)
{
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st, "UPDATE sessions SET ended = ?2 WHERE id = ?1", &q, e);
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, session);
        sqlite3_bind_int64(q, 2, (int64_t)store_now());
        s = store_done(st, q, "end session", e);
        if (s == ML_OK && sqlite3_changes(st->db) == 0)
            s = ml_err_set(e, ML_ENOTFOUND, "no session %lld", (long long)session);
        sqlite3_finalize(q);
    }
    return store_end_auto(st, began, s, e);
}

/* where: when the run began (Unix s, 0: NULL, the session's), its rig (0:
 * NULL, the session's), and whether it was appended later. */
typedef struct run_origin {
    int64_t started, rig_id;
    int appended;
} run_origin;

static ml_status insert_run(store *st, int64_t session, int run_no, mount_test test, const char *plan,
                            const run_origin *where, int64_t *run_id, ml_err *e)
{
    const char *name = mount_test_name(test);
    if (!name || (int)test < 0 || (int)test >= TEST_COUNT)
        return ml_err_set(e, ML_EINVAL, "begin run %d: unknown test %d", run_no, (int)test);
    sqlite3_stmt *q = store_cached(st, Q_RUN,
                                   "INSERT INTO runs(session_id, run_no, test, plan, started, rig_id, appended)"
                                   " VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                                   e);
    if (!q)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, session);
    sqlite3_bind_int(q, 2, run_no);
    store_bind_text(q, 3, name);
    store_bind_text(q, 4, plan ? plan : "");
    if (where->started > 0)
        sqlite3_bind_int64(q, 5, where->started);
    if (where->rig_id > 0)
        sqlite3_bind_int64(q, 6, where->rig_id);
    sqlite3_bind_int(q, 7, where->appended != 0);
    ml_status s = store_done(st, q, "begin run", e);
    if (s == ML_OK)
        *run_id = sqlite3_last_insert_rowid(st->db);
    return s;
}

ml_status store_begin_run(store *st, int64_t session, int run_no, mount_test test, const char *plan,
                          int64_t *run_id, ml_err *e)
{
    int began;
    run_origin now = {.started = (int64_t)store_now()};
    ml_status s = store_begin_auto(st, &began, e);
    if (s == ML_OK)
        s = insert_run(st, session, run_no, test, plan, &now, run_id, e);
    return store_end_auto(st, began, s, e);
}

ml_status store_append_run(store *st, int64_t session, int run_no, mount_test test, const char *plan,
                           int64_t rig_id, int64_t *run_id, ml_err *e)
{
    int began;
    run_origin now = {.started = (int64_t)store_now(), .rig_id = rig_id, .appended = 1};
    ml_status s = store_begin_auto(st, &began, e);
    if (s == ML_OK)
        s = insert_run(st, session, run_no, test, plan, &now, run_id, e);
    return store_end_auto(st, began, s, e);
}

ml_status store_reopen_session(store *st, int64_t session, ml_err *e)
{
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    sqlite3_stmt *q;
    s = store_prep(st, "UPDATE sessions SET ended = NULL WHERE id = ?1", &q, e);
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, session);
        s = store_done(st, q, "reopen session", e);
        if (s == ML_OK && sqlite3_changes(st->db) == 0)
            s = ml_err_set(e, ML_ENOTFOUND, "no session %lld", (long long)session);
        sqlite3_finalize(q);
    }
    return store_end_auto(st, began, s, e);
}

ml_status store_get_append_target(store *st, int64_t session, store_append_target *out, ml_err *e)
{
    memset(out, 0, sizeof *out);
    sqlite3_stmt *q;
    if (store_prep(
            st,
            "SELECT coalesce(s.ended, 0), (SELECT coalesce(max(run_no), 0) FROM runs WHERE session_id = s.id),"
            " coalesce(s.rig_id, 0), r.name, r.descriptor, s.sample_rate_hz, s.channels"
            " FROM sessions s LEFT JOIN rigs r ON r.id = s.rig_id WHERE s.id = ?1",
            &q, e) != ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, session);
    int rc = sqlite3_step(q);
    ml_status s = ML_OK;
    if (rc == SQLITE_ROW) {
        out->session = session;
        out->ended = sqlite3_column_int64(q, 0);
        out->last_run = sqlite3_column_int(q, 1);
        out->rig_id = sqlite3_column_int64(q, 2);
        store_copy_col(out->rig_name, sizeof out->rig_name, q, 3);
        const char *js = (const char *)sqlite3_column_text(q, 4);
        if (js && !(out->rig_descriptor = strdup(js)))
            s = ml_err_set(e, ML_ENOMEM, "session %lld: out of memory", (long long)session);
        out->sample_rate_hz = sqlite3_column_double(q, 5);
        const char *ch = (const char *)sqlite3_column_text(q, 6);
        while (ch && *ch && out->nextra < DS_MAX_EXTRA) {
            size_t len = strcspn(ch, ",");
            snprintf(out->extra_name[out->nextra++], DS_NAME_LEN, "%.*s", (int)len, ch);
            ch += len + (ch[len] == ',');
        }
    } else {
        s = rc == SQLITE_DONE ? ml_err_set(e, ML_ENOTFOUND, "no session %lld", (long long)session)
                              : store_fail_db(st, e, "session to append to");
    }
    sqlite3_finalize(q);
    return s;
}

static ml_status insert_step(store *st, int64_t run, const ds_step *sp, double t0, double t1, int64_t *step_id,
                             ml_err *e)
{
    sqlite3_stmt *q = store_cached(st, Q_STEP,
                                   "INSERT INTO steps(run_id, step_no, freq_hz, bias_a, osc_a,"
                                   " disp_amp_mm, t0, t1, force_amp_n) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                                   e);
    if (!q)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, run);
    sqlite3_bind_int(q, 2, sp->step_no);
    sqlite3_bind_double(q, 3, sp->freq_hz);
    sqlite3_bind_double(q, 4, sp->bias_a);
    sqlite3_bind_double(q, 5, sp->osc_a);
    sqlite3_bind_double(q, 6, sp->disp_amp_mm);
    if (isfinite(t0))
        sqlite3_bind_double(q, 7, t0);
    if (isfinite(t1))
        sqlite3_bind_double(q, 8, t1);
    sqlite3_bind_double(q, 9, sp->force_amp_n);
    ml_status s = store_done(st, q, "begin step", e);
    if (s == ML_OK)
        *step_id = sqlite3_last_insert_rowid(st->db);
    return s;
}

ml_status store_begin_step(store *st, int64_t run, int step_no, double freq_hz, double bias_a, double osc_a,
                           double disp_amp_mm, double force_amp_n, int64_t *step_id, ml_err *e)
{
    ds_step sp = {.step_no = step_no,
                  .freq_hz = freq_hz,
                  .bias_a = bias_a,
                  .osc_a = osc_a,
                  .disp_amp_mm = disp_amp_mm,
                  .force_amp_n = force_amp_n};
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s == ML_OK)
        s = insert_step(st, run, &sp, NAN, NAN, step_id, e);
    return store_end_auto(st, began, s, e);
}

/* The step's next chunk number and its channel count (from its session). */
static ml_status step_tail(store *st, int64_t step, int64_t *seq, int *nch, ml_err *e)
{
    sqlite3_stmt *q = store_cached(st, Q_CHUNK_SEQ,
                                   "SELECT (SELECT coalesce(max(seq) + 1, 0) FROM samples WHERE step_id = ?1),"
                                   " s.channels FROM steps JOIN runs r ON steps.run_id = r.id"
                                   " JOIN sessions s ON r.session_id = s.id WHERE steps.id = ?1",
                                   e);
    if (!q)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, step);
    int rc = sqlite3_step(q);
    if (rc != SQLITE_ROW) {
        ml_status s = rc == SQLITE_DONE ? ml_err_set(e, ML_ENOTFOUND, "no step %lld", (long long)step)
                                        : store_fail_db(st, e, "find step");
        sqlite3_reset(q);
        return s;
    }
    *seq = sqlite3_column_int64(q, 0);
    const char *ch = (const char *)sqlite3_column_text(q, 1);
    *nch = 4;
    if (ch && *ch) {
        (*nch)++;
        for (; *ch; ch++)
            *nch += *ch == ',';
    }
    sqlite3_reset(q);
    return ML_OK;
}

ml_status store_append_samples(store *st, int64_t step, const double *t, const double *current_a,
                               const double *disp_mm, const double *force_n, const double *const *extra, size_t n,
                               ml_err *e)
{
    int64_t seq = 0;
    int nch = 4, began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s == ML_OK)
        s = step_tail(st, step, &seq, &nch, e);
    if (s == ML_OK && nch > 4 && !extra)
        s = ml_err_set(e, ML_EINVAL, "append samples: the session records %d extra channels", nch - 4);
    for (size_t off = 0; s == ML_OK && off < n; off += STORE_CHUNK, seq++) {
        size_t m = n - off < STORE_CHUNK ? n - off : STORE_CHUNK;
        const double *ch[4 + DS_MAX_EXTRA] = {t + off, current_a + off, disp_mm + off, force_n + off};
        for (int k = 4; k < nch && k < 4 + DS_MAX_EXTRA; k++)
            ch[k] = extra[k - 4] + off;
        s = insert_chunk(st, step, seq, ch, nch, m, e);
    }
    return store_end_auto(st, began, s, e);
}

ml_status store_write_chunk(store *st, int64_t step, int64_t seq, const double *const *ch, int nch, size_t n,
                            ml_err *e)
{
    if (nch < 4 || nch > 4 + DS_MAX_EXTRA || n == 0)
        return ml_err_set(e, ML_EINVAL, "write chunk: %d channels of %zu samples", nch, n);
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s == ML_OK)
        s = insert_chunk(st, step, seq, ch, nch, n, e);
    if (s == ML_EDB && sqlite3_extended_errcode(st->db) == SQLITE_CONSTRAINT_FOREIGNKEY)
        s = ml_err_set(e, ML_ENOTFOUND, "write chunk: no step %lld", (long long)step);
    return store_end_auto(st, began, s, e);
}

ml_status store_end_step(store *st, int64_t step, const store_result *r, ml_err *e)
{
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    if (s != ML_OK)
        return s;
    /* The window's ends are the first value of the first chunk and the last
     * of the last: decode just those two numbers. */
    sqlite3_stmt *q;
    s = store_prep(st,
                   "SELECT n, enc, data FROM samples WHERE step_id = ?1 AND seq IN"
                   " ((SELECT min(seq) FROM samples WHERE step_id = ?1),"
                   "  (SELECT max(seq) FROM samples WHERE step_id = ?1)) ORDER BY seq",
                   &q, e);
    double t0 = NAN, t1 = NAN;
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, step);
        while (sqlite3_step(q) == SQLITE_ROW) {
            size_t n = (size_t)sqlite3_column_int64(q, 0);
            int w = (sqlite3_column_int(q, 1) & 1) ? 4 : 8;
            const unsigned char *p = sqlite3_column_blob(q, 2);
            if (!p || n == 0 || (size_t)sqlite3_column_bytes(q, 2) < n * w)
                continue;
            for (int end = 0; end < 2; end++) {
                uint64_t u = store_get_le(p + (end ? (n - 1) * w : 0), w);
                double v;
                if (w == 4) {
                    uint32_t u32 = (uint32_t)u;
                    float f;
                    memcpy(&f, &u32, 4);
                    v = f;
                } else {
                    memcpy(&v, &u, 8);
                }
                if (!end && isnan(t0))
                    t0 = v;
                if (end)
                    t1 = v;
            }
        }
        sqlite3_finalize(q);
        s = store_prep(st, "UPDATE steps SET t0 = ?2, t1 = ?3 WHERE id = ?1", &q, e);
    }
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, step);
        if (!isnan(t0)) {
            sqlite3_bind_double(q, 2, t0);
            sqlite3_bind_double(q, 3, t1);
        }
        s = store_done(st, q, "end step", e);
        if (s == ML_OK && sqlite3_changes(st->db) == 0)
            s = ml_err_set(e, ML_ENOTFOUND, "no step %lld", (long long)step);
        sqlite3_finalize(q);
    }
    if (s == ML_OK && r)
        s = store_put_result(st, step, r, e);
    return store_end_auto(st, began, s, e);
}

ml_status store_delete_step(store *st, int64_t step, ml_err *e)
{
    /* Explicit rather than by ON DELETE CASCADE, so it holds on a
     * connection with foreign keys off too. */
    static const char *const sql[] = {
        "DELETE FROM samples WHERE step_id = ?1",
        "DELETE FROM results WHERE step_id = ?1",
        "DELETE FROM steps WHERE id = ?1",
    };
    int began;
    ml_status s = store_begin_auto(st, &began, e);
    for (size_t k = 0; s == ML_OK && k < sizeof sql / sizeof *sql; k++) {
        sqlite3_stmt *q;
        s = store_prep(st, sql[k], &q, e);
        if (s != ML_OK)
            break;
        sqlite3_bind_int64(q, 1, step);
        s = store_done(st, q, "delete step", e);
        if (s == ML_OK && k == 2 && sqlite3_changes(st->db) == 0)
            s = ml_err_set(e, ML_ENOTFOUND, "delete step: no step %lld", (long long)step);
        sqlite3_finalize(q);
    }
    return store_end_auto(st, began, s, e);
}

ml_status store_find_step(store *st, int64_t session, int run_no, int step_no, int64_t *step_id, ml_err *e)
{
    sqlite3_stmt *q;
    if (store_prep(st,
                   "SELECT steps.id FROM steps JOIN runs ON steps.run_id = runs.id"
                   " WHERE runs.session_id = ?1 AND runs.run_no = ?2 AND steps.step_no = ?3",
                   &q, e) != ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, session);
    sqlite3_bind_int(q, 2, run_no);
    sqlite3_bind_int(q, 3, step_no);
    int rc = sqlite3_step(q);
    ml_status s = ML_OK;
    if (rc == SQLITE_ROW)
        *step_id = sqlite3_column_int64(q, 0);
    else if (rc == SQLITE_DONE)
        s = ml_err_set(e, ML_ENOTFOUND, "session %lld has no run %d step %d", (long long)session, run_no, step_no);
    else
        s = store_fail_db(st, e, "find step");
    sqlite3_finalize(q);
    return s;
}

/* ---- import / load ----------------------------------------------------- */

static ml_status import_meta(store *st, int64_t sid, const dataset *d, ml_err *e)
{
    sqlite3_stmt *q;
    if (store_prep(st,
                   "UPDATE sessions SET meta = json_insert(meta, '$[#]', json_array(?2, ?3))"
                   " WHERE id = ?1",
                   &q, e) != ML_OK)
        return ML_EDB;
    ml_status s = ML_OK;
    for (int k = 0; s == ML_OK && k < d->nmeta; k++) {
        sqlite3_bind_int64(q, 1, sid);
        store_bind_text(q, 2, d->meta_key[k]);
        store_bind_text(q, 3, d->meta_val[k] ? d->meta_val[k] : "");
        s = store_done(st, q, "store metadata", e);
    }
    sqlite3_finalize(q);
    return s;
}

ml_status store_import_dataset(store *st, const dataset *d, const char *operator_, const char *note,
                               int64_t *session_id, ml_err *e)
{
    if (!d || d->nextra < 0 || d->nextra > DS_MAX_EXTRA)
        return ml_err_set(e, ML_EINVAL, "import: bad dataset");
    store_session_spec sp = {
        .operator_ = operator_, .note = note, .sample_rate_hz = d->sample_rate_hz, .nextra = d->nextra};
    for (int k = 0; k < d->nextra; k++)
        sp.extra_name[k] = d->extra_name[k];
    int began;
    int64_t sid = 0;
    ml_status s = store_begin_auto(st, &began, e);
    if (s == ML_OK)
        s = insert_session(st, &sp, 1, &sid, e);
    if (s == ML_OK)
        s = import_meta(st, sid, d, e);
    int nch = 4 + d->nextra;
    for (size_t i = 0; s == ML_OK && i < d->nruns; i++) {
        const ds_run *r = &d->runs[i];
        int64_t rid;
        run_origin where = {.started = r->started, .appended = r->appended};
        s = insert_run(st, sid, r->run_no, r->test, NULL, &where, &rid, e);
        for (size_t j = 0; s == ML_OK && j < r->nsteps; j++) {
            const ds_step *sp2 = &r->steps[j];
            int64_t step;
            s = insert_step(st, rid, sp2, sp2->n ? sp2->t[0] : NAN, sp2->n ? sp2->t[sp2->n - 1] : NAN, &step, e);
            int64_t seq = 0;
            for (size_t off = 0; s == ML_OK && off < sp2->n; off += STORE_CHUNK, seq++) {
                size_t m = sp2->n - off < STORE_CHUNK ? sp2->n - off : STORE_CHUNK;
                const double *ch[4 + DS_MAX_EXTRA] = {sp2->t + off, sp2->current_a + off, sp2->disp_mm + off,
                                                      sp2->force_n + off};
                for (int k = 0; k < d->nextra; k++)
                    ch[4 + k] = sp2->extra[k] + off;
                s = insert_chunk(st, step, seq, ch, nch, m, e);
            }
        }
        if (s != ML_OK && !strstr(e ? e->msg : "", "run "))
            ml_err_prefix(e, "run %d: ", r->run_no);
    }
    s = store_end_auto(st, began, s, e);
    if (s == ML_OK)
        *session_id = sid;
    else
        ml_err_prefix(e, "import: ");
    return s;
}

/* Session row: meta, channels, sample rate, operator, note. */
static ml_status load_header(store *st, int64_t session, dataset *d, ml_err *e)
{
    sqlite3_stmt *q;
    if (store_prep(st, "SELECT sample_rate_hz, channels, operator, note FROM sessions WHERE id = ?1", &q, e) !=
        ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, session);
    int rc = sqlite3_step(q);
    if (rc != SQLITE_ROW) {
        sqlite3_finalize(q);
        return rc == SQLITE_DONE ? ml_err_set(e, ML_ENOTFOUND, "no session %lld", (long long)session)
                                 : store_fail_db(st, e, "load session");
    }
    d->sample_rate_hz = sqlite3_column_double(q, 0);
    const char *ch = (const char *)sqlite3_column_text(q, 1);
    while (ch && *ch && d->nextra < DS_MAX_EXTRA) {
        size_t len = strcspn(ch, ",");
        snprintf(d->extra_name[d->nextra++], DS_NAME_LEN, "%.*s", (int)len, ch);
        ch += len + (ch[len] == ',');
    }
    char op[256], note[4096];
    store_copy_col(op, sizeof op, q, 2);
    store_copy_col(note, sizeof note, q, 3);
    sqlite3_finalize(q);
    if (store_prep(st,
                   "SELECT json_extract(value, '$[0]'), json_extract(value, '$[1]')"
                   " FROM sessions, json_each(sessions.meta) WHERE sessions.id = ?1 ORDER BY key",
                   &q, e) != ML_OK)
        return ML_EDB;
    sqlite3_bind_int64(q, 1, session);
    ml_status s = ML_OK;
    while (s == ML_OK && (rc = sqlite3_step(q)) == SQLITE_ROW) {
        const char *k = (const char *)sqlite3_column_text(q, 0);
        const char *v = (const char *)sqlite3_column_text(q, 1);
        if (k && ds_set_meta(d, k, v ? v : "") != ML_OK)
            s = ml_err_set(e, ML_ENOMEM, "load metadata '%s'", k);
    }
    if (s == ML_OK && rc != SQLITE_DONE)
        s = store_fail_db(st, e, "load metadata");
    sqlite3_finalize(q);
    if (s == ML_OK && *op && !ds_get_meta(d, "operator"))
        s = ds_set_meta(d, "operator", op);
    if (s == ML_OK && *note && !ds_get_meta(d, "notes")) {
        for (char *c = note; *c; c++) /* a metadata value is one line */
            if (*c == '\n' || *c == '\r')
                *c = ' ';
        s = ds_set_meta(d, "notes", note);
    }
    return s;
}

ml_status store_load_session(store *st, int64_t session, dataset **out, ml_err *e)
{
    *out = NULL;
    dataset *d;
    if (ds_new(&d, e) != ML_OK)
        return ml_err_prefix(e, "load session: ");
    int snap = !st->in_tx; /* read in one snapshot */
    ml_status s = snap ? store_exec(st, "BEGIN", e) : ML_OK;
    if (s == ML_OK)
        s = load_header(st, session, d, e);
    sqlite3_stmt *q = NULL;
    if (s == ML_OK)
        s = store_prep(st,
                       "SELECT r.run_no, r.test, p.step_no, p.freq_hz, p.bias_a, p.osc_a, p.disp_amp_mm,"
                       " c.n, c.nch, c.enc, c.data, p.id, r.id, p.force_amp_n,"
                       " coalesce(r.started, 0), r.appended"
                       " FROM runs r JOIN steps p ON p.run_id = r.id"
                       " LEFT JOIN samples c ON c.step_id = p.id"
                       " WHERE r.session_id = ?1 ORDER BY r.run_no, r.id, p.step_no, p.id, c.seq",
                       &q, e);
    int64_t last_run = -1, last_step = -1;
    ds_run *run = NULL;
    ds_step *step = NULL;
    int rc = SQLITE_DONE;
    if (s == ML_OK) {
        sqlite3_bind_int64(q, 1, session);
        while (s == ML_OK && (rc = sqlite3_step(q)) == SQLITE_ROW) {
            if (sqlite3_column_int64(q, 12) != last_run) {
                last_run = sqlite3_column_int64(q, 12);
                int t = mount_test_parse((const char *)sqlite3_column_text(q, 1), 0);
                if (t < 0)
                    s = ml_err_set(e, ML_EDB, "session %lld: unknown test '%s'", (long long)session,
                                   sqlite3_column_text(q, 1));
                else if (!(run = ds_add_run(d, sqlite3_column_int(q, 0), (mount_test)t)))
                    s = ml_err_set(e, ML_ENOMEM, "load session: out of memory");
                else {
                    run->started = sqlite3_column_int64(q, 14);
                    run->appended = sqlite3_column_int(q, 15);
                }
            }
            if (s == ML_OK && sqlite3_column_int64(q, 11) != last_step) {
                last_step = sqlite3_column_int64(q, 11);
                step = ds_add_step(run, sqlite3_column_int(q, 2), sqlite3_column_double(q, 3),
                                   sqlite3_column_double(q, 4), sqlite3_column_double(q, 5),
                                   sqlite3_column_double(q, 6));
                if (!step)
                    s = ml_err_set(e, ML_ENOMEM, "load session: out of memory");
                else
                    step->force_amp_n = sqlite3_column_double(q, 13);
            }
            if (s == ML_OK && sqlite3_column_type(q, 10) != SQLITE_NULL)
                s = chunk_decode(d, step, sqlite3_column_blob(q, 10), (size_t)sqlite3_column_bytes(q, 10),
                                 (size_t)sqlite3_column_int64(q, 7), sqlite3_column_int(q, 8),
                                 (unsigned)sqlite3_column_int(q, 9), e);
        }
        if (s == ML_OK && rc != SQLITE_DONE)
            s = store_fail_db(st, e, "load samples");
    }
    sqlite3_finalize(q);
    if (snap)
        sqlite3_exec(st->db, "COMMIT", NULL, NULL, NULL);
    if (s != ML_OK) {
        ds_free(d);
        return s;
    }
    *out = d;
    return ML_OK;
}
