/*
 * test_ingest.c - live recording through the writer thread (db/ingest.c)
 * into real SQLite files.
 *
 * Guards: what the loop hands in, in any batch sizes, is stored exactly in
 * ~1000-sample chunks with its step boundaries, results and events; a tiny
 * queue applies back-pressure instead of losing or growing; commits happen
 * on their own without a flush; a store failure stops the writer and is
 * reported to the next call; a recorder SIGKILLed mid-stream leaves a
 * consistent file holding at least everything it had flushed, as a prefix,
 * and a reader in another process sees the recording grow meanwhile; a
 * reader connection in the recording process sees it too; an aborted
 * (retaken) step leaves nothing behind, whether its samples were committed
 * already or not, and the step recorded again is its only copy.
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
#include <time.h>
#include <unistd.h>

#include "db/ingest.h"
#include "tests/helpers/test_tmpdir.h"

#define tmp_path test_tmpdir_path

static int setup(void **state)
{
    (void)state;
    return test_tmpdir_setup("test_ingest");
}

static int teardown(void **state)
{
    (void)state;
    return test_tmpdir_teardown();
}

static int64_t count(const char *path, const char *sql)
{
    sqlite3 *db;
    sqlite3_stmt *q;
    int64_t v = -1;
    assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    sqlite3_busy_timeout(db, 5000);
    assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &q, NULL), SQLITE_OK);
    if (sqlite3_step(q) == SQLITE_ROW)
        v = sqlite3_column_int64(q, 0);
    sqlite3_finalize(q);
    sqlite3_close(db);
    return v;
}

/* The k-th sample's values, all different and most needing float64. */
static void sample(size_t k, double v[5])
{
    v[0] = k * 1e-3;
    v[1] = 1.0 + 0.2 * sin(0.1 * k);
    v[2] = 0.05 * cos(0.1 * k);
    v[3] = 9.0 * sin(0.1 * k + 0.3);
    v[4] = -1.0 * k;
}

/* Hand in samples [from, to) in one call. */
static ml_status feed(ingest *g, size_t from, size_t to, int extra, ml_err *e)
{
    size_t n = to - from;
    double *b = malloc(5 * n * sizeof(double) + 1);
    for (size_t i = 0; i < n; i++) {
        double v[5];
        sample(from + i, v);
        for (int c = 0; c < 5; c++)
            b[c * n + i] = v[c];
    }
    const double *ex[1] = {b + 4 * n};
    ml_status s = ingest_samples(g, b, b + n, b + 2 * n, b + 3 * n, extra ? ex : NULL, n, e);
    free(b);
    return s;
}

static void sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

/* Scenario: two runs, steps fed in batch sizes 1, 7, 999 and 1500 with an
 * extra channel, a result and events; loaded back exactly. */
