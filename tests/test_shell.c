/*
 * test_shell.c - the imperative shell against the built-in virtual rig
 * ("sim": the real protocol over a real pseudo-terminal) and a real SQLite
 * file: the console's path, one command line at a time; and the recording
 * it makes: a recorder SIGKILLed inside a step's window keeps that window
 * up to its last commit, a retaken window is stored once, a program stopped
 * inside a window leaves no partial step, and the rig's acceleration
 * channel is stored.
 */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>
#include <sqlite3.h>

#include "app/shell.h"
#include "core/diagnose.h"
#include "core/ueffs.h"
#include "db/store.h"

static char dbpath[256];

/* Poll until the program ends (or max_turns pass); returns the flags seen. */
static unsigned run_until_idle(shell *sh, int max_turns)
{
    unsigned all = 0;
    for (int i = 0; i < max_turns && shell_busy(sh); i++)
        all |= shell_poll(sh, 50, NULL, 0, NULL);
    return all;
}

/* Poll until every result has the step id the writer reports once it has
 * committed the step (a bounded number of turns, not a time limit). */
static void wait_step_ids(shell *sh, int max_turns)
{
    for (int i = 0; i < max_turns; i++) {
        size_t k = 0;
        while (k < shell_result_count(sh) && shell_result_at(sh, k)->step_id > 0)
            k++;
        if (k == shell_result_count(sh))
            return;
        shell_poll(sh, 50, NULL, 0, NULL);
    }
}

static shell *open_shell(void)
{
    shell_opts o = shell_opts_default();
    o.port = "sim";
    o.db_path = dbpath;
    ml_err e = {0};
    shell *sh = shell_new(&o, &e);
    if (!sh)
        fail_msg("shell_new: %s", e.msg);
    return sh;
}

/* One number from the store at path, read-only from a connection of its
 * own (as a second process reviewing would); -1 if it cannot be read yet. */
static int64_t query1(const char *path, const char *sql, int64_t arg)
{
    sqlite3 *db;
    sqlite3_stmt *q = NULL;
    int64_t v = -1;
    if (sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL) == SQLITE_OK) {
        sqlite3_busy_timeout(db, 2000);
        if (sqlite3_prepare_v2(db, sql, -1, &q, NULL) == SQLITE_OK) {
            if (sqlite3_bind_parameter_count(q) > 0)
                sqlite3_bind_int64(q, 1, arg);
            if (sqlite3_step(q) == SQLITE_ROW)
                v = sqlite3_column_int64(q, 0);
        }
        sqlite3_finalize(q);
    }
    sqlite3_close(db);
    return v;
}

/* Samples committed of steps begun but not ended (window times unset). */
#define OPEN_STEP_SAMPLES                                                                      \
    "SELECT coalesce(sum(samples.n), 0) FROM samples JOIN steps ON samples.step_id = steps.id" \
    " WHERE steps.t0 IS NULL"

static void sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

/* The step's samples are one gapless stretch of the rig's clock. */
static void assert_contiguous(const ds_step *p, double rate_hz)
{
    assert_true(rate_hz > 0);
    for (size_t m = 1; m < p->n; m++) {
        double dt = p->t[m] - p->t[m - 1];
        if (fabs(dt * rate_hz - 1) > 1e-6)
            fail_msg("step %d: samples %zu and %zu are %g s apart, not 1/%g s", p->step_no, m - 1, m, dt, rate_hz);
    }
}

/* The rig's acceleration is stored as the extra channel accel_ms2: real
 * numbers (sensor noise alone makes them vary); and its engine force as
 * fe_n after it (issue 24). */
static void assert_accel(const dataset *d, const ds_step *p)
{
    assert_int_equal(d->nextra, 2);
    assert_string_equal(d->extra_name[0], "accel_ms2");
    assert_string_equal(d->extra_name[1], "fe_n");
    assert_non_null(p->extra[0]);
    double lo = INFINITY, hi = -INFINITY;
    for (size_t m = 0; m < p->n; m++) {
        assert_true(isfinite(p->extra[0][m]));
        lo = fmin(lo, p->extra[0][m]);
        hi = fmax(hi, p->extra[0][m]);
    }
    assert_true(hi > lo);
}

