/*
 * test_script.c - the script language: every command parses into the op it
 * means, and every kind of bad line and every interlock is refused with
 * its own "NAME:LINE: what", before anything could move.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/script.h"

static sweep_interlock il;
static sweep_settings rest;

static int setup(void **st)
{
    (void)st;
    il = sweep_interlock_default();
    rest = sweep_settings_default(&il);
    return 0;
}

static ml_status parse(const char *text, sweep_program *p, script_diags *d, ml_err *e)
{
    return script_parse(text, "t.txt", &rest, &il, p, d, e);
}

/* The shared data's whole plan, as a script, with every extension. */
static void test_every_command(void **st)
{
    (void)st;
    const char *text = "# the shared data's plan\n"
                       "set settle 0.3\n"
                       "set dwell 0.4 6cycles\n"
                       "set limit force 400 stop   # N\n"
                       "set bias 1.0\n"
                       "set amp 0.25\n"
                       "sweep stiffness 5 80 16 log amps 0.05,0.25,0.5\n"
                       "set osc 0.2\n"
                       "sweep actuator 5 80 16 biases 0.5,1.0,1.5 oscs 0.2,0.4\n"
                       "sweep actuator at 10,20,40 lin\n"
                       "set test actuator\n"
                       "set freq 20\n"
                       "stream 0.5\n"
                       "wait 1.5\n"
                       "note  bias 1 A, 20 Hz: # not part of the note\n"
                       "set freq 0\n"
                       "set controller \"(s+90)^2/(s*(s+240))\"\n"
                       "tare\n"
                       "safe\n"
                       "\n";
    sweep_program p;
    ml_err e = {0};
    script_diags d = {0};
    ml_status stt = parse(text, &p, &d, &e);
    /* "sweep actuator at 10,20,40 lin": lin is not an axis keyword in the `at` form */
    assert_int_equal(stt, ML_EPARSE);
    assert_int_equal(d.n, 1);
    assert_int_equal(d.d[0].line, 10);
    assert_non_null(strstr(d.d[0].msg, "t.txt:10: unexpected 'lin'"));
    script_diags_free(&d);

    char fixed[2048];
    snprintf(fixed, sizeof fixed, "%s", text);
    char *lin = strstr(fixed, " lin\n");
    memmove(lin, lin + 4, strlen(lin + 4) + 1);
    assert_int_equal(parse(fixed, &p, NULL, &e), ML_OK);
    assert_int_equal(p.nops, 18);
    assert_true(p.rest_at_end);
    const sweep_op *o = p.ops;
    assert_true(o[0].kind == SWEEP_OP_SET && o[0].set.settle_s == 0.3);
    assert_true(o[1].set.dwell_s == 0.4 && o[1].set.dwell_cycles == 6);
    assert_int_equal(o[2].set.nlimits, 2);
    assert_true(o[2].set.limits[1].ch == SWEEP_CH_FORCE && o[2].set.limits[1].max_abs == 400 &&
                o[2].set.limits[1].action == SWEEP_LIM_STOP);
    assert_true(o[3].set.sp.bias_a == 1.0 && o[4].set.sp.amp_mm == 0.25);
    assert_true(o[5].kind == SWEEP_OP_SWEEP && o[5].plan.test == TEST_STIFFNESS && o[5].plan.nfreq == 16);
    assert_true(o[5].plan.freq_hz[0] == 5 && o[5].plan.freq_hz[15] == 80 && o[5].plan.namp == 3);
    assert_true(o[5].plan.amp_mm[2] == 0.5 && o[5].plan.nbias == 0);
    assert_int_equal(sweep_plan_runs(&o[7].plan), 6);
    assert_true(o[8].plan.nfreq == 3 && o[8].plan.freq_hz[2] == 40);
    assert_true(o[9].set.sp.test == TEST_ACTUATOR && o[10].set.sp.freq_hz == 20);
    assert_true(o[11].kind == SWEEP_OP_STREAM && o[11].seconds == 0.5);
    assert_true(o[12].kind == SWEEP_OP_WAIT && o[12].seconds == 1.5);
    assert_true(o[13].kind == SWEEP_OP_NOTE);
    assert_string_equal(o[13].text, "bias 1 A, 20 Hz:");
    assert_string_equal(o[15].set.sp.controller, "(s+90)^2/(s*(s+240))");
    assert_true(o[16].kind == SWEEP_OP_TARE);
    assert_int_equal(sweep_program_steps(&p), 3 * 16 + 6 * 16 + 3 + 1);
    sweep_settings fin = script_final_settings(&p, &rest);
    assert_true(fin.sp.bias_a == 0 && fin.settle_s == 0.3); /* safe zeroed the set-points */
    sweep_program_free(&p);
}

typedef struct bad_case {
    const char *line; /* preceded by "set bias 1\nset amp 0.1\n" (line 3) */
    ml_status code;
    const char *what; /* a fragment of the message */
} bad_case;

