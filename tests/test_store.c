/*
 * test_store.c - the SQLite session store (db/store.c, db/schema.c) on real
 * files in a temporary folder.
 *
 * Guards: an import is stored exactly (bit for bit, float32 and float64
 * chunks) and all or nothing; a version 1 file is upgraded in place and keeps
 * its data; a reader in another connection sees committed data while a
 * writer holds a transaction; a SIGKILLed writer leaves a consistent file
 * with every commit; models, results, events, reports and listings keep what
 * they are given.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <signal.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "db/schema.h"
#include "db/store.h"
#include "tests/helpers/test_tmpdir.h"

#define tmp_path test_tmpdir_path

static int setup(void **state)
{
    (void)state;
    return test_tmpdir_setup("test_store");
}

static int teardown(void **state)
{
    (void)state;
    return test_tmpdir_teardown();
}

/* A dataset of nruns runs x nsteps steps x n samples; values chosen so that
 * some channels fit float32 exactly (current) and others do not (force). */
static dataset *make_dataset(int nruns, int nsteps, size_t n, int nextra)
{
    dataset *d;
    assert_int_equal(ds_new(&d, NULL), ML_OK);
    d->sample_rate_hz = 1000;
    d->nextra = nextra;
    if (nextra)
        strcpy(d->extra_name[0], "accel_ms2");
    ds_set_meta(d, "rig", "bench \"A\", bay 2");
    ds_set_meta(d, "operator", "ada");
    double t = 0;
    for (int r = 1; r <= nruns; r++) {
        ds_run *run = ds_add_run(d, r, r % 2 ? TEST_STIFFNESS : TEST_ACTUATOR);
        for (int s = 1; s <= nsteps; s++) {
            ds_step *st = ds_add_step(run, s, 5.0 * s, 1.0, 0.1 * r, 0.05);
            for (size_t i = 0; i < n; i++, t += 1e-3) {
                double x = sin(t * 31.4) * 0.05, ex = 1.0 / 3.0 * i;
                ds_add_sample(d, st, t, 1.0 + 0.25 * (double)(i % 4), x, 180.0 * x + 1e-7, &ex);
            }
            t += 0.5; /* the settling time between steps is not recorded */
        }
    }
    return d;
}

static void assert_same_dataset(const dataset *a, const dataset *b)
{
    assert_int_equal(a->nruns, b->nruns);
    assert_int_equal(a->nextra, b->nextra);
    assert_true(a->sample_rate_hz == b->sample_rate_hz);
    for (int k = 0; k < a->nextra; k++)
        assert_string_equal(a->extra_name[k], b->extra_name[k]);
    for (size_t i = 0; i < a->nruns; i++) {
        const ds_run *ra = &a->runs[i], *rb = &b->runs[i];
        assert_int_equal(ra->run_no, rb->run_no);
        assert_int_equal(ra->test, rb->test);
        assert_int_equal(ra->nsteps, rb->nsteps);
        for (size_t j = 0; j < ra->nsteps; j++) {
            const ds_step *sa = &ra->steps[j], *sb = &rb->steps[j];
            assert_int_equal(sa->step_no, sb->step_no);
            assert_true(sa->freq_hz == sb->freq_hz && sa->bias_a == sb->bias_a);
            assert_true(sa->osc_a == sb->osc_a && sa->disp_amp_mm == sb->disp_amp_mm);
            assert_int_equal(sa->n, sb->n);
            size_t bytes = sa->n * sizeof(double);
            assert_memory_equal(sa->t, sb->t, bytes);
            assert_memory_equal(sa->current_a, sb->current_a, bytes);
            assert_memory_equal(sa->disp_mm, sb->disp_mm, bytes);
            assert_memory_equal(sa->force_n, sb->force_n, bytes);
            for (int k = 0; k < a->nextra; k++)
                assert_memory_equal(sa->extra[k], sb->extra[k], bytes);
        }
    }
}

static int64_t count(const char *path, const char *sql)
{
    sqlite3 *db;
    sqlite3_stmt *q;
    int64_t v = -1;
    assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &q, NULL), SQLITE_OK);
    if (sqlite3_step(q) == SQLITE_ROW)
        v = sqlite3_column_int64(q, 0);
    sqlite3_finalize(q);
    sqlite3_close(db);
    return v;
}

static void assert_integrity_ok(const char *path)
{
    sqlite3 *db;
    sqlite3_stmt *q;
    assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READWRITE, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &q, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_ROW);
    assert_string_equal((const char *)sqlite3_column_text(q, 0), "ok");
    sqlite3_finalize(q);
    assert_int_equal(sqlite3_prepare_v2(db, "PRAGMA foreign_key_check", -1, &q, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_DONE);
    sqlite3_finalize(q);
    sqlite3_close(db);
}

/* Scenario: a 3-run dataset with an extra channel and chunk-boundary step
 * sizes (999, 1000, 2500 samples) comes back bit for bit, with metadata. */
