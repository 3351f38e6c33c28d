/*
 * schema.c - the store's SQL, version by version (see schema.h, docs/store.md).
 *
 * Never edit a published step: add a new one and bump SCHEMA_VERSION.
 *
 * Sample chunks (samples.data): nch channels of n values each, channel-major
 * (t, current, displacement, force, extras...), little-endian; bit c of enc
 * set means channel c is float32, else float64.  Version 1 files hold only
 * float64 four-channel chunks, which the version 2 defaults (nch 4, enc 0)
 * describe exactly.
 */
#include "db/schema.h"

#include <stddef.h>
#include <stdio.h>

/* Version 1: sessions of runs of steps of raw samples, nothing else. */
static const char step1[] = "CREATE TABLE sessions("
                            " id INTEGER PRIMARY KEY,"
                            " started INTEGER NOT NULL," /* Unix s */
                            " operator TEXT NOT NULL DEFAULT '',"
                            " note TEXT NOT NULL DEFAULT '');"
                            "CREATE TABLE runs("
                            " id INTEGER PRIMARY KEY,"
                            " session_id INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,"
                            " run_no INTEGER NOT NULL,"
                            " test TEXT NOT NULL,"
                            " UNIQUE(session_id, run_no));"
                            "CREATE TABLE steps("
                            " id INTEGER PRIMARY KEY,"
                            " run_id INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,"
                            " step_no INTEGER NOT NULL,"
                            " freq_hz REAL NOT NULL, bias_a REAL NOT NULL, osc_a REAL NOT NULL,"
                            " disp_amp_mm REAL NOT NULL,"
                            " UNIQUE(run_id, step_no));"
                            "CREATE TABLE samples("
                            " id INTEGER PRIMARY KEY,"
                            " step_id INTEGER NOT NULL REFERENCES steps(id) ON DELETE CASCADE,"
                            " seq INTEGER NOT NULL,"
                            " n INTEGER NOT NULL,"
                            " data BLOB NOT NULL,"
                            " UNIQUE(step_id, seq));";

/* Version 2: rigs, the model in force, recorded windows, sample encodings,
 * results, model versions, reports and events. */
static const char step2[] =
    "CREATE TABLE rigs("
    " id INTEGER PRIMARY KEY,"
    " name TEXT NOT NULL,"
    " descriptor TEXT NOT NULL UNIQUE CHECK(json_valid(descriptor)),"
    " first_seen INTEGER NOT NULL);"
    "CREATE TABLE models("
    " id INTEGER PRIMARY KEY,"
    " parent_id INTEGER REFERENCES models(id),"
    " created INTEGER NOT NULL,"
    " origin TEXT NOT NULL,"
    " session_id INTEGER REFERENCES sessions(id) ON DELETE SET NULL,"
    " params TEXT NOT NULL CHECK(json_valid(params))," /* {"K_r": 180, ...} */
    " effects TEXT NOT NULL DEFAULT '',"               /* effects_format */
    " adopted INTEGER NOT NULL DEFAULT 0 CHECK(adopted IN (0, 1)));"
    "CREATE UNIQUE INDEX models_adopted ON models(adopted) WHERE adopted = 1;"
    "ALTER TABLE sessions ADD COLUMN ended INTEGER;"
    "ALTER TABLE sessions ADD COLUMN rig_id INTEGER REFERENCES rigs(id);"
    "ALTER TABLE sessions ADD COLUMN model_id INTEGER REFERENCES models(id);"
    "ALTER TABLE sessions ADD COLUMN sample_rate_hz REAL NOT NULL DEFAULT 0;"
    "ALTER TABLE sessions ADD COLUMN channels TEXT NOT NULL DEFAULT '';" /* extras, "a,b" */
    "ALTER TABLE sessions ADD COLUMN meta TEXT NOT NULL DEFAULT '[]';"   /* [[k,v],...] */
    "ALTER TABLE sessions ADD COLUMN params TEXT;"
    "ALTER TABLE sessions ADD COLUMN effects TEXT;"
    "ALTER TABLE runs ADD COLUMN plan TEXT NOT NULL DEFAULT '';"
    "ALTER TABLE steps ADD COLUMN t0 REAL;"
    "ALTER TABLE steps ADD COLUMN t1 REAL;"
    "ALTER TABLE samples ADD COLUMN nch INTEGER NOT NULL DEFAULT 4;"
    "ALTER TABLE samples ADD COLUMN enc INTEGER NOT NULL DEFAULT 0;"
    "CREATE TABLE results("
    " step_id INTEGER PRIMARY KEY REFERENCES steps(id) ON DELETE CASCADE,"
    " tf_re REAL NOT NULL, tf_im REAL NOT NULL, tf_se REAL NOT NULL,"
    " derived REAL NOT NULL,"
    " nharm INTEGER NOT NULL,"
    " fits BLOB NOT NULL," /* 3 x 20 float64, docs/store.md */
    " computed INTEGER NOT NULL);"
    "CREATE TABLE reports("
    " id INTEGER PRIMARY KEY,"
    " session_id INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,"
    " kind TEXT NOT NULL,"
    " created INTEGER NOT NULL,"
    " body TEXT NOT NULL CHECK(json_valid(body)));"
    "CREATE INDEX reports_session ON reports(session_id, kind);"
    "CREATE TABLE events("
    " id INTEGER PRIMARY KEY,"
    " session_id INTEGER REFERENCES sessions(id) ON DELETE CASCADE,"
    " at REAL NOT NULL," /* Unix s */
    " t_s REAL,"
    " kind TEXT NOT NULL CHECK(kind IN ('note', 'limit', 'fault', 'link', 'info')),"
    " text TEXT NOT NULL);"
    "CREATE INDEX events_session ON events(session_id, at);"
    "CREATE INDEX runs_session ON runs(session_id);"
    "CREATE INDEX steps_run ON steps(run_id);";