/* Every kind of bad line, refused with its line number and a reason. */
static void test_bad_lines(void **st)
{
    (void)st;
    static const bad_case cases[] = {
        {"frobnicate 3", ML_EPARSE, "unknown command 'frobnicate'"},
        {"set colour 3", ML_EPARSE, "unknown setting 'set colour'"},
        {"set bias", ML_EPARSE, "expected 'set bias A'"},
        {"set bias 1 2", ML_EPARSE, "expected 'set bias A'"},
        {"set bias 1.2.3", ML_EPARSE, "bias '1.2.3' is not a number"},
        {"set bias nan", ML_EPARSE, "not a number"},
        {"set bias 1e999", ML_EPARSE, "not a number"},
        {"set amp -0.1", ML_ERANGE, "negative"},
        {"set freq 20Hz", ML_EPARSE, "not a number"},
        {"sweep stiff 5 80 16", ML_EPARSE, "unknown test 'stiff'"},
        {"sweep passive 5 80 16", ML_EPARSE, "unknown test 'passive'"},
        {"sweep stiffness 5 80", ML_EPARSE, "expected 'sweep TEST"},
        {"sweep stiffness 5 80 16.5", ML_ERANGE, "whole number"},
        {"sweep stiffness 5 80 0", ML_ERANGE, "whole number"},
        {"sweep stiffness 0 80 16 log", ML_ERANGE, "positive ends"},
        {"sweep stiffness 5 80 16 cubic", ML_EPARSE, "unexpected 'cubic'"},
        /* found by fuzz_script: an explicit list could hold 0 Hz ("00"),
         * which the interlocks read as "no excitation" */
        {"sweep stiffness at 10,00", ML_ERANGE, "every frequency must be above 0"},
        {"sweep stiffness 5 80 16 amps", ML_EPARSE, "needs a comma-separated list"},
        {"sweep stiffness 5 80 16 amps 0.1,x", ML_EPARSE, "'x' is not a number"},
        {"sweep actuator 5 80 16", ML_ERANGE, "needs an oscillation amplitude"},
        {"sweep tuning 5 80 16", ML_EPARSE, "needs a controller"},
        {"wait", ML_EPARSE, "expected 'wait SECONDS'"},
        {"wait soon", ML_EPARSE, "not a number"},
        {"stream 0", ML_ERANGE, "positive"},
        {"note", ML_EPARSE, "expected 'note TEXT'"},
        {"set limit torque 3 stop", ML_EPARSE, "unknown limit channel"},
        {"set limit force 3 panic", ML_EPARSE, "unknown limit action"},
        {"set limit force -3 stop", ML_ERANGE, "positive"},
        {"set dwell 0 0cycles", ML_ERANGE, "zero records nothing"},
        {"set dwell 0.4 0.5 ", ML_EPARSE, "given twice"},
        {"set test passive", ML_EPARSE, "unknown test"},
        {"set controller \"(s+1\"", ML_EPARSE, "controller"},
        {"set controller \"s^2/(s+1)\"", ML_EPARSE, "improper"},
        {"set controller \"1/(s+1)", ML_EPARSE, "unterminated quote"},
        {"tare now", ML_EPARSE, "expected 'tare'"},
        {"hold", ML_EPARSE, "console command"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char text[512];
        snprintf(text, sizeof text, "set bias 1\nset amp 0.1\n%s\n", cases[i].line);
        sweep_program p;
        script_diags d = {0};
        ml_err e = {0};
        ml_status stt = parse(text, &p, &d, &e);
        if (stt != cases[i].code || d.n != 1 || !strstr(e.msg, cases[i].what) || !strstr(e.msg, "t.txt:3: "))
            fail_msg("case '%s': status %d (want %d), %zu diags, message '%s'", cases[i].line, stt, cases[i].code,
                     d.n, e.msg);
        assert_int_equal(p.nops, 0); /* nothing to run */
        script_diags_free(&d);
    }
}

/* Every interlock, in a set line and inside a sweep's combinations. */
static void test_interlocks_refused(void **st)
{
    (void)st;
    static const bad_case cases[] = {
        {"set osc 0.4", ML_EINTERLOCK, "not below the bias 0 A"}, /* osc before bias */
        {"set bias 1\nset osc 1", ML_EINTERLOCK, "not below the bias"},
        {"set bias 1.5\nset osc 0.6", ML_EINTERLOCK, "gap-closing"},
        {"set bias 2.7", ML_EINTERLOCK, "rating"},
        {"set amp 3", ML_EINTERLOCK, "stroke"},
        {"set freq 900", ML_EINTERLOCK, "range"},
        {"set bias 1\nset osc 0.2\nsweep actuator 5 80 4 biases 0.5,1.0,1.5 oscs 0.2,0.6", ML_EINTERLOCK,
         "bias 0.5 A, osc 0.6 A"},
        {"set bias 1\nset osc 0.2\nsweep actuator 5 300 4", ML_EINTERLOCK, "at 300 Hz"},
        {"set bias 1\nsweep stiffness 5 80 4 amps 0.5,2.5", ML_EINTERLOCK, "stroke"},
        /* tuning: |H| * amp is the oscillating current: H = 10 A/mm at 0.2 mm -> 2 A > bias */
        {"set bias 1\nset amp 0.2\nset controller \"10\"\nsweep tuning 5 80 4", ML_EINTERLOCK,
         "not below the bias"},
        {"set bias 1\nset osc 0.4\nset bias 0.3", ML_EINTERLOCK, "not below the bias 0.3 A"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        sweep_program p;
        script_diags d = {0};
        ml_err e = {0};
        ml_status stt = parse(cases[i].line, &p, &d, &e);
        int lines = 1;
        for (const char *c = cases[i].line; *c; c++)
            lines += *c == '\n';
        char where[32];
        snprintf(where, sizeof where, "t.txt:%d: ", lines);
        if (stt != cases[i].code || d.n != 1 || !strstr(e.msg, cases[i].what) || !strstr(e.msg, where))
            fail_msg("case '%s': status %d, %zu diags, message '%s'", cases[i].line, stt, d.n, e.msg);
        script_diags_free(&d);
    }
    /* the shared data's worst case (1.5 A + 0.4 A) passes, and a mild tuning law too */
    sweep_program p;
    assert_int_equal(parse("set bias 1\nset osc 0.2\nsweep actuator 5 80 16 biases 0.5,1,1.5 oscs 0.2,0.4\n"
                           "set amp 0.1\nset controller \"0.5\"\nsweep tuning 5 80 4\n",
                           &p, NULL, NULL),
                     ML_OK);
    sweep_program_free(&p);
}

/* Every bad line is reported, not only the first; a bad set line does not
 * cascade (the line after it is judged from the settings before it). */
static void test_all_bad_lines_reported(void **st)
{
    (void)st;
    sweep_program p;
    script_diags d = {0};
    ml_err e = {0};
    const char *text = "set bias one\nset bias 1\nfoo\nset osc 0.5\nset osc 1.5\nwait x\n";
    assert_int_equal(parse(text, &p, &d, &e), ML_EPARSE);
    assert_int_equal(d.n, 4);
    assert_int_equal(d.d[0].line, 1);
    assert_int_equal(d.d[1].line, 3);
    assert_int_equal(d.d[2].line, 5);
    assert_int_equal(d.d[2].code, ML_EINTERLOCK);
    assert_int_equal(d.d[3].line, 6);
    assert_non_null(strstr(e.msg, "t.txt:1: "));
    assert_non_null(strstr(e.msg, "\nt.txt:6: "));
    script_diags_free(&d);
    /* empty and comment-only scripts do nothing: refused */
    assert_int_equal(parse("# nothing\n\n", &p, NULL, &e), ML_EPARSE);
    assert_non_null(strstr(e.msg, "nothing to do"));
    assert_int_equal(parse("", &p, NULL, &e), ML_EPARSE);
}

/* The console's command line is the same grammar, starting from the
 * engine's present settings. */
static void test_console_line(void **st)
{
    (void)st;
    sweep_program p;
    ml_err e = {0};
    sweep_settings now = rest;
    now.sp.bias_a = 1.0;
    assert_int_equal(script_parse_line("set osc 0.4", &now, &il, &p, &e), ML_OK);
    assert_int_equal(p.nops, 1);
    assert_false(p.rest_at_end);
    sweep_program_free(&p);
    assert_int_equal(script_parse_line("set osc 1.4", &now, &il, &p, &e), ML_EINTERLOCK);
    assert_non_null(strstr(e.msg, "console:1: "));
}

/* The one command table: help lists every command, the parser knows each. */
static void test_help_table(void **st)
{
    (void)st;
    char buf[8192];
    int n = script_help(buf, sizeof buf);
    assert_true(n > 0 && (size_t)n < sizeof buf);
    for (size_t i = 0; i < script_ncommands; i++)
        assert_non_null(strstr(buf, script_commands[i].synopsis));
    char small[16];
    assert_int_equal(script_help(small, sizeof small), n); /* snprintf semantics */
    assert_true(strlen(small) < sizeof small);
}

/* docs/script.md lists every command of the table, synopsis verbatim (the
 * markdown's escaped bars aside), so the reference cannot drift from the
 * parser.  Run from the repository root, as make test does. */
static void test_docs_list_every_command(void **st)
{
    (void)st;
    FILE *f = fopen("docs/script.md", "rb");
    if (!f)
        skip(); /* not run from the repository root */
    static char doc[65536];
    size_t n = fread(doc, 1, sizeof doc - 1, f);
    fclose(f);
    doc[n] = 0;
    size_t w = 0;
    for (size_t i = 0; i < n; i++)
        if (!(doc[i] == '\\' && doc[i + 1] == '|'))
            doc[w++] = doc[i];
    doc[w] = 0;
    for (size_t i = 0; i < script_ncommands; i++) {
        char want[256];
        snprintf(want, sizeof want, "`%s`", script_commands[i].synopsis);
        if (!strstr(doc, want))
            fail_msg("docs/script.md does not list '%s'", script_commands[i].synopsis);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_command),
        cmocka_unit_test(test_bad_lines),
        cmocka_unit_test(test_interlocks_refused),
        cmocka_unit_test(test_all_bad_lines_reported),
        cmocka_unit_test(test_console_line),
        cmocka_unit_test(test_help_table),
        cmocka_unit_test(test_docs_list_every_command),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