static void test_import_load_round_trip(void **state)
{
    (void)state;
    const char *path = tmp_path("rt.db");
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, path, 0, &e), ML_OK);
    assert_int_equal(store_schema_version(st), SCHEMA_VERSION);
    size_t sizes[] = {999, 1000, 2500};
    for (int k = 0; k < 3; k++) {
        dataset *d = make_dataset(3, 2, sizes[k], 1);
        int64_t sid = 0;
        assert_int_equal(store_import_dataset(st, d, "ada", "round trip", &sid, &e), ML_OK);
        assert_int_equal(sid, k + 1);
        dataset *back;
        assert_int_equal(store_load_session(st, sid, &back, &e), ML_OK);
        assert_same_dataset(d, back);
        assert_string_equal(ds_get_meta(back, "rig"), "bench \"A\", bay 2");
        assert_string_equal(ds_get_meta(back, "operator"), "ada");
        assert_string_equal(ds_get_meta(back, "notes"), "round trip");
        ds_free(back);
        ds_free(d);
    }
    dataset *none;
    assert_int_equal(store_load_session(st, 99, &none, &e), ML_ENOTFOUND);
    store_close(st);
    assert_int_equal(count(path, "SELECT sum(n) FROM samples"), 6 * (999 + 1000 + 2500));
    assert_int_equal(count(path, "SELECT count(*) FROM samples WHERE n > 1000"), 0);
    /* current is k/4 exactly: stored as float32; force is not a float */
    assert_int_equal(count(path, "SELECT count(*) FROM samples WHERE (enc & 2) = 0"), 0);
    assert_int_equal(count(path, "SELECT count(*) FROM samples WHERE (enc & 8) != 0"), 0);
    assert_integrity_ok(path);
}

/* Scenario: the second run of an import violates a constraint (a repeated
 * run number) after the first run's samples are written: nothing stays. */
static void test_import_all_or_nothing(void **state)
{
    (void)state;
    const char *path = tmp_path("aon.db");
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, path, 0, &e), ML_OK);
    dataset *d = make_dataset(2, 2, 1500, 0);
    d->runs[1].run_no = 1;
    int64_t sid = 0;
    assert_int_equal(store_import_dataset(st, d, NULL, NULL, &sid, &e), ML_EDB);
    assert_non_null(strstr(e.msg, "import"));
    store_close(st);
    assert_int_equal(count(path, "SELECT count(*) FROM sessions"), 0);
    assert_int_equal(count(path, "SELECT count(*) FROM samples"), 0);
    ds_free(d);
}

/* Scenario: a store written by schema version 1 (steps 1 only) with data in
 * it opens, is upgraded to the current version in place, and its samples
 * load; a read-only open of an old file is refused instead of upgrading. */
static void test_migrate_v1(void **state)
{
    (void)state;
    const char *path = tmp_path("v1.db");
    sqlite3 *db;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db, schema_step(1), NULL, NULL, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db,
                                  "PRAGMA user_version = 1;"
                                  "INSERT INTO sessions VALUES(1, 1700000000, 'bob', 'old');"
                                  "INSERT INTO runs VALUES(1, 1, 1, 'actuator');"
                                  "INSERT INTO steps VALUES(1, 1, 1, 10, 1, 0.2, 0);",
                                  NULL, NULL, NULL),
                     SQLITE_OK);
    double v[8] = {0.0, 0.001, 1.0, 1.1, 0, 0, 3.5, -3.5}; /* t, i, x, F; 2 samples */
    sqlite3_stmt *q;
    assert_int_equal(sqlite3_prepare_v2(db,
                                        "INSERT INTO samples(step_id, seq, n, data)"
                                        " VALUES(1, 0, 2, ?1)",
                                        -1, &q, NULL),
                     SQLITE_OK);
    sqlite3_bind_blob(q, 1, v, sizeof v, SQLITE_STATIC); /* v1 blobs: LE float64 (x86) */
    assert_int_equal(sqlite3_step(q), SQLITE_DONE);
    sqlite3_finalize(q);
    sqlite3_close(db);

    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, path, STORE_READONLY, &e), ML_EDB);
    assert_non_null(strstr(e.msg, "version 1"));
    assert_int_equal(store_open(&st, path, 0, &e), ML_OK);
    assert_int_equal(store_schema_version(st), SCHEMA_VERSION);
    dataset *d;
    assert_int_equal(store_load_session(st, 1, &d, &e), ML_OK);
    assert_int_equal(d->nruns, 1);
    assert_int_equal(d->runs[0].test, TEST_ACTUATOR);
    assert_int_equal(d->runs[0].steps[0].n, 2);
    assert_true(d->runs[0].steps[0].force_n[1] == -3.5);
    assert_true(d->runs[0].steps[0].t[1] == 0.001);
    assert_string_equal(ds_get_meta(d, "operator"), "bob");
    ds_free(d);
    store_session *ls;
    size_t n;
    assert_int_equal(store_list_sessions(st, NULL, &ls, &n, &e), ML_OK);
    assert_int_equal(n, 1);
    assert_string_equal(ls[0].started_iso, "2023-11-14T22:13:20Z");
    assert_string_equal(ls[0].tests, "actuator");
    assert_int_equal(ls[0].nsamples, 2);
    free(ls);
    int64_t mid;
    assert_int_equal(store_add_model(st, 0, &(mount_params){0}, NULL, "x", 1, &mid, &e), ML_OK);
    store_close(st);
    assert_int_equal(count(path, "PRAGMA user_version"), SCHEMA_VERSION);
    assert_integrity_ok(path);
    /* a file newer than this build is refused, not damaged */
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    sqlite3_exec(db, "PRAGMA user_version = 99", NULL, NULL, NULL);
    sqlite3_close(db);
    assert_int_equal(store_open(&st, path, 0, &e), ML_EDB);
    assert_non_null(strstr(e.msg, "newer"));
}