static int setup(void **st)
{
    (void)st;
    snprintf(dbpath, sizeof dbpath, "/tmp/mountlab-test-shell-%d.db", (int)getpid());
    unlink(dbpath);
    return 0;
}

static int teardown(void **st)
{
    (void)st;
    static const char *const ends[] = {"", "-wal", "-shm", ".kill", ".kill-wal", ".kill-shm"};
    for (size_t k = 0; k < sizeof ends / sizeof *ends; k++) {
        char p[300];
        snprintf(p, sizeof p, "%s%s", dbpath, ends[k]);
        unlink(p);
    }
    return 0;
}

/* Console lines: set-points go through the interlocks, a sweep line runs
 * and measures what the model predicts; the session records it. */
static void test_console_lines(void **st)
{
    (void)st;
    shell *sh = open_shell();
    shell_status ss;
    shell_get_status(sh, &ss);
    assert_true(ss.link_up);
    assert_string_equal(ss.link_state, "up");
    assert_true(ss.rate_hz > 0);
    assert_true(ss.session_id > 0); /* the console's session opens at once */
    ml_err e = {0};
    assert_int_equal(shell_command(sh, "set osc 0.4", &e), ML_EINTERLOCK); /* bias still 0 */
    assert_non_null(strstr(e.msg, "console:1: "));
    assert_int_equal(shell_command(sh, "set bias 1", &e), ML_OK);
    run_until_idle(sh, 100);
    assert_int_equal(shell_command(sh, "set osc 0.2", &e), ML_OK);
    run_until_idle(sh, 100);
    assert_int_equal(shell_command(sh, "set settle 0.2", &e), ML_OK);
    run_until_idle(sh, 100);
    sweep_progress pr;
    shell_get_progress(sh, &pr);
    assert_true(pr.now.sp.bias_a == 1 && pr.now.sp.osc_a == 0.2 && pr.now.settle_s == 0.2);
    assert_int_equal(shell_command(sh, "set osc 1.1", &e), ML_EINTERLOCK);

    assert_int_equal(shell_command(sh, "sweep actuator at 20,40", &e), ML_OK);
    assert_true(shell_busy(sh));
    assert_int_equal(shell_command(sh, "set bias 0.5", &e), ML_EINVAL); /* busy */
    assert_int_equal(shell_command(sh, "note during the sweep", &e), ML_OK);
    unsigned f = run_until_idle(sh, 400);
    assert_true(f & SHELL_FINISHED);
    assert_false(f & SHELL_ABORTED);
    assert_true(f & SHELL_SAMPLES);
    assert_int_equal(shell_result_count(sh), 2);
    wait_step_ids(sh, 200);
    for (size_t i = 0; i < 2; i++) {
        const shell_result *r = shell_result_at(sh, i);
        assert_true(r->ok && r->step_id > 0 && r->nsamples > 1000);
        assert_true(r->resid < 5); /* eq. 4.24 within its noise: |m - p| / (sqrt2 se) ~ 1 */
        assert_true(fabs(cabs(r->model) - cabs(r->meas)) < 0.01 * cabs(r->model));
    }
    /* the scope ring holds the newest samples, in time order */
    sweep_sample sc[256];
    size_t n = shell_scope(sh, sc, 256);
    assert_int_equal(n, 256);
    for (size_t i = 1; i < n; i++)
        assert_true(sc[i].t > sc[i - 1].t);
    /* the console does not return the rig to rest after a line */
    shell_get_progress(sh, &pr);
    assert_true(pr.now.sp.bias_a == 1);
    int saw_note = 0;
    for (size_t i = 0; i < shell_event_count(sh); i++) {
        const shell_event *ev = shell_event_at(sh, i);
        saw_note |= ev && strstr(ev->text, "during the sweep") != NULL;
    }
    assert_true(saw_note);
    shell_free(sh);
}

/* Issue 15: the in-force snapshot is the rig's acknowledged set-points and
 * the program's position, not the engine's planned settings: during run 2
 * of a two-bias sweep it holds run 2's bias and the step's frequency while
 * the plan (progress.now) still holds the bias set before the sweep. */