static void test_record_and_load(void **state)
{
    (void)state;
    const char *path = tmp_path("rec.db");
    ingest *g;
    ml_err e = {0};
    assert_int_equal(ingest_start(&g, path, NULL, &e), ML_OK);
    store_session_spec sp = {
        .operator_ = "ada", .note = "live", .sample_rate_hz = 1000, .nextra = 1, .extra_name = {"accel_ms2"}};
    int64_t sid = 0;
    assert_int_equal(ingest_samples(g, NULL, NULL, NULL, NULL, NULL, 1, &e), ML_EINVAL);
    assert_int_equal(ingest_begin_step(g, 1, 5, 1, 0, 0.05, 0, &e), ML_EINVAL);
    assert_int_equal(ingest_begin_session(g, &sp, &sid, &e), ML_OK);
    assert_int_equal(sid, 1);
    const size_t batches[] = {1, 7, 999, 1500};
    size_t k = 0, per_step[4];
    store_result r = {.tf = 180 - 5 * I, .tf_se = 0.5, .derived = 180.07};
    r.force.nharm = 2;
    r.force.ph[1] = 0.25 + 0.125 * I;
    for (int run = 1; run <= 2; run++) {
        assert_int_equal(ingest_begin_run(g, run, run == 1 ? TEST_STIFFNESS : TEST_ACTUATOR, "plan", &e), ML_OK);
        for (int st = 1; st <= 2; st++) {
            assert_int_equal(ingest_begin_step(g, st, 5.0 * st, 1, 0.1 * run, 0.05, 0, &e), ML_OK);
            size_t start = k;
            for (int rep = 0; rep < 3; rep++)
                for (size_t b = 0; b < 4; b++) {
                    assert_int_equal(feed(g, k, k + batches[b], 1, &e), ML_OK);
                    k += batches[b];
                }
            per_step[(run - 1) * 2 + st - 1] = k - start;
            assert_int_equal(ingest_end_step(g, run == 2 && st == 2 ? &r : NULL, &e), ML_OK);
        }
        assert_int_equal(ingest_event(g, STORE_EV_LIMIT, k * 1e-3, "force limit", &e), ML_OK);
    }
    assert_int_equal(ingest_end_session(g, &e), ML_OK);
    ingest_stats s;
    ingest_get_stats(g, &s);
    assert_int_equal(s.received, k);
    assert_int_equal(s.committed, k);
    assert_int_equal(s.last_code, ML_OK);
    assert_int_equal(ingest_stop(g, &e), ML_OK);

    store *st;
    assert_int_equal(store_open(&st, path, STORE_READONLY, &e), ML_OK);
    dataset *d;
    assert_int_equal(store_load_session(st, sid, &d, &e), ML_OK);
    assert_int_equal(d->nextra, 1);
    assert_string_equal(d->extra_name[0], "accel_ms2");
    assert_int_equal(d->nruns, 2);
    size_t idx = 0;
    for (size_t i = 0; i < 2; i++)
        for (size_t j = 0; j < 2; j++) {
            const ds_step *p = &d->runs[i].steps[j];
            assert_int_equal(p->n, per_step[i * 2 + j]);
            assert_true(p->osc_a == 0.1 * (i + 1));
            for (size_t m = 0; m < p->n; m++, idx++) {
                double v[5];
                sample(idx, v);
                assert_true(p->t[m] == v[0] && p->current_a[m] == v[1]);
                assert_true(p->disp_mm[m] == v[2] && p->force_n[m] == v[3]);
                assert_true(p->extra[0][m] == v[4]);
            }
        }
    ds_free(d);
    store_detail *det;
    assert_int_equal(store_get_detail(st, sid, &det, &e), ML_OK);
    assert_true(det->s.ended > 0);
    assert_int_equal(det->runs[1].steps[1].has_result, 1);
    assert_true(det->runs[1].steps[1].result.force.ph[1] == r.force.ph[1]);
    assert_true(det->runs[0].steps[0].t0 == 0.0);
    assert_true(det->runs[0].steps[0].t1 == (per_step[0] - 1) * 1e-3);
    store_detail_free(det);
    store_event *ev;
    size_t n;
    assert_int_equal(store_list_events(st, sid, &ev, &n, &e), ML_OK);
    assert_int_equal(n, 2);
    assert_string_equal(ev[0].text, "force limit");
    free(ev);
    store_close(st);
    /* 7521 samples per step: 7 full chunks and one of 521, rewritten in place */
    assert_int_equal(count(path, "SELECT count(*) FROM samples"), 4 * 8);
    assert_int_equal(count(path, "SELECT count(*) FROM samples WHERE n = 1000"), 4 * 7);
}

/* Scenario: a queue of 64 samples and 4 messages still records 50k samples
 * fed in blocks of 1000 (the producer waits for space), nothing lost. */