/* Scenario (issue 22): a version 2 file, whose results have no THD, opens,
 * is upgraded in place, keeps its result with THD unknown (NAN), and takes
 * a result with THD afterwards. */
static void test_migrate_v2_thd(void **state)
{
    (void)state;
    const char *path = tmp_path("v2_thd.db");
    sqlite3 *db;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db, schema_step(1), NULL, NULL, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db, schema_step(2), NULL, NULL, NULL), SQLITE_OK);
    assert_int_equal(
        sqlite3_exec(db,
                     "PRAGMA user_version = 2;"
                     "INSERT INTO sessions(id, started, operator, note) VALUES(1, 1700000000, 'bob', '');"
                     "INSERT INTO runs VALUES(1, 1, 1, 'stiffness', '');"
                     "INSERT INTO steps VALUES(1, 1, 1, 10, 1, 0, 0.1, 0, 1);"
                     "INSERT INTO steps VALUES(2, 1, 2, 20, 1, 0, 0.1, 1, 2);"
                     "INSERT INTO results VALUES(1, 180, -20, 0.3, 181.1, 3, zeroblob(480), 1700000001);",
                     NULL, NULL, NULL),
        SQLITE_OK);
    sqlite3_close(db);
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, path, 0, &e), ML_OK);
    assert_int_equal(store_schema_version(st), SCHEMA_VERSION);
    store_result r;
    assert_int_equal(store_get_result(st, 1, &r, &e), ML_OK);
    assert_true(creal(r.tf) == 180 && r.tf_se == 0.3);
    assert_true(isnan(r.thd));
    r.thd = 0.02;
    assert_int_equal(store_put_result(st, 2, &r, &e), ML_OK);
    store_detail *d;
    assert_int_equal(store_get_detail(st, 1, &d, &e), ML_OK);
    assert_true(isnan(d->runs[0].steps[0].result.thd));
    assert_true(d->runs[0].steps[1].result.thd == 0.02);
    store_detail_free(d);
    store_close(st);
    assert_int_equal(count(path, "PRAGMA user_version"), SCHEMA_VERSION);
    assert_integrity_ok(path);
}

/* Scenario (issue 23): a version 5 file, whose runs have no start time, rig
 * or appended mark, is upgraded to 6: its runs read as the session's (0,
 * not appended); a run appended afterwards has its own start and rig, the
 * session reads as the append's target (its last run, its rig), and a
 * dataset loaded or imported carries the appended mark and start. */
