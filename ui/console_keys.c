/*
 * console_keys.c - the console's key table: the dispatcher, the help page
 * and tests/test_console_keys.c all read console_keys[] (STYLE rule 11).
 *
 * A row binds keys in one context to one handler, with the words the help
 * page shows.  The context is where the operator is: a modal one (a
 * question, the command line, the help page, a value being typed, a search
 * being typed) takes every key, so its rows end with a catch-all; otherwise
 * the page's rows are tried first, then its charts' (scope, Bode), then
 * the rows that work anywhere.  So a key never does two things, and the
 * rules that keep typing safe are rows, not special cases:
 *   - while a value is typed (ENTRY), only number characters, Backspace,
 *     Enter and Esc act; every other key is swallowed (never a page switch,
 *     never a command);
 *   - digits are never page keys: pages are Tab / Shift-Tab (and the
 *     `:live`, `:review`, `:diag` words), so a digit on the live page always
 *     goes to the selected field.
 * Adding a key is adding a row (and its line in docs/console.md).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/anc.h"
#include "ui/console_state.h"

/* ---- handlers: modal contexts --------------------------------------- */

static void k_confirm(console *c, int k)
{
    int yes = k == 'y' || k == 'Y';
    if (c->confirm_quit) {
        if (yes) {
            shell_stop(c->sh);
            c->quit = 1;
        }
        c->confirm_quit = 0;
    } else if (c->diag.confirm_adopt) {
        if (yes)
            console_diag_adopt(c);
        c->diag.confirm_adopt = 0;
    }
}

static void k_cmdline(console *c, int k) { console_key_cmdline(c, k); }

static void k_help_up(console *c, int k)
{
    (void)k;
    if (c->help.scroll > 0)
        c->help.scroll--;
}
static void k_help_down(console *c, int k)
{
    (void)k;
    c->help.scroll++;
}
static void k_help_close(console *c, int k)
{
    (void)k;
    c->help.on = 0;
}
static void k_swallow(console *c, int k)
{
    (void)c;
    (void)k;
}

/* The value being typed into the selected control. */
static void k_entry_char(console *c, int k)
{
    view_controls *v = &c->live.ctl;
    size_t n = strlen(v->edit);
    if (n + 1 < sizeof v->edit)
        v->edit[n] = (char)k, v->edit[n + 1] = 0;
}

static void k_entry_back(console *c, int k)
{
    (void)k;
    size_t n = strlen(c->live.ctl.edit);
    if (n)
        c->live.ctl.edit[n - 1] = 0;
}

static void k_entry_send(console *c, int k)
{
    (void)k;
    console_commit_field(c);
}
static void k_entry_cancel(console *c, int k)
{
    (void)k;
    c->live.ctl.editing = 0;
}

static void k_entry_other(console *c, int k)
{
    (void)k;
    console_say(c, TUI_WARN, "typing a value: digits . - e; Enter sends it, Esc cancels");
}

static void k_search(console *c, int k)
{
    view_review *v = &c->review.view;
    size_t n = strlen(c->review.search);
    c->review.stale = 1;
    if (k == TUI_KEY_ENTER)
        v->searching = 0;
    else if (k == TUI_KEY_ESC)
        v->searching = 0, c->review.search[0] = 0;
    else if (k == TUI_KEY_BACKSPACE && n)
        c->review.search[n - 1] = 0;
    else if (k >= 0x20 && k < 0x7f && n + 1 < sizeof c->review.search)
        c->review.search[n] = (char)k, c->review.search[n + 1] = 0;
}

/* ---- handlers: anywhere ---------------------------------------------- */

static void k_help(console *c, int k)
{
    (void)k;
    c->help.on = 1;
    c->help.scroll = 0;
}
static void k_quit(console *c, int k)
{
    (void)k;
    console_request_quit(c);
}

static void k_colon(console *c, int k)
{
    (void)k;
    c->cl.on = 1;
    c->cl.note = 0;
    c->cl.len = 0;
    c->cl.text[0] = 0;
    c->cl.pos = c->cl.n;
}

