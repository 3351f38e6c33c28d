/*
 * test_console_keys.c - the console's key table (ui/console_keys.c) is the
 * dispatcher, the help page's source and what this test reads (issue 15,
 * STYLE rule 11).  A real console state over a real shell on the built-in
 * virtual rig (no terminal, no store), driven through console_key_dispatch:
 *   - every key of every row reaches that row in its context (no row is
 *     shadowed by another, nothing is special-cased around the table);
 *   - the help lists exactly the table, row for row;
 *   - each row does what its help text says (checked on the console state
 *     and on the shell: the page, the fields, the scope, what was sent);
 *   - while a value is typed, every printable key that is not part of a
 *     number is swallowed: no page switch, no command, the field unchanged
 *     (issue 15: `1` switched to the live page and `set bias .5` was sent).
 * And the command line's words (ui/console_words.c) the same way: the help
 * lists the table, the table runs them, anything else is a script line;
 * `:effect FILE` (issue 21) keeps a good file and refuses a bad one with
 * its FILE:LINE:COL, leaving the files in use as they were.  The next
 * experiment (issue 23): `n` and `:next` hand the proposal to the shell and
 * show its refusal, `:design BUDGET` checks its number, and the before and
 * after of a diagnosis are worded goal by goal.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "app/shell.h"
#include "ui/console_state.h"
#include "ui/tui.h"
#include "tests/helpers/test_tmpdir.h"

static console con;

static int setup(void **state)
{
    (void)state;
    if (test_tmpdir_setup("test_console_keys") != 0)
        return -1;
    console_init(&con);
    shell_opts o = shell_opts_default();
    o.port = "sim";
    ml_err e = {0};
    con.sh = shell_new(&o, &e);
    assert_non_null(con.sh);
    shell_status st = {0};
    for (int i = 0; i < 600 && !st.link_up; i++) { /* a bound on turns, not a timed assertion */
        shell_poll(con.sh, 50, NULL, 0, &e);
        shell_get_status(con.sh, &st);
    }
    assert_true(st.link_up);
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    shell_free(con.sh);
    con.sh = NULL;
    ueffs_free(&con.diag.written); /* after shell_free, as console_main does */
    return test_tmpdir_teardown();
}

/* Back to the live page with nothing modal open. */
static void neutral(console *c, int page)
{
    shell *sh = c->sh;
    c->confirm_quit = c->diag.confirm_adopt = 0;
    c->cl.on = c->cl.note = 0;
    c->help.on = 0;
    c->live.ctl.editing = 0;
    c->live.ctl.edit[0] = 0;
    c->review.view.searching = 0;
    c->page = page;
    c->quit = 0;
    c->sh = sh;
}

/* Put c in the context ctx (a page for the page and chart contexts). */
static void enter_ctx(console *c, console_ctx ctx, int page)
{
    neutral(c, page);
    switch (ctx) {
    case CONSOLE_CTX_CONFIRM:
        c->confirm_quit = 1;
        break;
    case CONSOLE_CTX_CMDLINE:
        c->cl.on = 1;
        break;
    case CONSOLE_CTX_HELP:
        c->help.on = 1;
        break;
    case CONSOLE_CTX_ENTRY:
        c->page = PAGE_LIVE;
        c->live.ctl.editing = 1;
        break;
    case CONSOLE_CTX_SEARCH:
        c->page = PAGE_REVIEW;
        c->review.view.searching = 1;
        break;
    default:
        break;
    }
}

/* The keys a row names, concretely (a catch-all: a key no other row takes). */
static int row_keys(const console_key *r, int *out, int cap)
{
    int n = 0;
    for (const char *p = r->chars; p && *p && n < cap; p++)
        out[n++] = (unsigned char)*p;
    for (int i = 0; i < 3 && r->code[i] && n < cap; i++)
        out[n++] = r->code[i] == CONSOLE_KEY_ANY ? 0x7f00 : r->code[i];
    return n;
}