static void test_migrate_v5_appended_runs(void **state)
{
    (void)state;
    const char *path = tmp_path("v5_append.db");
    sqlite3 *db;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    for (int v = 1; v <= 5; v++)
        assert_int_equal(sqlite3_exec(db, schema_step(v), NULL, NULL, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db,
                                  "PRAGMA user_version = 5;"
                                  "INSERT INTO rigs VALUES(1, 'vrig', '{\"rate_hz\": 10000}', 1700000000);"
                                  "INSERT INTO sessions(id, started, ended, operator, note, rig_id)"
                                  " VALUES(1, 1700000000, 1700000100, 'bob', '', 1);"
                                  "INSERT INTO runs VALUES(1, 1, 1, 'stiffness', '');"
                                  "INSERT INTO runs VALUES(2, 1, 2, 'actuator', '');"
                                  "INSERT INTO steps(id, run_id, step_no, freq_hz, bias_a, osc_a, disp_amp_mm)"
                                  " VALUES(1, 1, 1, 10, 1, 0, 0.1);",
                                  NULL, NULL, NULL),
                     SQLITE_OK);
    sqlite3_close(db);
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, path, 0, &e), ML_OK);
    assert_int_equal(store_schema_version(st), 6);
    store_detail *d;
    assert_int_equal(store_get_detail(st, 1, &d, &e), ML_OK);
    assert_int_equal(d->nruns, 2);
    assert_int_equal(d->runs[0].started, 0); /* NULL: the session's */
    assert_string_equal(d->runs[0].started_iso, "");
    assert_int_equal(d->runs[0].rig_id, 0);
    assert_int_equal(d->runs[0].appended, 0);
    store_detail_free(d);

    store_append_target t;
    assert_int_equal(store_get_append_target(st, 1, &t, &e), ML_OK);
    assert_int_equal(t.last_run, 2);
    assert_int_equal(t.rig_id, 1);
    assert_int_equal(t.ended, 1700000100);
    assert_string_equal(t.rig_name, "vrig");
    assert_string_equal(t.rig_descriptor, "{\"rate_hz\": 10000}");
    free(t.rig_descriptor);
    assert_int_equal(store_get_append_target(st, 7, &t, &e), ML_ENOTFOUND);

    /* append run 3 on another rig: the session reopens until it is ended again */
    int64_t rig2, rid, sid;
    assert_int_equal(store_add_rig(st, "vrig", "{\"rate_hz\": 5000}", &rig2, &e), ML_OK);
    assert_int_equal(store_reopen_session(st, 1, &e), ML_OK);
    assert_int_equal(count(path, "SELECT count(*) FROM sessions WHERE ended IS NULL"), 1);
    assert_int_equal(store_append_run(st, 1, 3, TEST_STIFFNESS, "more", rig2, &rid, &e), ML_OK);
    assert_int_equal(store_append_run(st, 1, 3, TEST_STIFFNESS, "again", rig2, &rid, &e), ML_EDB); /* UNIQUE */
    int64_t step;
    assert_int_equal(store_begin_step(st, rid, 1, 20, 1, 0, 0.1, 0, &step, &e), ML_OK);
    double tt[2] = {0.5, 0.6}, v[2] = {0, 0}; /* the appended run's rig clock started afresh */
    const double *ex[2] = {v, v};
    assert_int_equal(store_append_samples(st, step, tt, v, v, v, ex, 2, &e), ML_OK);
    assert_int_equal(store_end_session(st, 1, &e), ML_OK);
    assert_int_equal(count(path, "SELECT ended >= 1700000100 FROM sessions WHERE id = 1"), 1);
    assert_int_equal(store_reopen_session(st, 9, &e), ML_ENOTFOUND);

    assert_int_equal(store_get_detail(st, 1, &d, &e), ML_OK);
    assert_int_equal(d->nruns, 3);
    assert_int_equal(d->s.nruns, 3);
    assert_int_equal(d->runs[2].run_no, 3);
    assert_int_equal(d->runs[2].appended, 1);
    assert_int_equal(d->runs[2].rig_id, rig2);
    assert_true(d->runs[2].started >= 1700000100);
    assert_int_equal(strlen(d->runs[2].started_iso), 20);
    int64_t started3 = d->runs[2].started;
    store_detail_free(d);

    /* the dataset carries it, and an import of it keeps it */
    dataset *ds;
    assert_int_equal(store_load_session(st, 1, &ds, &e), ML_OK);
    assert_int_equal(ds->nruns, 2); /* the steps' runs: run 2 has none */
    assert_int_equal(ds->runs[0].appended, 0);
    assert_int_equal(ds->runs[1].run_no, 3);
    assert_int_equal(ds->runs[1].appended, 1);
    assert_int_equal(ds->runs[1].started, started3);
    ds->nextra = 0;
    assert_int_equal(store_import_dataset(st, ds, NULL, NULL, &sid, &e), ML_OK);
    ds_free(ds);
    assert_int_equal(store_get_detail(st, sid, &d, &e), ML_OK);
    assert_int_equal(d->runs[1].appended, 1);
    assert_int_equal(d->runs[1].started, started3);
    assert_int_equal(d->runs[0].started, 0);
    store_detail_free(d);
    store_close(st);
    assert_integrity_ok(path);
}

/* Scenario: the console reviews read-only while a recorder holds an open
 * transaction: the reader sees what was committed, not the open part, and
 * neither blocks the other; a read-only store refuses writes. */
static void test_reader_while_recording(void **state)
{
    (void)state;
    const char *path = tmp_path("wal.db");
    store *w, *r;
    ml_err e = {0};
    assert_int_equal(store_open(&w, path, 0, &e), ML_OK);
    int64_t sid, run, step;
    store_session_spec sp = {.operator_ = "eve", .note = "live", .sample_rate_hz = 1000};
    assert_int_equal(store_begin_session(w, &sp, &sid, &e), ML_OK);
    assert_int_equal(store_begin_run(w, sid, 1, TEST_STIFFNESS, "5..80 Hz", &run, &e), ML_OK);
    assert_int_equal(store_begin_step(w, run, 1, 5, 1, 0, 0.05, 0, &step, &e), ML_OK);
    double t[10], y[10];
    for (int i = 0; i < 10; i++)
        t[i] = i * 1e-3, y[i] = i;
    assert_int_equal(store_append_samples(w, step, t, y, y, y, NULL, 10, &e), ML_OK);
    assert_int_equal(store_open(&r, path, STORE_READONLY, &e), ML_OK);
    assert_int_equal(store_tx_begin(w, &e), ML_OK);
    assert_int_equal(store_tx_begin(w, &e), ML_EINVAL);
    for (int i = 0; i < 10; i++)
        t[i] += 0.01;
    assert_int_equal(store_append_samples(w, step, t, y, y, y, NULL, 10, &e), ML_OK);
    store_session *ls;
    size_t n;
    /* a read-write open (`mountlab sessions` beside a recorder) takes no
     * write lock when the schema is current: it does not wait for w */
    store *rw;
    assert_int_equal(store_open(&rw, path, 0, &e), ML_OK);
    assert_int_equal(store_list_sessions(rw, NULL, &ls, &n, &e), ML_OK);
    free(ls);
    store_close(rw);
    assert_int_equal(store_list_sessions(r, NULL, &ls, &n, &e), ML_OK);
    assert_int_equal(n, 1);
    assert_int_equal(ls[0].nsamples, 10); /* the open transaction is invisible */
    assert_int_equal(ls[0].ended, 0);
    free(ls);
    assert_int_equal(store_tx_commit(w, &e), ML_OK);
    assert_int_equal(store_end_step(w, step, NULL, &e), ML_OK);
    assert_int_equal(store_end_session(w, sid, &e), ML_OK);
    store_detail *d;
    assert_int_equal(store_get_detail(r, sid, &d, &e), ML_OK);
    assert_int_equal(d->s.nsamples, 20);
    assert_true(d->s.ended > 0);
    assert_int_equal(d->nruns, 1);
    assert_string_equal(d->runs[0].plan, "5..80 Hz");
    assert_true(d->runs[0].steps[0].t0 == 0.0);
    assert_true(d->runs[0].steps[0].t1 == 9 * 1e-3 + 0.01);
    assert_int_equal(d->runs[0].steps[0].has_result, 0);
    store_detail_free(d);
    assert_int_equal(store_add_note(r, sid, "no", &e), ML_EINVAL);
    store_close(r);
    store_close(w);
}