static void test_backpressure(void **state)
{
    (void)state;
    const char *path = tmp_path("bp.db");
    ingest *g;
    ml_err e = {0};
    ingest_opts o = {.queue_samples = 64, .queue_msgs = 4};
    assert_int_equal(ingest_start(&g, path, &o, &e), ML_OK);
    store_session_spec sp = {.operator_ = "bp"};
    int64_t sid;
    assert_int_equal(ingest_begin_session(g, &sp, &sid, &e), ML_OK);
    assert_int_equal(ingest_begin_run(g, 1, TEST_STIFFNESS, NULL, &e), ML_OK);
    assert_int_equal(ingest_begin_step(g, 1, 5, 1, 0, 0.05, 0, &e), ML_OK);
    for (size_t k = 0; k < 50000; k += 1000)
        assert_int_equal(feed(g, k, k + 1000, 0, &e), ML_OK);
    ingest_stats s;
    ingest_get_stats(g, &s);
    assert_true(s.queued_samples <= 64);
    assert_int_equal(ingest_flush(g, &e), ML_OK);
    ingest_get_stats(g, &s);
    assert_int_equal(s.committed, 50000);
    assert_int_equal(ingest_stop(g, &e), ML_OK);
    assert_int_equal(count(path, "SELECT sum(n) FROM samples"), 50000);
}

/* Scenario: without any flush, handed-in samples become durable by the
 * periodic commit (checked by a separate connection). */
static void test_periodic_commit(void **state)
{
    (void)state;
    const char *path = tmp_path("tick.db");
    ingest *g;
    ml_err e = {0};
    assert_int_equal(ingest_start(&g, path, NULL, &e), ML_OK);
    store_session_spec sp = {0};
    int64_t sid;
    assert_int_equal(ingest_begin_session(g, &sp, &sid, &e), ML_OK);
    assert_int_equal(ingest_begin_run(g, 1, TEST_STIFFNESS, NULL, &e), ML_OK);
    assert_int_equal(ingest_begin_step(g, 1, 5, 1, 0, 0.05, 0, &e), ML_OK);
    assert_int_equal(feed(g, 0, 1234, 0, &e), ML_OK);
    int64_t seen = 0;
    for (int i = 0; i < 500 && seen != 1234; i++) { /* waits for an event, not a deadline */
        sleep_ms(20);
        seen = count(path, "SELECT coalesce(sum(n), 0) FROM samples");
    }
    assert_int_equal(seen, 1234);
    ingest_stats s;
    ingest_get_stats(g, &s);
    assert_true(s.commits >= 2 && s.max_latency_s > 0);
    assert_int_equal(ingest_stop(g, &e), ML_OK);
}

/* Scenario: the writer hits a constraint (a run number given twice); the
 * transaction is rolled back, later calls return the failure, stats say
 * why, and what was committed before stays. */
static void test_writer_failure(void **state)
{
    (void)state;
    const char *path = tmp_path("fail.db");
    ingest *g;
    ml_err e = {0};
    assert_int_equal(ingest_start(&g, path, NULL, &e), ML_OK);
    store_session_spec sp = {.operator_ = "f"};
    int64_t sid;
    assert_int_equal(ingest_begin_session(g, &sp, &sid, &e), ML_OK);
    assert_int_equal(ingest_begin_run(g, 1, TEST_STIFFNESS, NULL, &e), ML_OK);
    assert_int_equal(ingest_flush(g, &e), ML_OK);
    assert_int_equal(ingest_begin_run(g, 1, TEST_STIFFNESS, NULL, &e), ML_OK); /* queued */
    assert_int_equal(ingest_flush(g, &e), ML_EDB);
    assert_non_null(strstr(e.msg, "UNIQUE"));
    assert_int_equal(ingest_event(g, STORE_EV_INFO, NAN, "x", &e), ML_EDB);
    ingest_stats s;
    ingest_get_stats(g, &s);
    assert_int_equal(s.last_code, ML_EDB);
    assert_non_null(strstr(s.last_error, "begin run"));
    assert_int_equal(ingest_stop(g, &e), ML_EDB);
    assert_int_equal(count(path, "SELECT count(*) FROM runs"), 1);
    /* a store that cannot be opened is refused at start */
    assert_int_equal(ingest_start(&g, "/nonexistent/dir/x.db", NULL, &e), ML_EDB);
}