/* Every key of every row runs that row in some page of its context. */
static void test_every_row_reachable(void **state)
{
    (void)state;
    for (size_t i = 0; i < console_nkeys; i++) {
        const console_key *r = &console_keys[i];
        int keys[32];
        int nk = row_keys(r, keys, 32);
        assert_true(nk > 0);
        assert_non_null(r->fn);
        assert_non_null(r->label);
        assert_non_null(r->what);
        for (int j = 0; j < nk; j++) {
            int found = 0;
            for (int page = 0; page < 3 && !found; page++) {
                enter_ctx(&con, r->ctx, page);
                found = console_key_find(&con, keys[j]) == r;
            }
            if (!found)
                fail_msg("row %zu (%s, %s) is shadowed for key %d", i, r->label, console_ctx_name(r->ctx),
                         keys[j]);
        }
    }
}

/* The help page's lines are the table's rows, in order. */
static void test_help_is_the_table(void **state)
{
    (void)state;
    view_key vk[256];
    size_t n = console_keys_help(vk, 256);
    assert_int_equal(n, console_nkeys);
    for (size_t i = 0; i < n; i++) {
        assert_string_equal(vk[i].keys, console_keys[i].label);
        assert_string_equal(vk[i].what, console_keys[i].what);
        assert_string_equal(vk[i].where, console_ctx_name(console_keys[i].ctx));
    }
}

/* The command line's words are their table: each one with a synopsis is a
 * help line, each runs its row, and a line that is no word goes on to the
 * shell (console_word_run says 0). */
static void test_words_are_the_table(void **state)
{
    (void)state;
    char lines[64][160];
    size_t n = console_words_help(lines, 64), k = 0;
    for (size_t i = 0; i < console_nwords; i++) {
        assert_non_null(console_words[i].fn);
        if (!console_words[i].usage)
            continue;
        assert_true(k < n);
        assert_non_null(strstr(lines[k], console_words[i].usage));
        assert_non_null(strstr(lines[k], console_words[i].what));
        k++;
    }
    assert_int_equal(k, n);
    neutral(&con, PAGE_LIVE);
    assert_int_equal(console_word_run(&con, "review"), 1);
    assert_int_equal(con.page, PAGE_REVIEW);
    assert_int_equal(console_word_run(&con, "  diag  "), 1);
    assert_int_equal(con.page, PAGE_DIAG);
    assert_int_equal(console_word_run(&con, "live"), 1);
    assert_int_equal(con.page, PAGE_LIVE);
    assert_int_equal(console_word_run(&con, "liveX"), 0); /* a prefix is not the word */
    assert_int_equal(console_word_run(&con, "set bias 1"), 0);
    assert_int_equal(console_word_run(&con, ""), 1); /* nothing to do */
}

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

/* `:effect FILE` (issue 21): from any page it switches to the diagnosis; a
 * good file is in use (a diagnosis is asked for: here, with no session,
 * refused in words), a bad one is refused with its FILE:LINE:COL and
 * changes nothing, the same effect again replaces it, `-` forgets. */
static void test_effect_word(void **state)
{
    (void)state;
    char good[4096], bad[4096], word[4200];
    snprintf(good, sizeof good, "%s", test_tmpdir_path("cubic.eff"));
    snprintf(bad, sizeof bad, "%s", test_tmpdir_path("bad.eff"));
    write_file(good, "effect cubic_rubber\nparam k3 N/mm^3 range 0.01 1000 start 1 log\nrubber += k3*x_e^3\n");
    write_file(bad, "effect bad_one\nparam k3 N/mm^3 range 0.01 1000 start 1 log\nrubber += k3*(x_e\n");
    neutral(&con, PAGE_LIVE);
    snprintf(word, sizeof word, "effect %s", good);
    assert_int_equal(console_word_run(&con, word), 1);
    assert_int_equal(con.page, PAGE_DIAG);
    assert_int_equal(con.diag.nfiles, 1);
    assert_non_null(strstr(con.msg, "no session to diagnose")); /* no store, nothing recorded */
    assert_false(con.diag.job.running);

    snprintf(word, sizeof word, "effect %s", bad);
    assert_int_equal(console_word_run(&con, word), 1);
    assert_int_equal(con.diag.nfiles, 1);
    char want[4200];
    snprintf(want, sizeof want, "effect refused: %s:3:", bad);
    assert_non_null(strstr(con.msg, want));
    assert_int_equal(con.msg_role, TUI_ERR);

    snprintf(word, sizeof word, "effect %s", good); /* the file edited, loaded again */
    assert_int_equal(console_word_run(&con, word), 1);
    assert_int_equal(con.diag.nfiles, 1);
    assert_int_equal(console_word_run(&con, "effect"), 1);
    assert_non_null(strstr(con.msg, "effect files tried: cubic_rubber"));
    assert_int_equal(console_word_run(&con, "effect -"), 1);
    assert_int_equal(con.diag.nfiles, 0);
    assert_int_equal(console_word_run(&con, "effect"), 1);
    assert_non_null(strstr(con.msg, "no file loaded"));
    neutral(&con, PAGE_LIVE);
}