/* Scenario: a child records steps, committing each, and is SIGKILLed in the
 * middle of a large open transaction: the file passes integrity_check,
 * every committed step is there whole, and nothing of the open one. */
static void test_sigkill_while_recording(void **state)
{
    (void)state;
    const char *path = tmp_path("kill.db");
    int pfd[2];
    assert_int_equal(pipe(pfd), 0);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        close(pfd[0]);
        store *st;
        ml_err e = {0};
        if (store_open(&st, path, 0, &e) != ML_OK)
            _exit(3);
        int64_t sid, run, step;
        store_session_spec sp = {.operator_ = "kill"};
        store_begin_session(st, &sp, &sid, &e);
        store_begin_run(st, sid, 1, TEST_STIFFNESS, NULL, &run, &e);
        static double t[5000], y[5000];
        double t0 = 0;
        for (int k = 1;; k++) {
            store_tx_begin(st, &e);
            store_begin_step(st, run, k, k, 1, 0, 0.05, 0, &step, &e);
            for (int rep = 0; rep < (k <= 3 ? 1 : 1000000); rep++) {
                for (int i = 0; i < 5000; i++)
                    t[i] = t0 + i * 1e-3, y[i] = i;
                t0 += 5;
                if (store_append_samples(st, step, t, y, y, y, NULL, 5000, &e) != ML_OK)
                    _exit(4);
                if (k > 3 && rep == 2 && write(pfd[1], "x", 1) != 1) /* mid-transaction */
                    _exit(5);
            }
            store_end_step(st, step, NULL, &e);
            if (store_tx_commit(st, &e) != ML_OK)
                _exit(6);
        }
    }
    close(pfd[1]);
    char c;
    assert_int_equal(read(pfd[0], &c, 1), 1);
    kill(pid, SIGKILL);
    int status;
    waitpid(pid, &status, 0);
    close(pfd[0]);
    assert_true(WIFSIGNALED(status));
    assert_integrity_ok(path);
    assert_int_equal(count(path, "SELECT count(*) FROM steps"), 3);
    assert_int_equal(count(path, "SELECT sum(n) FROM samples"), 3 * 5000);
    assert_int_equal(count(path, "SELECT count(*) FROM steps WHERE t1 IS NULL"), 0);
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, path, 0, &e), ML_OK);
    dataset *d;
    assert_int_equal(store_load_session(st, 1, &d, &e), ML_OK);
    assert_int_equal(ds_count_samples(d), 15000);
    assert_true(d->runs[0].steps[2].t[4999] == 10 + 4999e-3);
    ds_free(d);
    store_close(st);
}

/* Scenario: results written for a step come back exactly (every harmonic
 * and standard error), and show in the session detail and the pair view. */
static void test_results(void **state)
{
    (void)state;
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, tmp_path("res.db"), 0, &e), ML_OK);
    dataset *d = make_dataset(2, 3, 50, 0);
    int64_t a, b, step;
    assert_int_equal(store_import_dataset(st, d, "ada", NULL, &a, &e), ML_OK);
    assert_int_equal(store_import_dataset(st, d, "bob", NULL, &b, &e), ML_OK);
    assert_int_equal(store_find_step(st, b, 2, 3, &step, &e), ML_OK);
    assert_int_equal(store_find_step(st, b, 2, 4, &step, &e), ML_ENOTFOUND);
    assert_int_equal(store_find_step(st, b, 2, 3, &step, &e), ML_OK);
    store_result r = {0}, back;
    r.force.nharm = 3;
    r.force.offset = 0.1;
    for (int h = 0; h < SINE_MAX_HARM; h++) {
        r.force.ph[h] = (h + 1) * 1.1 + I * (h - 2) / 3.0;
        r.force.se[h] = 1e-3 * (h + 1);
        r.disp.ph[h] = 0.05 * I;
    }
    r.force.sigma = 0.05;
    r.force.thd = 0.01;
    r.force.n = 1234;
    r.tf = 180.5 - 20.25 * I;
    r.tf_se = 0.3;
    r.derived = cabs(r.tf);
    r.thd = 0.0125;
    assert_int_equal(store_put_result(st, step, &r, &e), ML_OK);
    assert_int_equal(store_get_result(st, step, &back, &e), ML_OK);
    assert_true(back.thd == 0.0125); /* issue 22: stored with the step's results */
    assert_memory_equal(&r.force.ph, &back.force.ph, sizeof r.force.ph);
    assert_memory_equal(&r.force.se, &back.force.se, sizeof r.force.se);
    assert_memory_equal(&r.disp.ph, &back.disp.ph, sizeof r.disp.ph);
    assert_true(back.force.n == 1234 && back.force.nharm == 3 && back.force.thd == 0.01);
    assert_true(back.tf == r.tf && back.tf_se == 0.3 && back.derived == r.derived);
    assert_int_equal(store_get_result(st, step - 1, &back, &e), ML_ENOTFOUND);
    assert_int_equal(store_put_result(st, 9999, &r, &e), ML_ENOTFOUND);
    store_detail *da, *db;
    assert_int_equal(store_get_pair(st, a, b, &da, &db, &e), ML_OK);
    assert_int_equal(da->nruns, 2);
    assert_int_equal(db->runs[1].nsteps, 3);
    assert_int_equal(db->runs[1].steps[2].has_result, 1);
    assert_true(db->runs[1].steps[2].result.tf == r.tf);
    assert_true(db->runs[1].steps[2].result.thd == 0.0125); /* what review shows */
    assert_int_equal(da->runs[1].steps[2].has_result, 0);
    assert_true(da->runs[1].steps[2].freq_hz == 15.0);
    assert_int_equal(da->runs[1].test, TEST_ACTUATOR);
    store_detail_free(da);
    store_detail_free(db);
    assert_int_equal(store_get_pair(st, a, 77, &da, &db, &e), ML_ENOTFOUND);
    assert_null(da);
    ds_free(d);
    store_close(st);
}