/* Version 3 (issue 21): the texts of the written effects (core/ueff.h) a
 * model version uses, so that whoever loads the version compiles them
 * back; models.effects names them like the catalogue's.  One row per
 * effect switched on in the version; name is the file's `effect NAME`,
 * file the path it was read from (for people: reviews and reports say
 * which written effect was in force). */
static const char step3[] = "CREATE TABLE model_effects("
                            " model_id INTEGER NOT NULL REFERENCES models(id) ON DELETE CASCADE,"
                            " name TEXT NOT NULL,"
                            " file TEXT NOT NULL,"
                            " text TEXT NOT NULL,"
                            " PRIMARY KEY(model_id, name));";

/* Version 4: the step's THD beside its transfer function (issue 22: reviewed
 * sessions showed none).  NULL in rows written before: not known. */
static const char step4[] = "ALTER TABLE results ADD COLUMN thd REAL;";

/* Version 5 (extension, the transmissibility test, issue 24): the engine-force
 * amplitude set-point of a step, N; 0 for every other test and every step
 * recorded before. */
static const char step5[] = "ALTER TABLE steps ADD COLUMN force_amp_n REAL NOT NULL DEFAULT 0;"
                            /* and, with a current law in the loop, the law measured and the
                               reduction zeta_Tr measured and predicted (NULL otherwise) */
                            "ALTER TABLE results ADD COLUMN law_re REAL;"
                            "ALTER TABLE results ADD COLUMN law_im REAL;"
                            "ALTER TABLE results ADD COLUMN zeta_re REAL;"
                            "ALTER TABLE results ADD COLUMN zeta_im REAL;"
                            "ALTER TABLE results ADD COLUMN zeta_model_re REAL;"
                            "ALTER TABLE results ADD COLUMN zeta_model_im REAL;";

/* Version 6 (issue 23, `mountlab run --append`): a run's own start and rig.
 * A run appended to a session recorded before has its start time (Unix s)
 * and the rig it was taken on, and appended = 1; a live run records its
 * start.  NULL in the rows written before: the session's start, the
 * session's rig (and appended 0: recorded with its session). */
static const char step6[] = "ALTER TABLE runs ADD COLUMN started INTEGER;"
                            "ALTER TABLE runs ADD COLUMN rig_id INTEGER REFERENCES rigs(id);"
                            "ALTER TABLE runs ADD COLUMN appended INTEGER NOT NULL DEFAULT 0"
                            " CHECK(appended IN (0, 1));";

static const char *const steps[SCHEMA_VERSION] = {step1, step2, step3, step4, step5, step6};

const char *schema_step(int v) { return v >= 1 && v <= SCHEMA_VERSION ? steps[v - 1] : NULL; }

int schema_version(sqlite3 *db)
{
    sqlite3_stmt *q;
    int v = -1;
    if (sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &q, NULL) != SQLITE_OK)
        return -1;
    if (sqlite3_step(q) == SQLITE_ROW)
        v = sqlite3_column_int(q, 0);
    sqlite3_finalize(q);
    return v;
}

static ml_status exec(sqlite3 *db, const char *sql, const char *what, ml_err *e)
{
    char *msg = NULL;
    if (sqlite3_exec(db, sql, NULL, NULL, &msg) == SQLITE_OK)
        return ML_OK;
    ml_err_set(e, ML_EDB, "%s: %s", what, msg ? msg : sqlite3_errmsg(db));
    sqlite3_free(msg);
    return ML_EDB;
}

ml_status schema_migrate(sqlite3 *db, ml_err *e)
{
    /* The common case takes no write lock, so opening beside a recorder
     * does not wait for it. */
    if (schema_version(db) == SCHEMA_VERSION)
        return ML_OK;
    /* IMMEDIATE: two processes opening an old file at once upgrade it once. */
    if (exec(db, "BEGIN IMMEDIATE", "schema upgrade", e) != ML_OK)
        return ML_EDB;
    int v = schema_version(db);
    if (v < 0 || v > SCHEMA_VERSION) {
        sqlite3_exec(db, "ROLLBACK", NULL, NULL, NULL);
        if (v < 0)
            return ml_err_set(e, ML_EDB, "read schema version: %s", sqlite3_errmsg(db));
        return ml_err_set(e, ML_EDB, "store has schema version %d, newer than this mountlab's %d", v,
                          SCHEMA_VERSION);
    }
    for (int s = v + 1; s <= SCHEMA_VERSION; s++) {
        char what[64];
        snprintf(what, sizeof what, "schema upgrade to version %d", s);
        if (exec(db, steps[s - 1], what, e) != ML_OK) {
            sqlite3_exec(db, "ROLLBACK", NULL, NULL, NULL);
            return ML_EDB;
        }
    }
    if (v < SCHEMA_VERSION) {
        char sql[64];
        snprintf(sql, sizeof sql, "PRAGMA user_version = %d", SCHEMA_VERSION);
        if (exec(db, sql, "set schema version", e) != ML_OK) {
            sqlite3_exec(db, "ROLLBACK", NULL, NULL, NULL);
            return ML_EDB;
        }
    }
    if (exec(db, "COMMIT", "schema upgrade", e) != ML_OK) {
        sqlite3_exec(db, "ROLLBACK", NULL, NULL, NULL);
        return ML_EDB;
    }
    return ML_OK;
}