/* Scenario: a recorder process streams continuously, reporting after each
 * flush how many samples it has made durable, while this process reviews
 * the session read-only; then the recorder is SIGKILLed mid-stream.
 * The file passes integrity_check, holds at least the last reported count,
 * and what it holds is exactly the first N samples in order. */
static void test_sigkill_recorder(void **state)
{
    (void)state;
    const char *path = tmp_path("kill.db");
    int pfd[2], gofd[2]; /* reports child -> parent; "go on" parent -> child */
    assert_int_equal(pipe(pfd), 0);
    assert_int_equal(pipe(gofd), 0);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        close(pfd[0]);
        close(gofd[1]);
        int rounds = 0;
        ingest *g;
        ml_err e = {0};
        store_session_spec sp = {.operator_ = "kill"};
        int64_t sid;
        if (ingest_start(&g, path, NULL, &e) != ML_OK || ingest_begin_session(g, &sp, &sid, &e) != ML_OK ||
            ingest_begin_run(g, 1, TEST_STIFFNESS, NULL, &e) != ML_OK ||
            ingest_begin_step(g, 1, 5, 1, 0, 0.05, 0, &e) != ML_OK)
            _exit(3);
        for (uint64_t k = 0;; k += 700) {
            if (feed(g, k, k + 700, 0, &e) != ML_OK)
                _exit(4);
            if (k % (700 * 20) == 0) {
                if (ingest_flush(g, &e) != ML_OK)
                    _exit(5);
                uint64_t durable = k + 700;
                char go;
                if (write(pfd[1], &durable, sizeof durable) != sizeof durable)
                    _exit(6);
                if (rounds++ < 10 && read(gofd[0], &go, 1) != 1) /* then free-run */
                    _exit(7);
            }
        }
    }
    close(pfd[1]);
    close(gofd[0]);
    uint64_t durable = 0;
    /* meanwhile this process reviews read-only: it sees the recording grow,
     * each snapshot an exact prefix of what was handed in */
    store *rv = NULL;
    ml_err re = {0};
    size_t seen = 0;
    for (int i = 0; i < 10; i++) {
        assert_int_equal(read(pfd[0], &durable, sizeof durable), sizeof durable);
        if (!rv)
            assert_int_equal(store_open(&rv, path, STORE_READONLY, &re), ML_OK);
        dataset *d;
        assert_int_equal(store_load_session(rv, 1, &d, &re), ML_OK);
        const ds_step *p = &d->runs[0].steps[0];
        assert_true(p->n >= durable && p->n >= seen);
        seen = p->n;
        for (size_t m = 0; m < p->n; m += 997) {
            double v[5];
            sample(m, v);
            assert_true(p->t[m] == v[0] && p->disp_mm[m] == v[2]);
        }
        ds_free(d);
        assert_int_equal(write(gofd[1], "g", 1), 1);
    }
    store_close(rv);
    sleep_ms(30); /* let it stream past its last flush */
    kill(pid, SIGKILL);
    int status;
    waitpid(pid, &status, 0);
    close(pfd[0]);
    close(gofd[1]);
    assert_true(WIFSIGNALED(status));

    sqlite3 *db;
    sqlite3_stmt *q;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    assert_int_equal(sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &q, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_ROW);
    assert_string_equal((const char *)sqlite3_column_text(q, 0), "ok");
    sqlite3_finalize(q);
    sqlite3_close(db);
    store *st;
    ml_err e = {0};
    assert_int_equal(store_open(&st, path, 0, &e), ML_OK);
    dataset *d;
    assert_int_equal(store_load_session(st, 1, &d, &e), ML_OK);
    const ds_step *p = &d->runs[0].steps[0];
    assert_true(p->n >= durable);
    for (size_t m = 0; m < p->n; m++) {
        double v[5];
        sample(m, v);
        if (p->t[m] != v[0] || p->force_n[m] != v[3])
            fail_msg("sample %zu of %zu is not the %zu-th handed in", m, p->n, m);
    }
    ds_free(d);
    store_close(st);
}