/* Scenario: model versions form a chain; adopting one un-adopts the other;
 * with none adopted the nominal set and id 0 come back; parameters come
 * back bit for bit (shortest round-trip text). */
static void test_models(void **state)
{
    (void)state;
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, tmp_path("models.db"), 0, &e), ML_OK);
    mount_params p;
    effect_set eff;
    int64_t id = -1;
    assert_int_equal(store_get_adopted_model(st, &p, &eff, &id, NULL, &e), ML_OK);
    assert_int_equal(id, 0);
    mount_params nom = params_nominal();
    assert_memory_equal(&p, &nom, sizeof p);
    assert_int_equal(eff.on, 0);
    mount_params fit = nom;
    fit.C1 = nom.C1 * (1.0 + 1.0 / 3.0);
    fit.K_r = 0.1 + 0.2;
    int64_t m1, m2;
    assert_int_equal(store_add_model(st, 0, &nom, NULL, "nominal", 0, &m1, &e), ML_OK);
    assert_int_equal(store_add_model(st, m1, &fit, NULL, "identify", 0, &m2, &e), ML_OK);
    assert_int_equal(store_add_model(st, 42, &fit, NULL, "x", 0, &id, &e), ML_ENOTFOUND);
    assert_int_equal(store_adopt_model(st, m1, &e), ML_OK);
    assert_int_equal(store_adopt_model(st, m2, &e), ML_OK);
    assert_int_equal(store_adopt_model(st, 77, &e), ML_ENOTFOUND);
    assert_int_equal(store_get_adopted_model(st, &p, NULL, &id, NULL, &e), ML_OK);
    assert_int_equal(id, m2);
    assert_memory_equal(&p, &fit, sizeof p);
    store_model m;
    assert_int_equal(store_get_model(st, m2, &m, NULL, &e), ML_OK);
    assert_int_equal(m.parent, m1);
    assert_string_equal(m.origin, "identify");
    assert_int_equal(m.adopted, 1);
    store_model *all;
    size_t n;
    assert_int_equal(store_list_models(st, &all, &n, NULL, &e), ML_OK);
    assert_int_equal(n, 2);
    assert_int_equal(all[0].adopted, 0);
    free(all);
    store_close(st);
}

/* Issue 21: a model version keeps the texts of the written effects it
 * switches on (schema version 3, model_effects), and whoever loads it
 * compiles them back: the adopted model, one version, a session recorded
 * under it; an effect registered but switched off is not stored; reading
 * the effects with no keeper is refused, not silently dropped; a version 2
 * file with an adopted model upgrades in place and loads as before. */
static const char cubic_text[] = "# hardening\neffect cubic_rubber\nparam k3 N/mm^3 range 0.01 1000 start 1 log\n"
                                 "rubber += k3*x_e^3\n";
static const char dahl_text[] = "effect dahl_rubber\nparam k_h N/mm range 0.1 1000 start 10 log\n"
                                "param F_h N range 0.01 10 start 0.5 log\nstate z N start 0\n"
                                "d z/dt = k_h*(v_e - abs(v_e)*z/F_h)\nrubber += z\n";