static void test_in_force_snapshot(void **st)
{
    (void)st;
    shell *sh = open_shell();
    ml_err e = {0};
    shell_in_force f;
    assert_int_equal(shell_command(sh, "set bias 1", &e), ML_OK);
    run_until_idle(sh, 100);
    shell_get_in_force(sh, &f);
    assert_true(f.known);
    assert_true(f.sp.bias_a == 1);
    assert_int_equal(f.pending, 0);
    assert_true(f.il.coil_rating_a > 0 && f.il.gap_close_a > 0);
    assert_int_equal(shell_command(sh, "set osc 0.2", &e), ML_OK);
    run_until_idle(sh, 100);
    assert_int_equal(shell_command(sh, "sweep actuator at 20,30 biases 0.6,1.4", &e), ML_OK);
    int saw_run2 = 0;
    for (long i = 0; i < 2000000 && shell_busy(sh); i++) { /* a bound on turns: each may be short */
        shell_poll(sh, 50, NULL, 0, NULL);
        shell_get_in_force(sh, &f);
        if (!f.busy) /* it ended this turn */
            break;
        assert_int_equal(f.runs_total, 2);
        if (f.run_no == 2 && f.step_no >= 1 && f.pending == 0 && f.known) {
            assert_int_equal(f.steps_in_run, 2);
            assert_true(f.sp.bias_a == 1.4); /* acknowledged: run 2's bias */
            assert_true(f.sp.test == TEST_ACTUATOR);
            assert_true(f.sp.freq_hz == 20 || f.sp.freq_hz == 30);
            sweep_progress pr;
            shell_get_progress(sh, &pr);
            assert_true(pr.now.sp.bias_a == 1); /* the plan is unchanged */
            saw_run2 = 1;
        }
    }
    assert_false(shell_busy(sh));
    assert_true(saw_run2);
    shell_get_in_force(sh, &f);
    assert_int_equal(f.run_no, 0); /* no program: no position */
    shell_free(sh);
}

/* A model adopted while the console runs is the one the next steps are
 * predicted with (shell_set_model): with G_s 30% high the actuator points
 * stop agreeing, and back on the true model they agree again. */
static void test_adopted_model_used_at_once(void **st)
{
    (void)st;
    shell *sh = open_shell();
    ml_err e = {0};
    assert_int_equal(shell_command(sh, "set bias 1", &e), ML_OK);
    run_until_idle(sh, 100);
    assert_int_equal(shell_command(sh, "set osc 0.2", &e), ML_OK);
    run_until_idle(sh, 100);
    mount_params wrong = params_nominal();
    wrong.G_s *= 1.3;
    effect_set none = effects_none();
    shell_set_model(sh, &wrong, &none, 99);
    assert_int_equal(shell_command(sh, "sweep actuator at 20", &e), ML_OK);
    run_until_idle(sh, 400);
    size_t n = shell_result_count(sh);
    assert_true(n >= 1);
    const shell_result *r = shell_result_at(sh, n - 1);
    assert_true(r->ok && r->resid > 50);
    mount_params right = params_nominal();
    shell_set_model(sh, &right, &none, 100);
    assert_int_equal(shell_command(sh, "sweep actuator at 20", &e), ML_OK);
    run_until_idle(sh, 400);
    r = shell_result_at(sh, shell_result_count(sh) - 1);
    assert_true(r->ok && r->resid < 5);
    shell_free(sh);
}