/* The next experiment (issue 23), the keys' and words' side: `n` on the
 * diagnosis page with nothing proposed says so; with a proposal it asks the
 * shell to run it appended to the diagnosed session, and the shell's
 * refusal (here: no store) is shown whole, nothing moves and the page stays
 * as it was; a proposal refused by core/nextexp says why; while it runs `n`
 * says so; `:design BUDGET` checks its number and keeps it. */
static void test_next_key(void **state)
{
    (void)state;
    console *c = &con;
    console_next *x = &c->diag.next;
    neutral(c, PAGE_DIAG);
    assert_true(x->budget_s == NX_BUDGET_S);
    const console_key *r = console_key_dispatch(c, 'n');
    assert_non_null(r);
    assert_int_equal(r->ctx, CONSOLE_CTX_DIAG);
    assert_non_null(strstr(c->msg, "no diagnosis to propose from"));
    assert_int_equal(x->phase, VIEW_NEXT_IDLE);

    c->diag.have_rep = 1; /* a report and its proposal, as a job leaves them */
    c->diag.view.session_id = 1;
    x->have = 1;
    x->prop.st = ML_OK;
    x->prop.script = strdup("set bias 1\nset osc 0.2\nsweep actuator at 20 biases 1 oscs 0.2\n");
    console_key_dispatch(c, 'n');
    assert_non_null(strstr(c->msg, "next experiment refused: append: no store is open"));
    assert_int_equal(c->msg_role, TUI_ERR);
    assert_int_equal(x->phase, VIEW_NEXT_IDLE);
    assert_false(shell_busy(c->sh));
    assert_int_equal(c->page, PAGE_DIAG);

    x->prop.st = ml_err_set(&x->prop.e, ML_EINVAL, "design: nothing yet to test");
    console_key_dispatch(c, 'n');
    assert_non_null(strstr(c->msg, "none proposed: design: nothing yet to test"));

    x->phase = VIEW_NEXT_RUNNING;
    x->session = 1;
    assert_int_equal(console_word_run(c, "next"), 1); /* the word is the key */
    assert_non_null(strstr(c->msg, "session 1 is running"));
    x->phase = VIEW_NEXT_IDLE;
    console_next_ended(c); /* idle: a program that ends is not the experiment */
    assert_false(c->diag.job.running);
    assert_int_equal(x->phase, VIEW_NEXT_IDLE);

    assert_int_equal(console_word_run(c, "design abc"), 1);
    assert_non_null(strstr(c->msg, "usage: design [BUDGET]"));
    assert_true(x->budget_s == NX_BUDGET_S);
    assert_int_equal(console_word_run(c, "design -5"), 1);
    assert_true(x->budget_s == NX_BUDGET_S);
    c->diag.have_rep = 0;
    c->diag.view.session_id = 0;
    assert_int_equal(console_word_run(c, "design 30"), 1);
    assert_true(x->budget_s == 30);
    assert_non_null(strstr(c->msg, "no session to diagnose")); /* it re-runs the diagnosis: none here */
    x->budget_s = NX_BUDGET_S;
    x->have = 0;
    console_next_free(c);
    neutral(c, PAGE_LIVE);
}

/* A hand-made pair of reports: an ambiguous one (sensor_delay or eddy_lag)
 * and the one after the experiment naming sensor_delay. */