static void test_models_written(void **state)
{
    (void)state;
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, tmp_path("written.db"), 0, &e), ML_OK);
    ueffs mine = {0};
    effect_set eff = effects_none();
    int cubic, dahl;
    assert_int_equal(ueffs_add_text(&mine, "cubic.eff", cubic_text, strlen(cubic_text), &eff, &cubic, &e), ML_OK);
    assert_int_equal(ueffs_add_text(&mine, "dahl.eff", dahl_text, strlen(dahl_text), &eff, &dahl, &e), ML_OK);
    assert_int_equal(effects_parse(&eff, "cubic_rubber:k3=20", &e), ML_OK);
    assert_int_equal(effects_parse(&eff, "eddy_lag:tau_e=0.001", &e), ML_OK);
    mount_params nom = params_nominal();
    int64_t id;
    assert_int_equal(store_add_model(st, 0, &nom, &eff, "diagnose", 0, &id, &e), ML_OK);
    assert_int_equal(store_adopt_model(st, id, &e), ML_OK);
    ueffs_free(&mine); /* the store keeps the texts, not the caller's effects */
    store_close(st);

    assert_int_equal(count(tmp_path("written.db"), "SELECT count(*) FROM model_effects"), 1); /* dahl is off */
    assert_int_equal(store_open(&st, tmp_path("written.db"), STORE_READONLY, &e), ML_OK);
    ueffs w = {0};
    mount_params p;
    effect_set got;
    int64_t got_id;
    assert_int_equal(store_get_adopted_model(st, &p, &got, &got_id, NULL, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "cubic_rubber"));
    assert_int_equal(store_get_adopted_model(st, &p, &got, &got_id, &w, &e), ML_OK);
    assert_int_equal(got_id, id);
    int k = effects_find_in(&got, "cubic_rubber");
    assert_true(k >= EFF_COUNT);
    assert_true(effects_is_on(&got, (effect_id)k));
    assert_true(got.v[k][0] == 20);
    assert_true(effects_is_on(&got, EFF_EDDY_LAG));
    assert_string_equal(ueff_file(effects_user(&got, k)), "cubic.eff");
    assert_string_equal(ueff_text(effects_user(&got, k)), cubic_text);
    assert_int_equal(effects_find_in(&got, "dahl_rubber"), -1);
    store_model m;
    assert_int_equal(store_get_model(st, id, &m, &w, &e), ML_OK);
    assert_true(effects_is_on(&m.effects, (effect_id)effects_find_in(&m.effects, "cubic_rubber")));
    assert_int_equal(store_get_model(st, id, &m, NULL, &e), ML_OK); /* the lineage: no effects read */
    assert_int_equal(m.effects.on, 0);
    ueffs_free(&w);
    store_close(st);

    /* a stored text that no longer compiles names the version and the file's message */
    sqlite3 *db;
    assert_int_equal(sqlite3_open(tmp_path("written.db"), &db), SQLITE_OK);
    assert_int_equal(
        sqlite3_exec(db, "UPDATE model_effects SET text = 'effect cubic_rubber' || char(10) || 'rubber += (x_e'",
                     NULL, NULL, NULL),
        SQLITE_OK);
    sqlite3_close(db);
    assert_int_equal(store_open(&st, tmp_path("written.db"), 0, &e), ML_OK);
    assert_int_equal(store_get_adopted_model(st, &p, &got, &got_id, &w, &e), ML_EDB);
    assert_non_null(strstr(e.msg, "model version"));
    assert_non_null(strstr(e.msg, "cubic.eff:2:"));
    ueffs_free(&w);
    store_close(st);

    /* a version 2 file with an adopted model upgrades in place */
    const char *path = tmp_path("v2.db");
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    for (int v = 1; v <= 2; v++)
        assert_int_equal(sqlite3_exec(db, schema_step(v), NULL, NULL, NULL), SQLITE_OK);
    assert_int_equal(
        sqlite3_exec(db,
                     "PRAGMA user_version = 2;"
                     "INSERT INTO models(id, created, origin, params, effects, adopted)"
                     " VALUES(1, 1700000000, 'diagnose', '{\"C1\": 123}', 'eddy_lag:tau_e=0.002', 1);",
                     NULL, NULL, NULL),
        SQLITE_OK);
    sqlite3_close(db);
    assert_int_equal(store_open(&st, path, 0, &e), ML_OK);
    assert_int_equal(store_schema_version(st), SCHEMA_VERSION);
    assert_int_equal(store_get_adopted_model(st, &p, &got, &got_id, &w, &e), ML_OK);
    assert_int_equal(got_id, 1);
    assert_true(p.C1 == 123);
    assert_true(effects_is_on(&got, EFF_EDDY_LAG) && got.v[EFF_EDDY_LAG][0] == 0.002);
    assert_int_equal(w.n, 0);
    store_close(st);
    assert_integrity_ok(path);
}

/* Scenario: notes, events and reports attach to a session and drive the
 * list filters (operator, test, text, date range). */
/* Issue 15: the operator can be set after the session began (the console's
 * :operator); the list shows it and the event log records it. */
static void test_set_operator(void **state)
{
    (void)state;
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, tmp_path("op.db"), 0, &e), ML_OK);
    dataset *d = make_dataset(1, 1, 10, 0);
    int64_t a;
    assert_int_equal(store_import_dataset(st, d, NULL, NULL, &a, &e), ML_OK);
    ds_free(d);
    assert_int_equal(store_set_operator(st, a, "Ada Lovelace", &e), ML_OK);
    assert_int_equal(store_set_operator(st, a + 7, "x", &e), ML_ENOTFOUND);
    assert_int_equal(store_set_operator(st, a, "", &e), ML_EINVAL);
    store_session *ls;
    size_t n;
    assert_int_equal(store_list_sessions(st, NULL, &ls, &n, &e), ML_OK);
    assert_int_equal(n, 1);
    assert_string_equal(ls[0].operator_, "Ada Lovelace");
    free(ls);
    store_event *ev;
    assert_int_equal(store_list_events(st, a, &ev, &n, &e), ML_OK);
    assert_int_equal(n, 1);
    assert_string_equal(ev[0].text, "operator: Ada Lovelace");
    free(ev);
    store_close(st);
}