static void k_page(console *c, int k) { console_set_page(c, (c->page + (k == TUI_KEY_BTAB ? 2 : 1)) % 3); }

static void k_repaint(console *c, int k)
{
    (void)c;
    (void)k;
    tui_repaint();
}

/* ---- handlers: the live page's controls ------------------------------- */

static int numeric_field(int f) { return f != VIEW_F_TEST && f != VIEW_F_SPACING; }

static void k_ctl_up(console *c, int k)
{
    (void)k;
    c->live.ctl.sel = (c->live.ctl.sel + VIEW_F_COUNT - 1) % VIEW_F_COUNT;
}
static void k_ctl_down(console *c, int k)
{
    (void)k;
    c->live.ctl.sel = (c->live.ctl.sel + 1) % VIEW_F_COUNT;
}

static void k_ctl_change(console *c, int k)
{
    view_controls *v = &c->live.ctl;
    if (v->sel == VIEW_F_TEST) {
        /* the rig's tests in turn (mount_test_on_rig: transmissibility too) */
        int d = k == TUI_KEY_LEFT ? TEST_COUNT - 1 : 1, t = (int)v->plan.test;
        do
            t = (t + d) % TEST_COUNT;
        while (!mount_test_on_rig((mount_test)t));
        char line[64];
        snprintf(line, sizeof line, "set test %s", mount_test_name((mount_test)t));
        console_line(c, line);
    } else if (v->sel == VIEW_F_SPACING) {
        v->log_spacing = !v->log_spacing;
    }
}

static void k_ctl_enter(console *c, int k)
{
    view_controls *v = &c->live.ctl;
    if (numeric_field(v->sel)) {
        v->editing = 1;
        v->edit[0] = 0;
    } else {
        k_ctl_change(c, k);
    }
}

static void k_ctl_digit(console *c, int k)
{
    view_controls *v = &c->live.ctl;
    if (!numeric_field(v->sel)) {
        console_say(c, TUI_WARN, "%s is chosen with Left/Right, not typed", view_field_name(v->sel));
        return;
    }
    v->editing = 1;
    v->edit[0] = (char)k;
    v->edit[1] = 0;
}

static void k_start(console *c, int k)
{
    (void)k;
    console_start_sweep(c);
}

/* Extension (issue 24): start or stop the rig's adaptive cancellation at the
 * present excitation frequency (a script line, as every action here). */
static void k_adapt(console *c, int k)
{
    (void)k;
    const shell_anc *a = &c->live.anc;
    int on = a->known && (a->state == ANC_ADAPTING || a->state == ANC_CONVERGED || a->state == ANC_SATURATED);
    console_line(c, on ? "adapt off" : "adapt on");
}

static void k_stop(console *c, int k)
{
    (void)k;
    if (shell_busy(c->sh)) {
        shell_stop(c->sh);
        console_say(c, TUI_WARN, "sweep stopped: excitation off, coil kept at bias");
    }
}

static void k_hold(console *c, int k)
{
    (void)k;
    shell_in_force f;
    shell_get_in_force(c->sh, &f);
    if (!f.busy)
        return;
    if (f.held) {
        shell_resume(c->sh);
        console_say(c, TUI_OK, "resumed");
    } else {
        shell_hold(c->sh);
        console_say(c, TUI_WARN, "held: excitation off until h again");
    }
}

/* ---- handlers: the scope --------------------------------------------- */

static void k_scope_pause(console *c, int k)
{
    (void)k;
    c->live.scope.paused = !c->live.scope.paused;
}
static void k_scope_chan(console *c, int k)
{
    (void)k;
    c->live.scope.sel = (c->live.scope.sel + 1) % VIEW_NCH;
}

