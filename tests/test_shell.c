/*
 * test_shell.c - the imperative shell against the built-in virtual rig
 * ("sim": the real protocol over a real pseudo-terminal) and a real SQLite
 * file: the console's path, one command line at a time.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "ui/shell.h"

static char dbpath[256];

/* Poll until the program ends (or max_turns pass); returns the flags seen. */
static unsigned run_until_idle(shell *sh, int max_turns)
{
    unsigned all = 0;
    for (int i = 0; i < max_turns && shell_busy(sh); i++)
        all |= shell_poll(sh, 50, NULL, 0, NULL);
    return all;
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
    char p[300];
    unlink(dbpath);
    snprintf(p, sizeof p, "%s-wal", dbpath);
    unlink(p);
    snprintf(p, sizeof p, "%s-shm", dbpath);
    unlink(p);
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

/* Hold and resume from the console; stop ends the program with ML_ECANCEL. */
static void test_hold_resume_stop(void **st)
{
    (void)st;
    shell *sh = open_shell();
    ml_err e = {0};
    assert_int_equal(shell_load_script(sh, "set bias 1\nset osc 0.2\nset settle 0.1\nset dwell 0.3\n"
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

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_console_lines),
        cmocka_unit_test(test_hold_resume_stop),
        cmocka_unit_test(test_refused_script),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
