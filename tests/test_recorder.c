/*
 * test_recorder.c - the window protocol of the live recording
 * (app/recorder.c) through the real writer thread (db/ingest) into a real
 * SQLite file, read back with db/store.
 *
 * Guards: a streamed window is stored once with all its samples and its
 * result; a window that restarts (first sample again) keeps only its last
 * copy; an aborted window leaves nothing; a step completed under other
 * numbers than the streamed one is recorded afresh, whole; samples outside
 * a run are kept in memory only; the acceleration channel is stored when
 * the session has it; without a writer the window is still analysable.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "app/recorder.h"
#include "db/store.h"
#include "tests/helpers/test_tmpdir.h"

static int setup(void **state)
{
    (void)state;
    return test_tmpdir_setup("test_recorder");
}

static int teardown(void **state)
{
    (void)state;
    return test_tmpdir_teardown();
}

typedef struct fixture {
    char path[256];
    ingest *g;
    recorder *r;
    int64_t sid;
    sweep_setpoints sp;
} fixture;

static void open_fixture(fixture *f, const char *name, int accel)
{
    ml_err e = {0};
    snprintf(f->path, sizeof f->path, "%s", test_tmpdir_path(name));
    assert_int_equal(ingest_start(&f->g, f->path, NULL, &e), ML_OK);
    store_session_spec spec = {.operator_ = "test", .sample_rate_hz = 10000};
    if (accel) {
        spec.nextra = 1;
        spec.extra_name[0] = "accel_ms2";
    }
    assert_int_equal(ingest_begin_session(f->g, &spec, &f->sid, &e), ML_OK);
    f->r = recorder_new(f->g, &e);
    assert_non_null(f->r);
    recorder_set_accel(f->r, accel);
    f->sp = (sweep_setpoints){.test = TEST_STIFFNESS, .bias_a = 1.0, .amp_mm = 0.05};
}

/* End the session, stop the writer (everything committed), load it back. */
static store_detail *close_fixture(fixture *f)
{
    ml_err e = {0};
    recorder_free(f->r);
    assert_int_equal(ingest_end_session(f->g, &e), ML_OK);
    assert_int_equal(ingest_stop(f->g, &e), ML_OK);
    store *st;
    assert_int_equal(store_open(&st, f->path, STORE_READONLY, &e), ML_OK);
    store_detail *d = NULL;
    assert_int_equal(store_get_detail(st, f->sid, &d, &e), ML_OK);
    store_close(st);
    return d;
}

/* n samples of a 20 Hz window from t0, fed in batches of 100. */
static void feed(recorder *r, double t0, size_t n)
{
    ml_err e = {0};
    for (size_t k = 0; k < n; k++) {
        double t = t0 + k * 1e-4;
        sweep_sample s = {t, 1.0, 0.05 * sin(2 * M_PI * 20 * t), 9 * sin(2 * M_PI * 20 * t + 0.2)};
        assert_int_equal(recorder_add_sample(r, &s, 100.0 + k, &e), ML_OK);
        if (k % 100 == 99)
            assert_int_equal(recorder_flush(r, &e), ML_OK);
    }
    assert_int_equal(recorder_flush(r, &e), ML_OK);
}

static void test_streamed_window(void **state)
{
    (void)state;
    fixture f;
    ml_err e = {0};
    open_fixture(&f, "stream.db", 0);
    assert_int_equal(recorder_begin_run(f.r, 1, &f.sp, "plan", &e), ML_OK);
    assert_int_equal(recorder_first_sample(f.r, 1, 1, 20.0, &e), ML_OK);
    assert_true(recorder_step_open(f.r));
    feed(f.r, 0.0, 2500);
    recorder_window w = recorder_get_window(f.r);
    assert_int_equal(w.n, 2500);
    assert_true(w.t[0] == 0.0 && w.t[2499] > w.t[0]);
    store_result res = {.tf = 180.0 + 5.0 * I, .tf_se = 0.5, .derived = 180.07};
    sweep_setpoints sp = f.sp;
    sp.freq_hz = 20.0;
    assert_int_equal(recorder_step_done(f.r, 1, 1, &sp, &res, &e), ML_OK);
    assert_false(recorder_step_open(f.r));
    assert_int_equal(recorder_get_window(f.r).n, 0);
    store_detail *d = close_fixture(&f);
    assert_int_equal(d->nruns, 1);
    assert_int_equal(d->runs[0].nsteps, 1);
    const store_step_info *si = &d->runs[0].steps[0];
    assert_int_equal(si->nsamples, 2500);
    assert_true(si->freq_hz == 20.0 && si->bias_a == 1.0);
    assert_true(si->has_result && creal(si->result.tf) == 180.0);
    store_detail_free(d);
}

static void test_restart_keeps_last_copy(void **state)
{
    (void)state;
    fixture f;
    ml_err e = {0};
    open_fixture(&f, "restart.db", 0);
    assert_int_equal(recorder_begin_run(f.r, 1, &f.sp, "plan", &e), ML_OK);
    assert_int_equal(recorder_first_sample(f.r, 1, 1, 20.0, &e), ML_OK);
    feed(f.r, 0.0, 1500);
    assert_int_equal(ingest_flush(f.g, &e), ML_OK);                      /* the first try is committed */
    assert_int_equal(recorder_first_sample(f.r, 1, 1, 20.0, &e), ML_OK); /* a retake */
    feed(f.r, 1.0, 1200);
    sweep_setpoints sp = f.sp;
    sp.freq_hz = 20.0;
    assert_int_equal(recorder_step_done(f.r, 1, 1, &sp, NULL, &e), ML_OK);
    store_detail *d = close_fixture(&f);
    assert_int_equal(d->runs[0].nsteps, 1);
    assert_int_equal(d->runs[0].steps[0].nsamples, 1200);
    assert_true(d->runs[0].steps[0].t0 >= 1.0); /* the retaken window */
    assert_false(d->runs[0].steps[0].has_result);
    store_detail_free(d);
}