/* Hold and resume from the console; stop ends the program with ML_ECANCEL. */
static void test_hold_resume_stop(void **st)
{
    (void)st;
    shell *sh = open_shell();
    ml_err e = {0};
    assert_int_equal(shell_load_script(sh,
                                       "set bias 1\nset osc 0.2\nset settle 0.1\nset dwell 0.3\n"
                                       "sweep actuator at 30,60\n",
                                       "hold.txt", &e),
                     ML_OK);
    for (int i = 0; i < 10; i++)
        shell_poll(sh, 50, NULL, 0, NULL);
    assert_int_equal(shell_command(sh, "hold", &e), ML_OK);
    sweep_progress pr;
    shell_get_progress(sh, &pr);
    assert_int_equal(pr.state, SWEEP_HELD);
    for (int i = 0; i < 5; i++)
        shell_poll(sh, 50, NULL, 0, NULL);
    shell_get_progress(sh, &pr);
    assert_int_equal(pr.state, SWEEP_HELD);
    assert_int_equal(shell_command(sh, "resume", &e), ML_OK);
    unsigned f = run_until_idle(sh, 400);
    assert_true(f & SHELL_FINISHED);
    assert_int_equal(shell_program_status(sh, NULL), ML_OK);
    assert_int_equal(shell_result_count(sh), 2);
    assert_true(shell_result_at(sh, 0)->resid < 5);

    /* the script ended at rest: an actuator sweep now needs its own set-points */
    assert_int_equal(shell_command(sh, "sweep actuator at 30,60", &e), ML_ERANGE);
    assert_int_equal(shell_command(sh, "sweep actuator at 30,60 biases 1 oscs 0.2", &e), ML_OK);
    for (int i = 0; i < 4; i++)
        shell_poll(sh, 50, NULL, 0, NULL);
    assert_int_equal(shell_command(sh, "stop", &e), ML_OK);
    f = run_until_idle(sh, 100);
    assert_true(f & SHELL_ABORTED);
    assert_int_equal(shell_program_status(sh, &e), ML_ECANCEL);
    shell_free(sh);
}

/* Scenario: the recording process is SIGKILLed in the middle of a step's
 * window (the second of two, 1.5 s each).  Reopened: the file is sound, the
 * first step is whole with its result, and the interrupted step holds at
 * least every sample a reader had seen committed before the kill, as one
 * gapless stretch from chunk 0 - the window up to the last commit, not
 * nothing as when windows were written only once complete. */
static void test_sigkill_mid_step(void **st)
{
    (void)st;
    char path[300];
    snprintf(path, sizeof path, "%s.kill", dbpath);
    unlink(path);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        shell_opts o = shell_opts_default();
        o.port = "sim";
        o.db_path = path;
        ml_err e = {0};
        shell *sh = shell_new(&o, &e);
        if (!sh || shell_load_script(sh,
                                     "set bias 1\nset osc 0.2\nset settle 0.1\nset dwell 1.5\n"
                                     "sweep actuator at 40,20\n",
                                     "kill.txt", &e) != ML_OK)
            _exit(3);
        alarm(30); /* should the parent not kill it */
        while (shell_busy(sh))
            shell_poll(sh, 50, NULL, 0, NULL);
        _exit(4); /* never reached in time: the parent kills it first */
    }
    int64_t seen = 0;
    for (int i = 0; i < 1500; i++) { /* 15 s at most */
        if (query1(path, "SELECT count(*) FROM steps WHERE t0 IS NOT NULL", 0) >= 1 &&
            (seen = query1(path, OPEN_STEP_SAMPLES, 0)) >= 2000)
            break;
        int status;
        if (waitpid(pid, &status, WNOHANG) == pid)
            fail_msg("the recorder ended by itself (status %d) before a step was half recorded", status);
        sleep_ms(10);
    }
    kill(pid, SIGKILL);
    int status;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    assert_true(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
    if (seen < 2000)
        fail_msg("never saw a step half recorded (%lld samples)", (long long)seen);

    sqlite3 *db;
    sqlite3_stmt *q;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    assert_int_equal(sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &q, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_ROW);
    assert_string_equal((const char *)sqlite3_column_text(q, 0), "ok");
    sqlite3_finalize(q);
    sqlite3_close(db);

    int64_t open_id = query1(path, "SELECT id FROM steps WHERE t0 IS NULL", 0);
    assert_true(open_id > 0);
    assert_int_equal(query1(path, "SELECT count(*) FROM steps", 0), 2);
    /* its chunks are 0..k-1, none missing */
    assert_int_equal(query1(path, "SELECT max(seq) + 1 - count(*) FROM samples WHERE step_id = ?1", open_id), 0);
    assert_int_equal(query1(path, "SELECT count(*) FROM results", 0), 1);

    store *sto;
    ml_err e = {0};
    assert_int_equal(store_open(&sto, path, 0, &e), ML_OK);
    dataset *d;
    assert_int_equal(store_load_session(sto, 1, &d, &e), ML_OK);
    assert_int_equal(d->nruns, 1);
    assert_int_equal(d->runs[0].nsteps, 2);
    const ds_step *whole = &d->runs[0].steps[0], *cut = &d->runs[0].steps[1];
    assert_true(whole->freq_hz == 40 && cut->freq_hz == 20);
    assert_true(fabs(whole->n / d->sample_rate_hz - 1.5) < 0.01); /* the whole window */
    assert_contiguous(whole, d->sample_rate_hz);
    assert_true(cut->n >= (size_t)seen);
    assert_true(cut->n < whole->n); /* cut short */
    assert_true(cut->t[0] > whole->t[whole->n - 1]);
    assert_contiguous(cut, d->sample_rate_hz);
    assert_accel(d, cut);
    ds_free(d);
    store_close(sto);
}