static void k_scope_zoom(console *c, int k)
{
    view_scope_state *s = &c->live.scope;
    /* Leave autoscale at the span it showed, then zoom by 2. */
    if (s->autoscale[s->sel] && c->live.nscope > 1) {
        const double *v = c->live.col[1 + s->sel];
        double lo = INFINITY, hi = -INFINITY;
        for (size_t i = 0; i < c->live.nscope; i++) {
            lo = fmin(lo, v[i]);
            hi = fmax(hi, v[i]);
        }
        if (hi > lo)
            s->span[s->sel] = (hi - lo) / 2;
    }
    s->autoscale[s->sel] = 0;
    s->span[s->sel] *= k == '-' ? 2 : 0.5;
}

static void k_scope_auto(console *c, int k)
{
    (void)k;
    c->live.scope.autoscale[c->live.scope.sel] = 1;
}

static void k_scope_cycles(console *c, int k)
{
    view_scope_state *s = &c->live.scope;
    if (k == 't')
        s->cycles = s->cycles > 1 ? s->cycles / 2 : 1;
    else
        s->cycles = s->cycles < 50 ? s->cycles * 2 : 50;
}

static void k_scope_cursor(console *c, int k)
{
    view_scope_state *s = &c->live.scope;
    s->cursor_on = 1;
    s->cursor += k == '<' ? -0.02 : 0.02;
    s->cursor = s->cursor < 0 ? 0 : s->cursor > 1 ? 1 : s->cursor;
}

/* ---- handlers: the Bode views (every page) ------------------------------ */

static void k_bode_mode(console *c, int k)
{
    (void)k;
    c->bode_mode = (c->bode_mode + 1) % VIEW_BODE_MODES;
}
static void k_bode_table(console *c, int k)
{
    (void)k;
    c->bode_table = !c->bode_table;
}
static void k_bode_run(console *c, int k) { console_step_run(c, k == ']' ? 1 : -1); }

static void k_bode_cursor(console *c, int k)
{
    if (!c->bode_cursor_on) { /* the first press shows it where it was */
        c->bode_cursor_on = 1;
        return;
    }
    c->bode_cursor += k == '}' ? 1 : -1;
    if (c->bode_cursor < 0)
        c->bode_cursor = 0;
}

static void k_cursors_off(console *c, int k)
{
    (void)k;
    c->live.scope.cursor_on = 0;
    c->bode_cursor_on = 0;
}

/* ---- handlers: review -------------------------------------------------- */

static void k_rev_up(console *c, int k)
{
    (void)k;
    if (c->review.view.sel > 0)
        c->review.view.sel--;
}
static void k_rev_down(console *c, int k)
{
    (void)k;
    if (c->review.view.sel + 1 < c->review.view.n)
        c->review.view.sel++;
}
static void k_rev_search(console *c, int k)
{
    (void)k;
    c->review.view.searching = 1;
}

static void k_rev_open(console *c, int k)
{
    (void)k;
    view_review *v = &c->review.view;
    if (v->n) {
        v->open_id = v->s[v->sel].id;
        c->review.run = 0;
        console_review_open(c);
    }
}

static void k_rev_mark(console *c, int k)
{
    (void)k;
    view_review *v = &c->review.view;
    if (v->n) {
        v->mark_id = v->mark_id == v->s[v->sel].id ? 0 : v->s[v->sel].id;
        console_review_open(c);
    }
}

static void k_rev_note(console *c, int k)
{
    (void)k;
    if (c->review.view.n) {
        k_colon(c, k);
        c->cl.note = 1;
    }
}

static void k_rev_reload(console *c, int k)
{
    (void)k;
    c->review.stale = 1;
}

static void k_rev_diag(console *c, int k)
{
    (void)k;
    if (c->review.view.n)
        console_diag_start(c, c->review.view.s[c->review.view.sel].id);
}

/* ---- handlers: diagnosis ------------------------------------------------ */

static void k_diag_run(console *c, int k)
{
    (void)k;
    console_diag_start(c, c->diag.view.session_id);
}

static void k_rev_report(console *c, int k)
{
    (void)k;
    console_report(c, 0);
}
static void k_diag_report(console *c, int k)
{
    (void)k;
    console_report(c, c->diag.view.session_id);
}