static void test_abort_leaves_nothing(void **state)
{
    (void)state;
    fixture f;
    ml_err e = {0};
    open_fixture(&f, "abort.db", 0);
    assert_int_equal(recorder_begin_run(f.r, 1, &f.sp, "plan", &e), ML_OK);
    assert_int_equal(recorder_first_sample(f.r, 1, 1, 20.0, &e), ML_OK);
    feed(f.r, 0.0, 3000);
    assert_int_equal(ingest_flush(f.g, &e), ML_OK);
    assert_int_equal(recorder_abort(f.r, &e), ML_OK);
    assert_false(recorder_step_open(f.r));
    assert_int_equal(recorder_abort(f.r, &e), ML_OK); /* none open: nothing to do */
    store_detail *d = close_fixture(&f);
    assert_int_equal(d->nruns, 1);
    assert_int_equal(d->runs[0].nsteps, 0);
    store_detail_free(d);
}

static void test_renumbered_step_recorded_whole(void **state)
{
    (void)state;
    fixture f;
    ml_err e = {0};
    open_fixture(&f, "renumber.db", 0);
    assert_int_equal(recorder_begin_run(f.r, 1, &f.sp, "plan", &e), ML_OK);
    assert_int_equal(recorder_first_sample(f.r, 1, 1, 20.0, &e), ML_OK);
    feed(f.r, 0.0, 1000);
    sweep_setpoints sp = f.sp;
    sp.freq_hz = 25.0; /* not the streamed step's frequency */
    assert_int_equal(recorder_step_done(f.r, 1, 2, &sp, NULL, &e), ML_OK);
    store_detail *d = close_fixture(&f);
    assert_int_equal(d->runs[0].nsteps, 1);
    assert_int_equal(d->runs[0].steps[0].step_no, 2);
    assert_true(d->runs[0].steps[0].freq_hz == 25.0);
    assert_int_equal(d->runs[0].steps[0].nsamples, 1000);
    store_detail_free(d);
}

static void test_outside_run_memory_only(void **state)
{
    (void)state;
    fixture f;
    ml_err e = {0};
    open_fixture(&f, "norun.db", 0);
    assert_int_equal(recorder_first_sample(f.r, 0, 1, 20.0, &e), ML_OK);
    assert_false(recorder_step_open(f.r));
    feed(f.r, 0.0, 500);
    assert_int_equal(recorder_get_window(f.r).n, 500);
    assert_int_equal(recorder_step_done(f.r, 0, 1, &f.sp, NULL, &e), ML_OK);
    store_detail *d = close_fixture(&f);
    assert_int_equal(d->nruns, 0);
    store_detail_free(d);
}

static void test_accel_channel(void **state)
{
    (void)state;
    fixture f;
    ml_err e = {0};
    open_fixture(&f, "accel.db", 1);
    f.sp.test = TEST_PLUNGER;
    assert_int_equal(recorder_begin_run(f.r, 1, &f.sp, "plan", &e), ML_OK);
    assert_int_equal(recorder_first_sample(f.r, 1, 1, 20.0, &e), ML_OK);
    feed(f.r, 0.0, 1100);
    sweep_setpoints sp = f.sp;
    sp.freq_hz = 20.0;
    assert_int_equal(recorder_step_done(f.r, 1, 1, &sp, NULL, &e), ML_OK);
    store_detail_free(close_fixture(&f));
    store *st;
    dataset *ds = NULL;
    assert_int_equal(store_open(&st, f.path, STORE_READONLY, &e), ML_OK);
    assert_int_equal(store_load_session(st, f.sid, &ds, &e), ML_OK);
    store_close(st);
    assert_int_equal(ds->nextra, 1);
    const ds_step *s = &ds->runs[0].steps[0];
    assert_int_equal(s->n, 1100);
    assert_true(s->extra[0][0] == 100.0 && s->extra[0][1099] == 1199.0);
    ds_free(ds);
}

static void test_without_writer(void **state)
{
    (void)state;
    ml_err e = {0};
    recorder *r = recorder_new(NULL, &e);
    assert_non_null(r);
    sweep_setpoints sp = {.test = TEST_STIFFNESS, .bias_a = 1, .amp_mm = 0.05, .freq_hz = 20};
    assert_int_equal(recorder_begin_run(r, 1, &sp, "plan", &e), ML_OK);
    assert_int_equal(recorder_first_sample(r, 1, 1, 20.0, &e), ML_OK);
    assert_false(recorder_step_open(r));
    feed(r, 0.0, 40000); /* past the first allocation: the window grows */
    recorder_window w = recorder_get_window(r);
    assert_int_equal(w.n, 40000);
    assert_true(w.accel_ms2[39999] == 100.0 + 39999);
    assert_int_equal(recorder_step_done(r, 1, 1, &sp, NULL, &e), ML_OK);
    assert_int_equal(recorder_get_window(r).n, 0);
    recorder_free(r);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_streamed_window),         cmocka_unit_test(test_restart_keeps_last_copy),
        cmocka_unit_test(test_abort_leaves_nothing),    cmocka_unit_test(test_renumbered_step_recorded_whole),
        cmocka_unit_test(test_outside_run_memory_only), cmocka_unit_test(test_accel_channel),
        cmocka_unit_test(test_without_writer),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