/* Scenario: a hold in the middle of a window whose first part is already
 * committed, then resume: the window is recorded again from its start and
 * the store keeps exactly one copy of the step - the retaken window, as
 * analysed, with the acceleration channel - and nothing of the first. */
static void test_retake_one_copy(void **st)
{
    (void)st;
    shell *sh = open_shell();
    shell_status ss;
    shell_get_status(sh, &ss);
    int64_t sid = ss.session_id;
    ml_err e = {0};
    assert_int_equal(shell_load_script(sh,
                                       "set bias 1\nset osc 0.2\nset settle 0.1\nset dwell 1\n"
                                       "sweep actuator at 30\n",
                                       "retake.txt", &e),
                     ML_OK);
    int64_t part = 0;
    for (int i = 0; i < 400 && part < 1000; i++) {
        shell_poll(sh, 20, NULL, 0, NULL);
        part = query1(dbpath, OPEN_STEP_SAMPLES, 0);
    }
    assert_true(part >= 1000);
    sweep_progress pr;
    shell_get_progress(sh, &pr);
    assert_int_equal(pr.state, SWEEP_RECORD); /* still inside the window */
    assert_int_equal(pr.steps_done, 0);
    /* the last sample of the first try, as committed */
    store *rv;
    assert_int_equal(store_open(&rv, dbpath, STORE_READONLY, &e), ML_OK);
    dataset *d;
    assert_int_equal(store_load_session(rv, sid, &d, &e), ML_OK);
    assert_int_equal(d->nruns, 1);
    assert_int_equal(d->runs[0].nsteps, 1);
    assert_true(d->runs[0].steps[0].n >= 1000);
    double first_try_end = d->runs[0].steps[0].t[d->runs[0].steps[0].n - 1];
    ds_free(d);

    shell_hold(sh);
    for (int i = 0; i < 4; i++)
        shell_poll(sh, 50, NULL, 0, NULL);
    shell_resume(sh);
    unsigned f = run_until_idle(sh, 400);
    assert_true(f & SHELL_FINISHED);
    assert_int_equal(shell_program_status(sh, NULL), ML_OK);
    assert_int_equal(shell_result_count(sh), 1);
    wait_step_ids(sh, 200);
    const shell_result *r = shell_result_at(sh, 0);
    assert_true(r->ok && r->step_id > 0);
    size_t nsamples = r->nsamples;
    long long step_id = r->step_id;
    shell_free(sh); /* the writer commits all and stops */

    assert_int_equal(query1(dbpath,
                            "SELECT count(*) FROM steps JOIN runs ON steps.run_id = runs.id"
                            " WHERE runs.session_id = ?1",
                            sid),
                     1);
    assert_int_equal(query1(dbpath, "SELECT sum(n) FROM samples WHERE step_id = ?1", step_id), (int64_t)nsamples);
    assert_int_equal(query1(dbpath, "SELECT count(*) FROM samples WHERE step_id NOT IN (SELECT id FROM steps)", 0),
                     0);
    assert_int_equal(store_load_session(rv, sid, &d, &e), ML_OK);
    const ds_step *p = &d->runs[0].steps[0];
    assert_int_equal(p->n, nsamples);
    assert_true(p->t[0] > first_try_end); /* the retaken window, begun after the hold */
    assert_contiguous(p, d->sample_rate_hz);
    assert_accel(d, p);
    ds_free(d);
    store_detail *det;
    assert_int_equal(store_get_detail(rv, sid, &det, &e), ML_OK);
    assert_int_equal(det->runs[0].steps[0].has_result, 1);
    store_detail_free(det);
    store_close(rv);
}