static void ambiguous_then_named(diag_report *before, diag_report *after)
{
    memset(before, 0, sizeof *before);
    memset(after, 0, sizeof *after);
    before->verdict = DIAG_AMBIGUOUS;
    before->eff_before = before->eff_after = effects_none();
    before->gap_before = 53.7, before->gap_after = 0.81;
    before->nalt = 2;
    before->alt[0].mask = 1u << EFF_SENSOR_DELAY;
    before->alt[1].mask = 1u << EFF_EDDY_LAG;
    before->alt[0].eff = before->alt[1].eff = effects_none();
    after->verdict = DIAG_EFFECT;
    after->eff_before = after->eff_after = effects_none();
    effects_enable(&after->eff_after, EFF_SENSOR_DELAY);
    after->gap_before = 543, after->gap_after = 0.98;
    after->neffects = 1;
    after->effects[0] = (diag_effect){.id = EFF_SENSOR_DELAY, .v = {5e-4}, .ci_lo = {4.9e-4}, .ci_hi = {5.1e-4}};
    after->ncand = 2;
    after->cand[0] = (diag_candidate){.id = EFF_SENSOR_DELAY, .ok = 1, .bic = 80};
    after->cand[1] = (diag_candidate){.id = EFF_EDDY_LAG, .ok = 1, .bic = 5080};
}

/* The view's words for a proposal and for the before and after (issue 23):
 * what each goal expected beside what the diagnosis after says of it, and
 * for an unexplained verdict with nothing close the refusal's reason. */
static void test_next_words(void **state)
{
    (void)state;
    static diag_report before, after;
    static nx_plan p;
    view_diag_next v;
    ambiguous_then_named(&before, &after);
    memset(&p, 0, sizeof p);
    p.goal = NX_SEPARATE, p.a = 0, p.b = 1, p.nsteps = 4, p.seconds = 7.4, p.budget_s = 60;
    p.dchi2_now_ab = p.dchi2_now_ba = 1.5, p.dchi2_after_ab = 120, p.dchi2_after_ba = 100;
    snprintf(p.summary, sizeof p.summary, "4 steps, 7.4 s of rig time");
    memset(&v, 0, sizeof v);
    console_next_describe(ML_OK, NULL, &p, &before, &v);
    assert_true(v.have);
    assert_string_equal(v.goal, "separate");
    assert_int_equal(v.nsteps, 4);
    assert_non_null(strstr(v.gain, "sensor_delay vs eddy_lag: chi-square difference 1.5 / 1.5 now -> 120 / 100"));
    console_next_compare(&before, &p, &after, &v);
    assert_string_equal(v.verdict[0], "ambiguous");
    assert_string_equal(v.verdict[1], "effect");
    assert_true(v.gap_after[0] == 0.81 && v.gap_after[1] == 0.98);
    assert_string_equal(v.named[0], "sensor_delay | eddy_lag (undecided)");
    assert_non_null(strstr(v.named[1], "sensor_delay tau_d=0.0005 (0.00049..0.00051)"));
    assert_non_null(strstr(v.expected, "a BIC difference of about 100")); /* the smaller way */
    assert_non_null(strstr(v.came, "difference 5e+03, sensor_delay lower; verdict effect"));

    /* pin: the interval expected beside the one fitted after */
    memset(&p, 0, sizeof p);
    p.goal = NX_PIN, p.npin = 1;
    p.pin[0] =
        (nx_pin){.effect = EFF_SENSOR_DELAY, .idx = 0, .name = "tau_d", .lo_after = 4.95e-4, .hi_after = 5.05e-4};
    console_next_compare(&after, &p, &after, &v);
    assert_non_null(strstr(v.expected, "tau_d 95% [0.000495, 0.000505]"));
    assert_non_null(strstr(v.came, "tau_d 95% [0.00049, 0.00051]"));

    /* detect: the limit expected, and the effect named after */
    memset(&p, 0, sizeof p);
    p.goal = NX_DETECT, p.nlim = 1;
    p.lim[0] =
        (nx_limit){.id = EFF_SENSOR_DELAY, .shown_before = 1, .before = 1e-3, .shown_after = 1, .after = 2e-4};
    console_next_compare(&before, &p, &after, &v);
    assert_non_null(strstr(v.expected, "sensor_delay limit 0.0002"));
    assert_non_null(strstr(v.came, "sensor_delay named"));

    /* unexplained with nothing close: no proposal, and nextexp's reason */
    before.verdict = DIAG_UNEXPLAINED;
    before.nalt = 0;
    nx_goal g;
    ml_err e = {0};
    ml_status st = nextexp_goal(&before, &g, &e);
    assert_int_not_equal(st, ML_OK);
    console_next_describe(st, &e, NULL, &before, &v);
    assert_false(v.have);
    assert_non_null(strstr(v.why, "nothing yet to test"));
}