/* Scenario: a step retaken twice - once after part of it was committed
 * (the deletion must come with a later commit), once before any commit -
 * and each time recorded again under the same step number; a kill after
 * the aborts' commit finds only the final copies. */
static void test_abort_step(void **state)
{
    (void)state;
    const char *path = tmp_path("abort.db");
    ingest *g;
    ml_err e = {0};
    assert_int_equal(ingest_start(&g, path, NULL, &e), ML_OK);
    store_session_spec sp = {.operator_ = "retake", .nextra = 1, .extra_name = {"accel_ms2"}};
    int64_t sid;
    assert_int_equal(ingest_begin_session(g, &sp, &sid, &e), ML_OK);
    assert_int_equal(ingest_begin_run(g, 1, TEST_ACTUATOR, "retakes", &e), ML_OK);
    assert_int_equal(ingest_abort_step(g, &e), ML_EINVAL); /* no step open */
    store_result r = {.tf = 9 + 1 * I, .tf_se = 0.01, .derived = 9.05};
    /* step 1 whole: samples 0..1500 */
    assert_int_equal(ingest_begin_step(g, 1, 10, 1, 0.2, 0, 0, &e), ML_OK);
    assert_int_equal(feed(g, 0, 1500, 1, &e), ML_OK);
    assert_int_equal(ingest_end_step(g, &r, &e), ML_OK);
    /* step 2: 2500 samples committed, then aborted, then 2000 others */
    assert_int_equal(ingest_begin_step(g, 2, 20, 1, 0.2, 0, 0, &e), ML_OK);
    assert_int_equal(feed(g, 1500, 4000, 1, &e), ML_OK);
    assert_int_equal(ingest_flush(g, &e), ML_OK);
    assert_int_equal(count(path, "SELECT sum(n) FROM samples"), 4000);
    assert_int_equal(ingest_abort_step(g, &e), ML_OK);
    assert_int_equal(ingest_abort_step(g, &e), ML_EINVAL);
    assert_int_equal(ingest_samples(g, NULL, NULL, NULL, NULL, NULL, 1, &e), ML_EINVAL);
    assert_int_equal(ingest_begin_step(g, 2, 20, 1, 0.2, 0, 0, &e), ML_OK);
    assert_int_equal(feed(g, 10000, 12000, 1, &e), ML_OK);
    assert_int_equal(ingest_end_step(g, &r, &e), ML_OK);
    /* step 3: aborted before anything of it was committed */
    assert_int_equal(ingest_begin_step(g, 3, 30, 1, 0.2, 0, 0, &e), ML_OK);
    assert_int_equal(feed(g, 20000, 20700, 1, &e), ML_OK);
    assert_int_equal(ingest_abort_step(g, &e), ML_OK);
    assert_int_equal(ingest_begin_step(g, 3, 30, 1, 0.2, 0, 0, &e), ML_OK);
    assert_int_equal(feed(g, 30000, 31200, 1, &e), ML_OK);
    assert_int_equal(ingest_end_step(g, NULL, &e), ML_OK);
    assert_int_equal(ingest_flush(g, &e), ML_OK);
    ingest_stats s;
    ingest_get_stats(g, &s);
    assert_int_equal(s.received, 1500 + 2500 + 2000 + 700 + 1200);
    assert_int_equal(s.aborted, 2500 + 700);
    assert_int_equal(s.last_code, ML_OK);
    /* the file as a kill now would leave it: the aborts are committed */
    assert_int_equal(count(path, "SELECT count(*) FROM steps"), 3);
    assert_int_equal(count(path, "SELECT sum(n) FROM samples"), 1500 + 2000 + 1200);
    assert_int_equal(count(path, "SELECT count(*) FROM results"), 2);
    assert_int_equal(ingest_end_session(g, &e), ML_OK);
    assert_int_equal(ingest_stop(g, &e), ML_OK);

    store *st;
    assert_int_equal(store_open(&st, path, STORE_READONLY, &e), ML_OK);
    dataset *d;
    assert_int_equal(store_load_session(st, sid, &d, &e), ML_OK);
    assert_int_equal(d->nruns, 1);
    assert_int_equal(d->runs[0].nsteps, 3);
    const size_t first[3] = {0, 10000, 30000}, n[3] = {1500, 2000, 1200};
    for (int k = 0; k < 3; k++) {
        const ds_step *p = &d->runs[0].steps[k];
        assert_int_equal(p->step_no, k + 1);
        assert_int_equal(p->n, n[k]);
        for (size_t m = 0; m < p->n; m++) {
            double v[5];
            sample(first[k] + m, v);
            if (p->t[m] != v[0] || p->force_n[m] != v[3] || p->extra[0][m] != v[4])
                fail_msg("step %d sample %zu is not the %zu-th handed in", k + 1, m, first[k] + m);
        }
    }
    ds_free(d);
    store_detail *det;
    assert_int_equal(store_get_detail(st, sid, &det, &e), ML_OK);
    assert_int_equal(det->runs[0].steps[1].has_result, 1);
    assert_true(det->runs[0].steps[1].t0 == 10000 * 1e-3); /* the window of the second copy */
    assert_true(det->runs[0].steps[1].t1 == 11999 * 1e-3);
    store_detail_free(det);
    store_close(st);
}