static void k_diag_sel(console *c, int k)
{
    view_diag *d = &c->diag.view;
    if (k == TUI_KEY_UP && d->sel > 0)
        d->sel--;
    else if (k == TUI_KEY_DOWN && d->sel + 1 < d->ncand)
        d->sel++;
    console_diag_select(c);
}

static void k_diag_adopt(console *c, int k)
{
    (void)k;
    if (c->diag.have_rep && !c->diag.view.adopted)
        c->diag.confirm_adopt = 1;
}

/* The proposal beside the diagnosis, run on the rig appended to the
 * diagnosed session (console_next.c: the shell's refusal is shown). */
static void k_diag_next(console *c, int k)
{
    (void)k;
    console_next_run(c);
}

/* ---- the table ---------------------------------------------------------- */

#define ANY CONSOLE_KEY_ANY
#define NUMBER_CHARS "0123456789.-+eE"

/* clang-format off */
const console_key console_keys[] = {
    /* anywhere */
    {CONSOLE_CTX_ANY, "?", {TUI_KEY_F1}, "? F1", "show or close this help", k_help},
    {CONSOLE_CTX_ANY, "q", {0}, "q", "quit (asks first while a sweep runs)", k_quit},
    {CONSOLE_CTX_ANY, ":", {0}, ":", "command line: a script line (set, sweep, wait, note) or a console word", k_colon},
    {CONSOLE_CTX_ANY, NULL, {TUI_KEY_TAB, TUI_KEY_BTAB}, "Tab S-Tab", "next / previous page: live, review, diagnosis", k_page},
    {CONSOLE_CTX_ANY, NULL, {12}, "Ctrl-L", "repaint the screen", k_repaint},
    /* the live page */
    {CONSOLE_CTX_LIVE, NULL, {TUI_KEY_UP}, "Up", "select the control above", k_ctl_up},
    {CONSOLE_CTX_LIVE, NULL, {TUI_KEY_DOWN}, "Down", "select the control below", k_ctl_down},
    {CONSOLE_CTX_LIVE, NULL, {TUI_KEY_ENTER}, "Enter", "type a value into the selected control (Test, Spacing: next)", k_ctl_enter},
    {CONSOLE_CTX_LIVE, "0123456789.", {0}, "0-9 .", "start typing a value into the selected control", k_ctl_digit},
    {CONSOLE_CTX_LIVE, NULL, {TUI_KEY_LEFT, TUI_KEY_RIGHT}, "Left Right", "change the test (set test) or the spacing", k_ctl_change},
    {CONSOLE_CTX_LIVE, "s", {0}, "s", "start the sweep plan", k_start},
    {CONSOLE_CTX_LIVE, "x", {0}, "x", "stop the running sweep (coil kept at bias)", k_stop},
    {CONSOLE_CTX_LIVE, "h", {0}, "h", "hold / resume the running sweep", k_hold},
    {CONSOLE_CTX_LIVE, "A", {0}, "A", "adaptive cancellation of F_T at the frequency on / off (adapt on|off)", k_adapt},
    {CONSOLE_CTX_SCOPE, " ", {0}, "Space", "pause / run the scope", k_scope_pause},
    {CONSOLE_CTX_SCOPE, "c", {0}, "c", "select the channel whose scale the y axis shows", k_scope_chan},
    {CONSOLE_CTX_SCOPE, "+=-", {0}, "+ -", "zoom the selected channel in / out (fixed scale)", k_scope_zoom},
    {CONSOLE_CTX_SCOPE, "a", {0}, "a", "autoscale the selected channel", k_scope_auto},
    {CONSOLE_CTX_SCOPE, "tT", {0}, "t T", "fewer / more cycles shown", k_scope_cycles},
    {CONSOLE_CTX_SCOPE, "<>", {0}, "< >", "move the scope cursor left / right (shows the readout)", k_scope_cursor},
    /* the Bode views of every page */
    {CONSOLE_CTX_BODE, "b", {0}, "b", "magnitude and phase / real and imaginary parts (K', K'')", k_bode_mode},
    {CONSOLE_CTX_BODE, "[]", {0}, "[ ]", "previous / next run (live sweep, reviewed session)", k_bode_run},
    {CONSOLE_CTX_BODE, "{}", {0}, "{ }", "show the Bode cursor, then move it to the previous / next point (readout)", k_bode_cursor},
    {CONSOLE_CTX_BODE, "v", {0}, "v", "Bode plot / step table (THD, residual per step)", k_bode_table},
    {CONSOLE_CTX_BODE, NULL, {TUI_KEY_ESC}, "Esc", "hide the scope and Bode cursors", k_cursors_off},
    /* review */
    {CONSOLE_CTX_REVIEW, NULL, {TUI_KEY_UP}, "Up", "select the session above", k_rev_up},
    {CONSOLE_CTX_REVIEW, NULL, {TUI_KEY_DOWN}, "Down", "select the session below", k_rev_down},
    {CONSOLE_CTX_REVIEW, "/", {0}, "/", "search notes and events (Enter keeps, Esc clears)", k_rev_search},
    {CONSOLE_CTX_REVIEW, NULL, {TUI_KEY_ENTER}, "Enter", "open the selected session's curves (run 1)", k_rev_open},
    {CONSOLE_CTX_REVIEW, "m", {0}, "m", "mark the selected session to compare with the opened one", k_rev_mark},
    {CONSOLE_CTX_REVIEW, "n", {0}, "n", "add a note to the selected session", k_rev_note},
    {CONSOLE_CTX_REVIEW, "r", {0}, "r", "reload the session list", k_rev_reload},
    {CONSOLE_CTX_REVIEW, "d", {0}, "d", "diagnose the selected session", k_rev_diag},
    {CONSOLE_CTX_REVIEW, "p", {0}, "p", "write the opened (or selected) session's HTML report to session-N.html", k_rev_report},
    /* diagnosis */
    {CONSOLE_CTX_DIAG, "d", {TUI_KEY_ENTER}, "Enter d", "run the diagnosis on the session shown", k_diag_run},
    {CONSOLE_CTX_DIAG, NULL, {TUI_KEY_UP, TUI_KEY_DOWN}, "Up Down", "select a candidate effect (its curve is overlaid: +)", k_diag_sel},
    {CONSOLE_CTX_DIAG, "a", {0}, "a", "adopt the new model (asks first)", k_diag_adopt},
    {CONSOLE_CTX_DIAG, "p", {0}, "p", "write the diagnosed session's HTML report to session-N.html", k_diag_report},
    {CONSOLE_CTX_DIAG, "n", {0}, "n", "run the next experiment proposed, appended to the diagnosed session (then diagnosed again)", k_diag_next},
    /* modal: each ends with its catch-all */
    {CONSOLE_CTX_CONFIRM, NULL, {ANY}, "y / other", "answer the question (y: yes, any other key: no)", k_confirm},
    {CONSOLE_CTX_CMDLINE, NULL, {ANY}, "text", "Enter runs the line, Esc abandons it, Up/Down walk the history", k_cmdline},
    {CONSOLE_CTX_HELP, NULL, {TUI_KEY_UP}, "Up", "scroll the help up", k_help_up},
    {CONSOLE_CTX_HELP, NULL, {TUI_KEY_DOWN}, "Down", "scroll the help down", k_help_down},
    {CONSOLE_CTX_HELP, "?q", {TUI_KEY_ESC, TUI_KEY_F1}, "? Esc F1 q", "close the help", k_help_close},
    {CONSOLE_CTX_HELP, NULL, {ANY}, "other", "nothing (the help is open)", k_swallow},
    {CONSOLE_CTX_ENTRY, NUMBER_CHARS, {0}, "0-9 . - + e", "type the value (shown in the field before it is sent)", k_entry_char},
    {CONSOLE_CTX_ENTRY, NULL, {TUI_KEY_BACKSPACE}, "Backspace", "delete the last character typed", k_entry_back},
    {CONSOLE_CTX_ENTRY, NULL, {TUI_KEY_ENTER}, "Enter", "send the value (set ...; the rig's ack fills 'in force')", k_entry_send},
    {CONSOLE_CTX_ENTRY, NULL, {TUI_KEY_ESC}, "Esc", "cancel the value, send nothing", k_entry_cancel},
    {CONSOLE_CTX_ENTRY, NULL, {ANY}, "other", "nothing: no page switch, no command while a value is typed", k_entry_other},
    {CONSOLE_CTX_SEARCH, NULL, {ANY}, "text", "the search text (Enter keeps it, Esc clears it)", k_search},
};
/* clang-format on */
const size_t console_nkeys = sizeof console_keys / sizeof console_keys[0];