static void test_events_reports_filters(void **state)
{
    (void)state;
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, tmp_path("ev.db"), 0, &e), ML_OK);
    dataset *d1 = make_dataset(1, 1, 10, 0), *d2 = make_dataset(2, 1, 10, 0);
    int64_t a, b;
    assert_int_equal(store_import_dataset(st, d1, "ada", "warm mount", &a, &e), ML_OK);
    assert_int_equal(store_import_dataset(st, d2, "bob", NULL, &b, &e), ML_OK);
    assert_int_equal(store_add_note(st, b, "Seal replaced", &e), ML_OK);
    assert_int_equal(store_add_event(st, b, STORE_EV_LIMIT, 12.5, "force > 400 N", &e), ML_OK);
    assert_int_equal(store_add_event(st, 99, STORE_EV_LIMIT, 1, "x", &e), ML_ENOTFOUND);
    assert_int_equal(store_add_note(st, 99, "x", &e), ML_ENOTFOUND);
    store_event *ev;
    size_t n;
    assert_int_equal(store_list_events(st, b, &ev, &n, &e), ML_OK);
    assert_int_equal(n, 2);
    assert_int_equal(ev[0].kind, STORE_EV_NOTE);
    assert_true(isnan(ev[0].t_s));
    assert_int_equal(ev[1].kind, STORE_EV_LIMIT);
    assert_true(ev[1].t_s == 12.5);
    assert_string_equal(ev[1].text, "force > 400 N");
    free(ev);
    assert_int_equal(store_add_report(st, a, "diagnose", "{\"verdict\": \"none\"}", &e), ML_OK);
    assert_int_equal(store_add_report(st, a, "diagnose", "{\"verdict\": \"effect\"}", &e), ML_OK);
    assert_int_equal(store_add_report(st, a, "diagnose", "{verdict", &e), ML_EINVAL);
    char *js;
    assert_int_equal(store_get_report(st, a, "diagnose", &js, &e), ML_OK);
    assert_string_equal(js, "{\"verdict\": \"effect\"}");
    free(js);
    assert_int_equal(store_get_report(st, b, "diagnose", &js, &e), ML_ENOTFOUND);

    store_session *ls;
    store_filter f = {.operator_ = "bob"};
    assert_int_equal(store_list_sessions(st, &f, &ls, &n, &e), ML_OK);
    assert_true(n == 1 && ls[0].id == b && ls[0].nruns == 2);
    assert_true(ls[0].ended == ls[0].started); /* an import is complete when committed */
    assert_string_equal(ls[0].note, "Seal replaced");
    assert_string_equal(ls[0].tests, "stiffness,actuator");
    free(ls);
    f = (store_filter){.test = "actuator"};
    assert_int_equal(store_list_sessions(st, &f, &ls, &n, &e), ML_OK);
    assert_true(n == 1 && ls[0].id == b);
    free(ls);
    f = (store_filter){.search = "400 n"};
    assert_int_equal(store_list_sessions(st, &f, &ls, &n, &e), ML_OK);
    assert_true(n == 1 && ls[0].id == b);
    free(ls);
    f = (store_filter){.search = "WARM"};
    assert_int_equal(store_list_sessions(st, &f, &ls, &n, &e), ML_OK);
    assert_true(n == 1 && ls[0].id == a);
    free(ls);
    f = (store_filter){.since = 1000000000, .until = 4000000000};
    assert_int_equal(store_list_sessions(st, &f, &ls, &n, &e), ML_OK);
    assert_true(n == 2 && ls[0].id == a && ls[1].id == b);
    free(ls);
    f = (store_filter){.until = 1000000000};
    assert_int_equal(store_list_sessions(st, &f, &ls, &n, &e), ML_OK);
    assert_int_equal(n, 0);
    free(ls);
    int64_t rig, rig2;
    assert_int_equal(store_add_rig(st, "sim", "{\"tests\": [\"stiffness\"]}", &rig, &e), ML_OK);
    assert_int_equal(store_add_rig(st, "sim", "{\"tests\": [\"stiffness\"]}", &rig2, &e), ML_OK);
    assert_int_equal(rig, rig2);
    assert_int_equal(store_add_rig(st, "sim", "not json", &rig2, &e), ML_EINVAL);
    ds_free(d1);
    ds_free(d2);
    store_close(st);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_import_load_round_trip),
        cmocka_unit_test(test_import_all_or_nothing),
        cmocka_unit_test(test_migrate_v1),
        cmocka_unit_test(test_migrate_v2_thd),
        cmocka_unit_test(test_migrate_v5_appended_runs),
        cmocka_unit_test(test_reader_while_recording),
        cmocka_unit_test(test_sigkill_while_recording),
        cmocka_unit_test(test_results),
        cmocka_unit_test(test_models),
        cmocka_unit_test(test_models_written),
        cmocka_unit_test(test_events_reports_filters),
        cmocka_unit_test(test_set_operator),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