static sweep_setpoints planned(void)
{
    sweep_progress pg;
    shell_get_progress(con.sh, &pg);
    return pg.now.sp;
}

/* While a value is typed, nothing but number characters changes anything. */
static void test_typing_swallows_other_keys(void **state)
{
    (void)state;
    for (int f = VIEW_F_BIAS; f <= VIEW_F_POINTS; f++) {
        neutral(&con, PAGE_LIVE);
        con.live.ctl.sel = f;
        const console_key *r = console_key_dispatch(&con, '1');
        assert_non_null(r);
        assert_int_equal(r->ctx, CONSOLE_CTX_LIVE);
        assert_true(con.live.ctl.editing);
        sweep_setpoints before = planned();
        for (int k = 0x20; k < 0x7f; k++) {
            if (strchr("0123456789.-+eE", k))
                continue;
            r = console_key_dispatch(&con, k);
            assert_non_null(r);
            assert_int_equal(r->ctx, CONSOLE_CTX_ENTRY);
            assert_int_equal(con.page, PAGE_LIVE);
            assert_false(con.quit || con.cl.on || con.help.on || con.confirm_quit);
            assert_true(con.live.ctl.editing);
            assert_string_equal(con.live.ctl.edit, "1");
            assert_int_equal(con.live.ctl.sel, f);
            assert_false(shell_busy(con.sh));
        }
        /* Tab and Shift-Tab (pages elsewhere) are swallowed too. */
        console_key_dispatch(&con, TUI_KEY_TAB);
        console_key_dispatch(&con, TUI_KEY_BTAB);
        assert_int_equal(con.page, PAGE_LIVE);
        sweep_setpoints after = planned();
        assert_memory_equal(&before, &after, sizeof before);
        console_key_dispatch(&con, TUI_KEY_ESC); /* cancel: nothing sent */
        assert_false(con.live.ctl.editing);
        after = planned();
        assert_memory_equal(&before, &after, sizeof before);
    }
}

/* Typing 1.5 Enter into Bias sets exactly 1.5 (the shell's set-point). */
static void test_digits_go_to_the_field(void **state)
{
    (void)state;
    neutral(&con, PAGE_LIVE);
    con.live.ctl.sel = VIEW_F_BIAS;
    const char *typed = "1.5";
    for (const char *p = typed; *p; p++)
        console_key_dispatch(&con, *p);
    assert_string_equal(con.live.ctl.edit, "1.5");
    assert_int_equal(con.page, PAGE_LIVE);
    console_key_dispatch(&con, TUI_KEY_ENTER);
    assert_false(con.live.ctl.editing);
    assert_string_equal(con.msg, "set bias 1.5"); /* the line sent, exactly */
    /* let the rig acknowledge it (a bound on turns, not a timed assertion) */
    ml_err e = {0};
    for (int i = 0; i < 600 && shell_busy(con.sh); i++)
        shell_poll(con.sh, 50, NULL, 0, &e);
    assert_false(shell_busy(con.sh));
    assert_true(planned().bias_a == 1.5);
    shell_in_force f;
    shell_get_in_force(con.sh, &f);
    assert_true(f.known);
    assert_true(f.sp.bias_a == 1.5); /* in force: what the rig acknowledged */
    /* digits on the other pages are no page keys either */
    for (int page = 0; page < 3; page++)
        for (int k = '0'; k <= '9'; k++) {
            neutral(&con, page);
            console_key_dispatch(&con, k);
            assert_int_equal(con.page, page);
        }
}