/* Scenario: the console's review connection (read-only, this process)
 * watches a recording grow while the writer thread keeps writing. */
static void test_reader_during_recording(void **state)
{
    (void)state;
    const char *path = tmp_path("watch.db");
    ingest *g;
    ml_err e = {0};
    assert_int_equal(ingest_start(&g, path, NULL, &e), ML_OK);
    store_session_spec sp = {.operator_ = "w"};
    int64_t sid;
    assert_int_equal(ingest_begin_session(g, &sp, &sid, &e), ML_OK);
    assert_int_equal(ingest_begin_run(g, 1, TEST_STIFFNESS, NULL, &e), ML_OK);
    assert_int_equal(ingest_begin_step(g, 1, 5, 1, 0, 0.05, 0, &e), ML_OK);
    store *r;
    assert_int_equal(store_open(&r, path, STORE_READONLY, &e), ML_OK);
    for (size_t k = 0; k < 5; k++) {
        assert_int_equal(feed(g, k * 3000, (k + 1) * 3000, 0, &e), ML_OK);
        assert_int_equal(ingest_flush(g, &e), ML_OK);
        store_session *ls;
        size_t n;
        assert_int_equal(store_list_sessions(r, NULL, &ls, &n, &e), ML_OK);
        assert_int_equal(n, 1);
        assert_int_equal(ls[0].nsamples, (k + 1) * 3000);
        free(ls);
    }
    store_close(r);
    assert_int_equal(ingest_end_session(g, &e), ML_OK);
    assert_int_equal(ingest_stop(g, &e), ML_OK);
}

/* Scenario: the application's other writes go through the writer as
 * requests: notes (on the live session and on another), a report, an
 * adopted model and the rig's row; each is answered by a reply, a request
 * that fails (no such session) is answered with its failure and does not
 * stop the recording, and every recorded step is answered with its id
 * once committed. */