const char *console_ctx_name(console_ctx x)
{
    static const char *const names[CONSOLE_CTX_COUNT] = {
        [CONSOLE_CTX_CONFIRM] = "question", [CONSOLE_CTX_CMDLINE] = "cmdline", [CONSOLE_CTX_HELP] = "help",
        [CONSOLE_CTX_ENTRY] = "typing",     [CONSOLE_CTX_SEARCH] = "search",   [CONSOLE_CTX_LIVE] = "live",
        [CONSOLE_CTX_SCOPE] = "scope",      [CONSOLE_CTX_BODE] = "bode",       [CONSOLE_CTX_REVIEW] = "review",
        [CONSOLE_CTX_DIAG] = "diagnosis",   [CONSOLE_CTX_ANY] = "any",
    };
    return (unsigned)x < CONSOLE_CTX_COUNT ? names[x] : "?";
}

int console_key_matches(const console_key *r, int k)
{
    if (r->chars && k > 0 && k < 0x80 && strchr(r->chars, k))
        return 1;
    for (int i = 0; i < 3 && r->code[i]; i++)
        if (r->code[i] == ANY || r->code[i] == k)
            return 1;
    return 0;
}

int console_key_modal(const console *c)
{
    if (c->confirm_quit || c->diag.confirm_adopt)
        return CONSOLE_CTX_CONFIRM;
    if (c->cl.on)
        return CONSOLE_CTX_CMDLINE;
    if (c->help.on)
        return CONSOLE_CTX_HELP;
    if (c->page == PAGE_LIVE && c->live.ctl.editing)
        return CONSOLE_CTX_ENTRY;
    if (c->page == PAGE_REVIEW && c->review.view.searching)
        return CONSOLE_CTX_SEARCH;
    return -1;
}