/* Each row does what its help says (the state it names changes so). */
static void test_rows_do_what_they_say(void **state)
{
    (void)state;
    console *c = &con;
    neutral(c, PAGE_LIVE);
    c->live.ctl.sel = VIEW_F_OSC;
    console_key_dispatch(c, TUI_KEY_UP);
    assert_int_equal(c->live.ctl.sel, VIEW_F_BIAS); /* select the control above */
    console_key_dispatch(c, TUI_KEY_DOWN);
    assert_int_equal(c->live.ctl.sel, VIEW_F_OSC); /* ... below */
    c->live.ctl.sel = VIEW_F_SPACING;
    int sp = c->live.ctl.log_spacing;
    console_key_dispatch(c, TUI_KEY_RIGHT);
    assert_int_not_equal(c->live.ctl.log_spacing, sp); /* change the spacing */
    c->live.ctl.sel = VIEW_F_FREQ;
    console_key_dispatch(c, TUI_KEY_ENTER);
    assert_true(c->live.ctl.editing); /* Enter: type into the control */
    console_key_dispatch(c, TUI_KEY_ESC);

    int paused = c->live.scope.paused;
    console_key_dispatch(c, ' ');
    assert_int_not_equal(c->live.scope.paused, paused); /* pause the scope */
    console_key_dispatch(c, ' ');
    int ch = c->live.scope.sel;
    console_key_dispatch(c, 'c');
    assert_int_equal(c->live.scope.sel, (ch + 1) % VIEW_NCH); /* select the channel */
    double cyc = c->live.scope.cycles;
    console_key_dispatch(c, 'T');
    assert_true(c->live.scope.cycles > cyc); /* more cycles */
    console_key_dispatch(c, 't');
    assert_true(c->live.scope.cycles == cyc); /* fewer */
    console_key_dispatch(c, '-');
    assert_false(c->live.scope.autoscale[c->live.scope.sel]); /* zoom: fixed scale */
    console_key_dispatch(c, 'a');
    assert_true(c->live.scope.autoscale[c->live.scope.sel]); /* autoscale again */
    console_key_dispatch(c, '>');
    assert_true(c->live.scope.cursor_on); /* the scope cursor */
    console_key_dispatch(c, '}');
    assert_true(c->bode_cursor_on); /* the Bode cursor: shown where it was */
    int bc = c->bode_cursor;
    console_key_dispatch(c, '}');
    assert_int_equal(c->bode_cursor, bc + 1); /* ... then moved to the next point */
    console_key_dispatch(c, TUI_KEY_ESC);
    assert_false(c->live.scope.cursor_on || c->bode_cursor_on); /* Esc hides both */
    int mode = c->bode_mode;
    console_key_dispatch(c, 'b');
    assert_int_not_equal((int)c->bode_mode, mode); /* magnitude/phase, Re/Im */
    console_key_dispatch(c, 'v');
    assert_true(c->bode_table); /* the step table */
    console_key_dispatch(c, 'v');

    console_key_dispatch(c, '?');
    assert_true(c->help.on); /* help */
    console_key_dispatch(c, TUI_KEY_DOWN);
    assert_int_equal(c->help.scroll, 1); /* scroll it */
    console_key_dispatch(c, TUI_KEY_ESC);
    assert_false(c->help.on); /* close it */
    console_key_dispatch(c, ':');
    assert_true(c->cl.on); /* the command line */
    console_key_dispatch(c, TUI_KEY_ESC);
    assert_false(c->cl.on);
    console_key_dispatch(c, TUI_KEY_TAB);
    assert_int_equal(c->page, PAGE_REVIEW); /* next page */
    console_key_dispatch(c, '/');
    assert_true(c->review.view.searching); /* search */
    console_key_dispatch(c, 'x');
    assert_string_equal(c->review.search, "x");
    console_key_dispatch(c, TUI_KEY_ESC);
    assert_false(c->review.view.searching);
    assert_string_equal(c->review.search, "");
    console_key_dispatch(c, TUI_KEY_TAB);
    assert_int_equal(c->page, PAGE_DIAG);
    console_key_dispatch(c, TUI_KEY_BTAB);
    console_key_dispatch(c, TUI_KEY_BTAB);
    assert_int_equal(c->page, PAGE_LIVE); /* previous page, twice */

    console_key_dispatch(c, 'q');
    assert_true(c->quit); /* quit: nothing runs, so at once */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_row_reachable),
        cmocka_unit_test(test_help_is_the_table),
        cmocka_unit_test(test_typing_swallows_other_keys),
        cmocka_unit_test(test_digits_go_to_the_field),
        cmocka_unit_test(test_rows_do_what_they_say),
        cmocka_unit_test(test_words_are_the_table),
        cmocka_unit_test(test_effect_word),
        cmocka_unit_test(test_next_key),
        cmocka_unit_test(test_next_words),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