/* Scenario: a program stopped inside a window: the incomplete window is
 * dropped from the store as it was from the analysis (no step is left
 * begun and never ended). */
static void test_stop_mid_window(void **st)
{
    (void)st;
    shell *sh = open_shell();
    shell_status ss;
    shell_get_status(sh, &ss);
    int64_t sid = ss.session_id;
    ml_err e = {0};
    assert_int_equal(shell_load_script(sh,
                                       "set bias 1\nset osc 0.2\nset settle 0.1\nset dwell 1\n"
                                       "sweep actuator at 30,60\n",
                                       "stop.txt", &e),
                     ML_OK);
    int64_t part = 0;
    for (int i = 0; i < 400 && part < 500; i++) {
        shell_poll(sh, 20, NULL, 0, NULL);
        part = query1(dbpath, OPEN_STEP_SAMPLES, 0);
    }
    assert_true(part >= 500);
    shell_stop(sh);
    unsigned f = run_until_idle(sh, 100);
    assert_true(f & SHELL_ABORTED);
    assert_int_equal(shell_result_count(sh), 0);
    shell_free(sh);
    assert_int_equal(query1(dbpath,
                            "SELECT count(*) FROM steps JOIN runs ON steps.run_id = runs.id"
                            " WHERE runs.session_id = ?1",
                            sid),
                     0);
    assert_int_equal(query1(dbpath, OPEN_STEP_SAMPLES, 0), 0);
}

/* A refused script sends nothing and starts nothing. */
static void test_refused_script(void **st)
{
    (void)st;
    shell *sh = open_shell();
    ml_err e = {0};
    assert_int_equal(shell_load_script(sh, "set bias 1\nset osc 1\n", "bad.txt", &e), ML_EINTERLOCK);
    assert_non_null(strstr(e.msg, "bad.txt:2: "));
    assert_false(shell_busy(sh));
    assert_int_equal(shell_result_count(sh), 0);
    shell_free(sh);
}

/* Poll until the writer has answered `want` of the views' requests in all
 * (a bounded number of turns); returns the answer record. */
static shell_write wait_writes(shell *sh, unsigned long long want, int max_turns)
{
    shell_write w;
    shell_get_write(sh, &w);
    for (int i = 0; i < max_turns && w.done + w.failed < want; i++) {
        shell_poll(sh, 20, NULL, 0, NULL);
        shell_get_write(sh, &w);
    }
    return w;
}