static const console_key *find_in(int ctx, int k)
{
    for (size_t i = 0; i < console_nkeys; i++)
        if ((int)console_keys[i].ctx == ctx && console_key_matches(&console_keys[i], k))
            return &console_keys[i];
    return NULL;
}

const console_key *console_key_find(const console *c, int k)
{
    int m = console_key_modal(c);
    if (m >= 0)
        return find_in(m, k);
    static const int order[3][4] = {
        [PAGE_LIVE] = {CONSOLE_CTX_LIVE, CONSOLE_CTX_SCOPE, CONSOLE_CTX_BODE, CONSOLE_CTX_ANY},
        [PAGE_REVIEW] = {CONSOLE_CTX_REVIEW, CONSOLE_CTX_BODE, CONSOLE_CTX_ANY, -1},
        [PAGE_DIAG] = {CONSOLE_CTX_DIAG, CONSOLE_CTX_BODE, CONSOLE_CTX_ANY, -1},
    };
    int p = c->page >= 0 && c->page < 3 ? c->page : PAGE_LIVE;
    for (int i = 0; i < 4 && order[p][i] >= 0; i++) {
        const console_key *r = find_in(order[p][i], k);
        if (r)
            return r;
    }
    return NULL;
}

const console_key *console_key_dispatch(console *c, int k)
{
    const console_key *r = console_key_find(c, k);
    if (r)
        r->fn(c, k);
    c->dirty = 1;
    return r;
}

size_t console_keys_help(view_key *out, size_t max)
{
    size_t n = 0;
    for (size_t i = 0; i < console_nkeys && n < max; i++)
        out[n++] = (view_key){console_keys[i].label, console_ctx_name(console_keys[i].ctx), console_keys[i].what};
    return n;
}