static void test_requests_answered(void **state)
{
    (void)state;
    const char *path = tmp_path("req.db");
    ingest *g;
    ml_err e = {0};
    assert_int_equal(ingest_start(&g, path, NULL, &e), ML_OK);
    assert_int_equal(ingest_set_rig(g, "vrig", "{\"fw\": \"vrig\"}", &e), ML_OK);
    store_session_spec sp = {.operator_ = "ada", .sample_rate_hz = 1000};
    int64_t sid = 0, other = 0;
    assert_int_equal(ingest_begin_session(g, &sp, &other, &e), ML_OK);
    assert_int_equal(ingest_end_session(g, &e), ML_OK);
    assert_int_equal(ingest_begin_session(g, &sp, &sid, &e), ML_OK);
    assert_int_equal(ingest_begin_run(g, 1, TEST_STIFFNESS, "plan", &e), ML_OK);
    assert_int_equal(ingest_begin_step(g, 1, 5, 1, 0, 0.05, 0, &e), ML_OK);
    assert_int_equal(feed(g, 0, 1500, 0, &e), ML_OK);
    uint64_t t_note = 0, t_other = 0, t_bad = 0, t_rep = 0, t_model = 0;
    assert_int_equal(ingest_add_note(g, sid, "live note", &t_note, &e), ML_OK);
    assert_int_equal(ingest_add_note(g, 999, "lost", &t_bad, &e), ML_OK); /* refused by the store */
    assert_int_equal(feed(g, 1500, 3000, 0, &e), ML_OK); /* the step goes on across the requests */
    assert_int_equal(ingest_end_step(g, NULL, &e), ML_OK);
    assert_int_equal(ingest_add_note(g, other, "review note", &t_other, &e), ML_OK);
    assert_int_equal(ingest_add_report(g, sid, "diagnose", "{\"verdict\": \"none\"}", &t_rep, &e), ML_OK);
    mount_params p = params_nominal();
    effect_set eff = effects_none();
    assert_int_equal(ingest_adopt_model(g, 0, &p, &eff, "diagnose", sid, &t_model, &e), ML_OK);
    assert_int_equal(ingest_add_note(g, sid, "", NULL, &e), ML_EINVAL);
    assert_true(t_note && t_bad && t_other && t_rep && t_model);
    assert_int_equal(ingest_flush(g, &e), ML_OK); /* everything before it is handled and committed */
    int seen = 0;
    int64_t step_id = 0, model_id = 0;
    ingest_reply r;
    while (ingest_next_reply(g, &r)) {
        if (r.kind == INGEST_REPLY_STEP) {
            assert_true(r.session == sid && r.run_no == 1 && r.step_no == 1 && r.id > 0);
            step_id = r.id;
            seen |= 1;
        } else if (r.token == t_bad) {
            assert_int_equal(r.status, ML_ENOTFOUND);
            assert_non_null(strstr(r.msg, "999"));
            seen |= 2;
        } else {
            assert_int_equal(r.status, ML_OK);
            if (r.kind == INGEST_REPLY_MODEL) {
                assert_int_equal(r.token, t_model);
                model_id = r.id;
            }
            seen |= r.token == t_note ? 4 : r.token == t_other ? 8 : r.token == t_rep ? 16 : 32;
        }
    }
    assert_int_equal(seen, 63);
    assert_int_equal(ingest_end_session(g, &e), ML_OK);
    assert_int_equal(ingest_stop(g, &e), ML_OK);
    assert_int_equal(count(path, "SELECT count(*) FROM events WHERE kind = 'note'"), 2);
    assert_int_equal(count(path, "SELECT count(*) FROM reports"), 1);
    assert_int_equal(count(path, "SELECT count(*) FROM sessions WHERE rig_id IS NOT NULL"), 2);
    char sql[128];
    snprintf(sql, sizeof sql, "SELECT sum(n) FROM samples WHERE step_id = %lld", (long long)step_id);
    assert_int_equal(count(path, sql), 3000);
    store *st;
    assert_int_equal(store_open(&st, path, STORE_READONLY, &e), ML_OK);
    int64_t adopted = 0;
    assert_int_equal(store_get_adopted_model(st, &p, &eff, &adopted, NULL, &e), ML_OK);
    assert_int_equal(adopted, model_id);
    store_close(st);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_record_and_load),         cmocka_unit_test(test_backpressure),
        cmocka_unit_test(test_periodic_commit),         cmocka_unit_test(test_writer_failure),
        cmocka_unit_test(test_sigkill_recorder),        cmocka_unit_test(test_abort_step),
        cmocka_unit_test(test_reader_during_recording), cmocka_unit_test(test_requests_answered),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