static double mono_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* Scenario (issue 13): a note typed in the console is committed by the
 * writer thread, not by the loop.  Structurally: while another connection
 * holds the store's write lock, the loop keeps turning and every note is
 * queued at once (a note written on the loop would wait on that lock for
 * the store's busy timeout and fail); the writer commits them once the lock
 * is gone, and answers each.  Then notes are added every 20th turn while a
 * stiffness sweep records from the rig at 10 kS/s: all are stored, none
 * disturbs the recording; the loop's longest turn is reported (the figure
 * with a bound is `mountlab bench`'s loop_max_ms; nothing is timed here). */
static void test_notes_off_the_loop(void **st)
{
    (void)st;
    shell *sh = open_shell();
    ml_err e = {0};
    shell_status ss;
    shell_get_status(sh, &ss);
    assert_true(ss.rate_hz == 10000);
    sqlite3 *lock;
    assert_int_equal(sqlite3_open(dbpath, &lock), SQLITE_OK);
    sqlite3_busy_timeout(lock, 10000);
    assert_int_equal(sqlite3_exec(lock, "BEGIN IMMEDIATE", NULL, NULL, NULL), SQLITE_OK);
    for (int i = 0; i < 5; i++) {
        char note[32];
        snprintf(note, sizeof note, "locked note %d", i);
        assert_int_equal(shell_add_note(sh, 0, note, &e), ML_OK);
        shell_poll(sh, 10, NULL, 0, NULL);
    }
    shell_write w;
    shell_get_write(sh, &w);
    assert_int_equal(w.done, 0); /* nothing can be committed yet */
    assert_int_equal(sqlite3_exec(lock, "COMMIT", NULL, NULL, NULL), SQLITE_OK);
    sqlite3_close(lock);
    w = wait_writes(sh, 5, 500);
    assert_int_equal(w.done, 5);
    assert_int_equal(w.kind, SHELL_WRITE_NOTE);
    assert_int_equal(w.session, ss.session_id);

    assert_int_equal(shell_command(sh, "set amp 0.5", &e), ML_OK);
    run_until_idle(sh, 100);
    assert_int_equal(shell_command(sh, "sweep stiffness 10 40 3 log", &e), ML_OK);
    double worst = 0;
    unsigned long long notes = 0;
    for (long turn = 1; shell_busy(sh) && turn < 200000; turn++) {
        double t0 = mono_s();
        shell_poll(sh, 1, NULL, 0, NULL);
        if (turn % 20 == 0) {
            char note[32];
            snprintf(note, sizeof note, "sweep note %ld", turn / 20);
            assert_int_equal(shell_add_note(sh, 0, note, &e), ML_OK);
            notes++;
        }
        worst = fmax(worst, mono_s() - t0);
    }
    assert_int_equal(shell_program_status(sh, NULL), ML_OK);
    assert_int_equal(shell_result_count(sh), 3);
    assert_true(notes > 10);
    w = wait_writes(sh, 5 + notes, 500);
    assert_int_equal(w.done, 5 + notes);
    assert_int_equal(w.failed, 0);
    print_message("loop_max_ms %.2f over a 10 kS/s sweep with %llu notes (not asserted)\n", worst * 1e3, notes);
    long long sid = ss.session_id;
    shell_free(sh);
    assert_int_equal(query1(dbpath, "SELECT count(*) FROM events WHERE kind = 'note' AND session_id = ?1", sid),
                     (int64_t)(5 + notes));
    assert_int_equal(query1(dbpath,
                            "SELECT count(*) FROM steps JOIN runs ON steps.run_id = runs.id"
                            " WHERE runs.session_id = ?1 AND steps.t0 IS NOT NULL",
                            sid),
                     3);
}

/* Scenario: adopting a diagnosis goes ui -> app -> db: the shell makes the
 * extended model (core/diagnose), queues it, and once the writer has stored
 * and adopted it predicts with it; the store's adopted model is it, with
 * the model in force as parent.  Nothing to adopt is refused, and so is an
 * unexplained verdict (issue 22: the shell refused it only through its
 * callers, the console; its extended model explains nothing). */
static void test_adopt_through_the_writer(void **st)
{
    (void)st;
    shell *sh = open_shell();
    ml_err e = {0};
    shell_status ss;
    shell_get_status(sh, &ss);
    long long before = -1;
    shell_get_model(sh, NULL, NULL, &before);
    diag_report r;
    memset(&r, 0, sizeof r);
    r.verdict = DIAG_NONE;
    assert_int_equal(shell_adopt_diagnosis(sh, &r, ss.session_id, &e), ML_EINVAL);
    r.p_before = r.p_after = params_nominal();
    r.p_after.G_s *= 1.2;
    r.eff_before = r.eff_after = effects_none();
    r.verdict = DIAG_UNEXPLAINED;
    e = (ml_err){0};
    assert_int_equal(shell_adopt_diagnosis(sh, &r, ss.session_id, &e), ML_EINVAL);
    assert_non_null(strstr(e.msg, "unexplained"));
    long long still = -1;
    shell_get_model(sh, NULL, NULL, &still);
    assert_int_equal(still, before);
    r.verdict = DIAG_REFIT;
    assert_int_equal(shell_adopt_diagnosis(sh, &r, ss.session_id, &e), ML_OK);
    assert_int_equal(shell_adopt_diagnosis(sh, &r, ss.session_id, &e), ML_EINVAL); /* one at a time */
    shell_write w = wait_writes(sh, 1, 500);
    assert_int_equal(w.kind, SHELL_WRITE_MODEL);
    assert_int_equal(w.status, ML_OK);
    assert_true(w.id > 0);
    mount_params p;
    long long id = 0;
    shell_get_model(sh, &p, NULL, &id);
    assert_int_equal(id, w.id);
    assert_true(p.G_s == r.p_after.G_s);
    shell_free(sh);
    assert_int_equal(query1(dbpath, "SELECT id FROM models WHERE adopted = 1", 0), w.id);
    assert_int_equal(query1(dbpath, "SELECT coalesce(parent_id, 0) FROM models WHERE id = ?1", w.id), before);
}

/* Issue 21: a verdict naming a written effect, adopted through the shell
 * (the console's `:effect FILE`, then `a`), is stored with the file's text
 * and is in the prediction beside each live point: the virtual rig has no
 * hardening rubber, so with k3 = 200 N/mm^3 in force (3/4 k3 X^2 = 37.5
 * N/mm at 0.5 mm, a fifth of K_r) the stiffness point at 20 Hz stops
 * agreeing, and the model's value there is the nominal one plus about that
 * (the closed forms alone would leave the nominal one). */
static void test_adopted_written_effect_predicted(void **st)
{
    (void)st;
    static const char text[] = "effect cubic_rubber\nparam k3 N/mm^3 range 0.01 1000 start 1 log\n"
                               "rubber += k3*x_e^3\n";
    ueffs keep = {0}; /* the console's keeper: outlives the shell */
    diag_report r;
    memset(&r, 0, sizeof r);
    r.verdict = DIAG_EFFECT;
    r.p_before = r.p_after = params_nominal();
    r.eff_before = effects_none();
    int id = -1;
    ml_err e = {0};
    assert_int_equal(ueffs_add_text(&keep, "cubic.eff", text, strlen(text), &r.eff_before, &id, &e), ML_OK);
    r.eff_after = r.eff_before;
    effects_enable(&r.eff_after, (effect_id)id);
    r.eff_after.v[id][0] = 200;
    r.neffects = 1;
    r.effects[0].id = (effect_id)id;
    r.effects[0].v[0] = 200;

    shell *sh = open_shell();
    shell_status ss;
    shell_get_status(sh, &ss);
    assert_int_equal(shell_command(sh, "set amp 0.5", &e), ML_OK);
    run_until_idle(sh, 100);
    assert_int_equal(shell_command(sh, "sweep stiffness at 20", &e), ML_OK);
    run_until_idle(sh, 400);
    const shell_result *r0 = shell_result_at(sh, shell_result_count(sh) - 1);
    assert_true(r0 && r0->ok && r0->resid < 5); /* nominal model, nominal rig */
    double nominal = cabs(r0->model);

    assert_int_equal(shell_adopt_diagnosis(sh, &r, ss.session_id, &e), ML_OK);
    shell_write w = wait_writes(sh, 1, 500);
    assert_int_equal(w.kind, SHELL_WRITE_MODEL);
    assert_int_equal(w.status, ML_OK);
    assert_int_equal(shell_command(sh, "sweep stiffness at 20", &e), ML_OK);
    run_until_idle(sh, 400);
    const shell_result *r1 = shell_result_at(sh, shell_result_count(sh) - 1);
    assert_true(r1 && r1->ok);
    assert_true(r1->resid > 50);
    double added = cabs(r1->model) - nominal;
    if (!(added > 0.7 * 37.5 && added < 1.3 * 37.5))
        fail_msg("the written effect adds %g N/mm to the prediction, expected about 37.5", added);
    shell_free(sh);
    ueffs_free(&keep);
    assert_int_equal(query1(dbpath,
                            "SELECT count(*) FROM model_effects WHERE model_id = ?1 AND name = 'cubic_rubber'"
                            " AND text LIKE '%k3*x_e^3%'",
                            w.id),
                     1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_console_lines),
        cmocka_unit_test(test_in_force_snapshot),
        cmocka_unit_test(test_hold_resume_stop),
        cmocka_unit_test(test_adopted_model_used_at_once),
        cmocka_unit_test(test_refused_script),
        cmocka_unit_test(test_sigkill_mid_step),
        cmocka_unit_test(test_retake_one_copy),
        cmocka_unit_test(test_stop_mid_window),
        cmocka_unit_test(test_notes_off_the_loop),
        cmocka_unit_test(test_adopt_through_the_writer),
        cmocka_unit_test(test_adopted_written_effect_predicted),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
