/*
 * console.c - the ncurses console: console_main() and its one event loop.
 *
 *     mountlab [--db PATH] [--port PORT] [--ascii] [--mono]
 *              [--exec "LINE; LINE"] [--bench-seconds N]
 *
 * What the operator lives in: the controls (set-points, the sweep plan,
 * start/stop), the live scope, the live Bode view with the model's curve,
 * the status line, the command line (`:`, the script grammar of cli.md),
 * session review and the diagnosis.  docs/console.md describes the screen
 * and every key; the key table below is the one source the help page and
 * the dispatcher both read.
 *
 * The loop.  One wait point: shell_poll() waits on the rig link and the
 * shell's timers and, as extra descriptors, the terminal and the signal
 * self-pipe of ui/tui.  Each turn handles what arrived (keys, signals, the
 * shell's flags), marks the screen dirty, and redraws at most once per
 * CONSOLE_FRAME_MS (30 frames a second); when nothing changes, nothing is
 * drawn and the loop sleeps up to 250 ms.  curses sends only the cells that
 * changed, so a redraw costs building the charts (a pass over the scope
 * window and the Bode points), not terminal bandwidth.
 *
 * Operator actions never go around the shell: a field edit becomes the
 * script line `set bias 1.2`, Start becomes `sweep ...`, and the command
 * line passes what it does not know itself to shell_command() - one
 * grammar, one set of interlocks.  A refusal is shown and nothing is sent.
 *
 * Benchmarking headless: `--bench-seconds N` runs the real loop (real
 * terminal, e.g. under tmux) for N seconds, then quits and prints on stderr,
 * after the terminal is restored, one line
 *     console-bench: seconds S frames F samples K cpu_s C latency_ms_mean L latency_ms_max M
 * (F redraws, K samples received, C CPU seconds of the process, L and M the
 * mean and worst sample-to-screen delay: from the turn that read samples off
 * the link to the end of the redraw that shows them).  With
 * `--exec "set amp 0.5; set freq 20"` it streams at the rig's rate with the
 * scope and the Bode views live, e.g.
 *     tmux new-session -d -x 120 -y 40 \
 *       'mountlab --db /tmp/b.db --exec "set amp 0.5; set freq 20" --bench-seconds 10 2>/tmp/b.txt'
 */
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <unistd.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/diagnose.h"
#include "core/mount.h"
#include "core/params.h"
#include "core/phasor.h"
#include "core/script.h"
#include "db/store.h"
#include "ui/cli.h"
#include "app/shell.h"
#include "ui/tui.h"
#include "ui/views.h"
#include "ui/console_state.h"

/* ---- the key table: dispatch and help from one source ----------------- */

static const view_key keys[] = {
    {"?  F1", "any", "show or close this help"},
    {"q", "any", "quit (asks first while a sweep runs)"},
    {":", "any", "command line: a script line (set, sweep, wait, note) or a console word"},
    {"1 2 3", "any", "live page, session review, diagnosis"},
    {"Ctrl-L", "any", "repaint the screen"},
    {"Up Down", "live", "select a control"},
    {"Enter", "live", "edit the selected control (Enter applies, Esc cancels)"},
    {"0-9 .", "live", "start typing a new value into the selected control"},
    {"Left Right", "live", "change the test or the spacing"},
    {"s", "live", "start the sweep plan"},
    {"x", "live", "stop the running sweep (coil kept at bias)"},
    {"h", "live", "hold / resume the running sweep"},
    {"Space", "scope", "pause / run the scope"},
    {"c", "scope", "select the channel whose scale the y axis shows"},
    {"+ -", "scope", "zoom the selected channel in / out (fixed scale)"},
    {"a", "scope", "autoscale the selected channel"},
    {"t T", "scope", "fewer / more cycles shown"},
    {"< >", "scope", "move the cursor left / right (shows the readout)"},
    {"Esc", "scope", "hide the cursor"},
    {"b", "bode", "magnitude and phase / real and imaginary parts (K', K'')"},
    {"Up Down", "review", "select a session"},
    {"/", "review", "search notes and events (Enter keeps, Esc clears)"},
    {"Enter", "review", "open the selected session's curves"},
    {"m", "review", "mark the selected session to compare with the opened one"},
    {"n", "review", "add a note to the selected session"},
    {"r", "review", "reload the session list"},
    {"b", "review", "magnitude and phase / real and imaginary parts"},
    {"d", "review", "diagnose the selected session"},
    {"p", "review", "write the opened (or selected) session's HTML report to session-N.html"},
    {"Enter d", "diagnosis", "run the diagnosis on the session shown"},
    {"Up Down", "diagnosis", "select a candidate effect (its curve is overlaid)"},
    {"a", "diagnosis", "adopt the new model (asks first)"},
    {"p", "diagnosis", "write the diagnosed session's HTML report to session-N.html"},
};
#define NKEYS (sizeof keys / sizeof keys[0])

/* The console's own command-line words; every other line goes to the
 * shell, whose grammar is core/script.h's script_commands[] table (the help
 * page lists that table, so it cannot drift from the parser). */
static const char *const console_words[] = {
    "live | review | diag  switch page",
    "search TEXT           filter the session list (review)",
    "open ID               open stored session ID's curves (review)",
    "diagnose [ID]         diagnose session ID (default: the opened or the live one)",
    "compare A B           overlay sessions A and B (review)",
    "report [ID]           write session ID's HTML report (default: the one in view)",
    "help                  this page",
    "quit                  leave (asks first while a sweep runs)",
};
#define NWORDS (sizeof console_words / sizeof console_words[0])
#define NCMDS_MAX 64
static const char *cmd_words[NCMDS_MAX];
static char cmd_text[NCMDS_MAX][160];
static size_t ncmds;

static void build_cmd_words(void)
{
    ncmds = 0;
    for (size_t i = 0; i < script_ncommands && ncmds < NCMDS_MAX - NWORDS; i++) {
        snprintf(cmd_text[ncmds], sizeof cmd_text[0], "%-44s %s", script_commands[i].synopsis,
                 script_commands[i].help);
        cmd_words[ncmds] = cmd_text[ncmds];
        ncmds++;
    }
    for (size_t i = 0; i < NWORDS; i++)
        cmd_words[ncmds++] = console_words[i];
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* Run one command line through the shell; a refusal is shown, not sent. */
static int shell_line(console *c, const char *line)
{
    ml_err e = {0};
    if (shell_command(c->sh, line, &e) != ML_OK) {
        snprintf(c->live.refusal, sizeof c->live.refusal, "%s", e.msg[0] ? e.msg : ml_status_str(e.code));
        console_say(c, TUI_ERR, "refused: %s", c->live.refusal);
        return -1;
    }
    c->live.refusal[0] = 0;
    console_say(c, TUI_OK, "%s", line);
    return 0;
}

/* ---- live data -------------------------------------------------------- */

static mount_test live_test(const console *c)
{
    sweep_progress pg;
    shell_get_progress(c->sh, &pg);
    return pg.now.sp.test;
}

static void refresh_controls(console *c)
{
    sweep_progress pg;
    shell_get_progress(c->sh, &pg);
    c->live.ctl.test = pg.now.sp.test;
    c->live.ctl.bias_a = pg.now.sp.bias_a;
    c->live.ctl.osc_a = pg.now.sp.osc_a;
    c->live.ctl.amp_mm = pg.now.sp.amp_mm;
    c->live.ctl.freq_hz = pg.now.sp.freq_hz;
    c->live.ctl.busy = shell_busy(c->sh);
    c->live.ctl.state = sweep_state_name(pg.state);
    c->live.ctl.held = pg.state == SWEEP_HELD;
    c->live.ctl.steps_done = pg.steps_done;
    c->live.ctl.steps_total = pg.steps_total;
    c->live.ctl.step_freq_hz = pg.step_freq_hz;
    c->live.ctl.remaining_s = pg.remaining_s;
    c->live.ctl.refusal = c->live.refusal[0] ? c->live.refusal : NULL;
}

/* Copy the newest samples the scope window needs (plus trigger slack). */
static void refresh_scope(console *c)
{
    if (c->live.scope.paused)
        return;
    shell_status st;
    shell_get_status(c->sh, &st);
    double f = c->live.ctl.freq_hz, win = view_scope_window(&c->live.scope, f);
    double need_s = win + (f > 0 ? 4.0 / f : 0) + 0.05;
    double rate = st.rate_hz > 0 ? st.rate_hz : 10000;
    size_t want = (size_t)(need_s * rate) + 16;
    if (want > CONSOLE_SCOPE_MAX)
        want = CONSOLE_SCOPE_MAX;
    c->live.nscope = shell_scope(c->sh, c->live.ring, want);
    for (size_t i = 0; i < c->live.nscope; i++) {
        c->live.col[0][i] = c->live.ring[i].t;
        c->live.col[1][i] = c->live.ring[i].force_n;
        c->live.col[2][i] = c->live.ring[i].disp_mm;
        c->live.col[3][i] = c->live.ring[i].current_a;
    }
}

/* The latest run's step results as Bode points. */
static void refresh_bode(console *c)
{
    size_t n = shell_result_count(c->sh);
    int run = 0;
    mount_test t = live_test(c);
    for (size_t i = n; i-- > 0;) {
        const shell_result *r = shell_result_at(c->sh, i);
        if (r) {
            run = r->run_no;
            t = r->test;
            break;
        }
    }
    c->live.npts = 0;
    double lo = c->live.ctl.from_hz, hi = c->live.ctl.to_hz;
    for (size_t i = 0; i < n && c->live.npts < CONSOLE_MAX_PTS; i++) {
        const shell_result *r = shell_result_at(c->sh, i);
        if (!r || !r->ok || r->run_no != run)
            continue;
        c->live.pts[c->live.npts++] = (view_point){r->sp.freq_hz, r->meas, r->se};
        lo = fmin(lo, r->sp.freq_hz);
        hi = fmax(hi, r->sp.freq_hz);
    }
    c->live.bode_run = run;
    c->live.bode_test = t;
    shell_get_model(c->sh, &c->live.params, &c->live.effects, NULL); /* the model in force, as the shell predicts */
    const console_live *l = &c->live;
    console_model_curve(&l->params, &l->effects, t, l->ctl.bias_a > 0 ? l->ctl.bias_a : 1, lo, hi, c->live.model_f,
                        c->live.model_h);
}

/* ---- drawing ---------------------------------------------------------- */

static void draw_title(console *c, int w)
{
    tui_fill(0, 0, w, TUI_SEL, ' ');
    int col = tui_put(0, 0, TUI_SEL, w, " mountlab ");
    static const char *names[] = {" 1 Live ", " 2 Review ", " 3 Diagnosis "};
    for (int p = 0; p < 3; p++)
        col += tui_put(0, col, p == c->page && !c->help.on ? TUI_TITLE : TUI_SEL, w - col, names[p]);
    const char *hint = " ?:help  ::command  q:quit ";
    int hl = (int)strlen(hint);
    if (w - col > hl)
        tui_put(0, w - hl, TUI_SEL, hl, hint);
}

static void draw_bottom(console *c, int w, int h)
{
    shell_status st;
    shell_get_status(c->sh, &st);
    view_status vs = {.port = st.port, .link_up = st.link_up, .rate_hz = st.rate_hz,
                      .samples = st.samples, .crc_errors = st.crc_errors, .dropped = st.dropped,
                      .store_open = st.store_open, .session_id = st.session_id,
                      .paused = c->live.scope.paused};
    view_status_draw((view_rect){h - 2, 0, w, 1}, &vs);
    if (c->cl.on) {
        const char *prompt = c->cl.note ? "note: " : ":";
        int pl = (int)strlen(prompt);
        tui_put(h - 1, 0, TUI_KEY, pl, prompt);
        /* Show the tail when the line is longer than the screen. */
        size_t skip = c->cl.len + pl + 2 > (size_t)w ? c->cl.len + pl + 2 - (size_t)w : 0;
        tui_put(h - 1, pl, TUI_NORMAL, w - pl, c->cl.text + skip);
        tui_cursor(h - 1, pl + (int)(c->cl.len - skip));
        return;
    }
    tui_cursor(-1, 0);
    if (c->confirm_quit)
        tui_put(h - 1, 0, TUI_WARN, w, "A sweep is running: stop it and quit? (y/n)");
    else if (c->diag.confirm_adopt)
        tui_put(h - 1, 0, TUI_WARN, w, "Adopt the diagnosed model as the model in force? (y/n)");
    else if (c->msg[0])
        tui_put(h - 1, 0, c->msg_role, w, c->msg);
    else if (st.last_error[0])
        tui_put(h - 1, 0, TUI_ERR, w, st.last_error);
}

static void draw_live(console *c, int w, int bh)
{
    int cw = w >= 100 ? 28 : 24;
    view_controls_draw((view_rect){1, 0, cw - 1, bh}, &c->live.ctl);
    int rx = cw, rw = w - cw;
    mount_test t = live_test(c);
    int coil = t == TEST_ACTUATOR || t == TEST_PLUNGER;
    double fa = 0;
    if (c->live.ctl.freq_hz > 0) {
        mount_drive d = {.bias_a = c->live.ctl.bias_a, .amp = 0, .h = 0};
        double complex hh =
            mount_response(&c->live.params, &c->live.effects, t, I * 2 * M_PI * c->live.ctl.freq_hz, &d);
        fa = cabs(hh) * (coil ? c->live.ctl.osc_a : c->live.ctl.amp_mm);
    }
    view_scope_data sd = {.n = c->live.nscope, .t = c->live.col[0],
                          .ch = {c->live.col[1], c->live.col[2], c->live.col[3]},
                          .freq_hz = c->live.ctl.freq_hz, .ref = coil ? VIEW_CH_CURR : VIEW_CH_DISP,
                          .model_force_amp = t == TEST_PLUNGER ? 0 : fa};
    char title[64];
    snprintf(title, sizeof title, c->live.bode_run ? "run %d" : "model only", c->live.bode_run);
    view_bode_data bd = {.test = c->live.bode_test, .pts = c->live.pts, .npts = c->live.npts,
                         .model_f = c->live.model_f, .model_h = c->live.model_h, .nmodel = CONSOLE_MODEL_N,
                         .title = title};
    if (w >= 160) {
        int sw = rw / 2;
        view_scope_draw((view_rect){1, rx, sw - 1, bh}, &c->live.scope, &sd);
        view_bode_draw((view_rect){1, rx + sw, rw - sw, bh}, c->bode_mode, &bd);
    } else {
        int sh = bh * 2 / 5;
        if (sh < 7)
            sh = 7;
        view_scope_draw((view_rect){1, rx, rw, sh}, &c->live.scope, &sd);
        view_bode_draw((view_rect){1 + sh, rx, rw, bh - sh}, c->bode_mode, &bd);
    }
}

static void draw_review(console *c, int w, int bh)
{
    if (c->review.stale)
        console_review_load(c);
    c->review.view.search = c->review.search;
    int list_h = c->review.view.open_id > 0 && bh > 14 ? bh * 2 / 5 : bh;
    int used = view_review_draw((view_rect){1, 0, w, list_h}, &c->review.view);
    if (c->review.view.open_id <= 0 || bh - used < 8)
        return;
    view_bode_data bd = {.test = c->review.test, .pts = c->review.pts[0], .npts = c->review.npts[0],
                         .pts2 = c->review.pts[1], .npts2 = c->review.npts[1],
                         .model_f = c->review.model_f, .model_h = c->review.model_h,
                         .nmodel = CONSOLE_MODEL_N, .title = c->review.title,
                         .label1 = c->review.label[0], .label2 = c->review.label[1]};
    if (!c->review.pts[1])
        bd.pts2 = NULL;
    view_bode_draw((view_rect){1 + used, 0, w, bh - used}, c->bode_mode, &bd);
}

static void draw_diag(console *c, int w, int bh)
{
    int used = view_diag_draw((view_rect){1, 0, w, bh}, &c->diag.view);
    if (!c->diag.view.have || bh - used < 8)
        return;
    char title[64];
    snprintf(title, sizeof title, "session %lld: model before and after", c->diag.view.session_id);
    view_bode_data bd = {.test = c->diag.test, .pts = c->diag.pts, .npts = c->diag.npts,
                         .model_f = c->diag.f, .model_h = c->diag.h[0], .nmodel = CONSOLE_MODEL_N,
                         .model2_h = c->diag.h[1], .title = title};
    view_bode_draw((view_rect){1 + used, 0, w, bh - used}, c->bode_mode, &bd);
}

static void draw(console *c)
{
    int w = tui_cols(), h = tui_rows();
    tui_erase();
    if (w < 40 || h < 10) {
        tui_put(0, 0, TUI_WARN, w, "mountlab: the terminal is too small (80x24 or more)");
        tui_flush();
        return;
    }
    int bh = h - 3;
    draw_title(c, w);
    if (c->help.on)
        view_help_draw((view_rect){1, 0, w, bh}, keys, NKEYS, cmd_words, ncmds, c->help.scroll);
    else if (c->page == PAGE_LIVE)
        draw_live(c, w, bh);
    else if (c->page == PAGE_REVIEW)
        draw_review(c, w, bh);
    else
        draw_diag(c, w, bh);
    draw_bottom(c, w, h);
    tui_flush();
    c->frames++;
}

/* ---- input ------------------------------------------------------------ */

static void request_quit(console *c)
{
    if (shell_busy(c->sh)) {
        c->confirm_quit = 1;
        c->dirty = 1;
    } else {
        c->quit = 1;
    }
}

/* Console words of the command line; 0 when the line is not one of them. */
static int console_word(console *c, const char *line)
{
    char w[32] = "", arg[200] = "";
    if (sscanf(line, " %31s %199[^\n]", w, arg) < 1)
        return 1; /* empty line: nothing to do */
    if (!strcmp(w, "quit") || !strcmp(w, "q"))
        request_quit(c);
    else if (!strcmp(w, "live"))
        c->page = PAGE_LIVE;
    else if (!strcmp(w, "review"))
        c->page = PAGE_REVIEW, c->review.stale = 1;
    else if (!strcmp(w, "diag"))
        c->page = PAGE_DIAG;
    else if (!strcmp(w, "diagnose"))
        console_diag_start(c, atoll(arg));
    else if (!strcmp(w, "report"))
        console_report(c, atoll(arg));
    else if (!strcmp(w, "help"))
        c->help.on = 1;
    else if (!strcmp(w, "open") || !strcmp(w, "compare")) {
        long long a = 0, b = 0;
        int n = sscanf(arg, "%lld %lld", &a, &b);
        if (n < 1 || a <= 0 || (!strcmp(w, "compare") && (n < 2 || b <= 0))) {
            console_say(c, TUI_ERR, "usage: open ID | compare A B (session ids)");
            return 1;
        }
        c->page = PAGE_REVIEW;
        c->review.stale = 1;
        c->review.view.open_id = a;
        c->review.view.mark_id = !strcmp(w, "compare") ? b : 0;
        console_review_open(c);
    }
    else if (!strcmp(w, "search")) {
        snprintf(c->review.search, sizeof c->review.search, "%s", arg);
        c->page = PAGE_REVIEW;
        c->review.stale = 1;
    } else
        return 0;
    c->dirty = 1;
    return 1;
}

static void run_cmdline(console *c, const char *line)
{
    if (c->cl.n == 0 || strcmp(c->cl.hist[(c->cl.n - 1) % CONSOLE_HIST], line) != 0) {
        snprintf(c->cl.hist[c->cl.n % CONSOLE_HIST], sizeof c->cl.hist[0], "%s", line);
        c->cl.n++;
    }
    if (!console_word(c, line))
        shell_line(c, line);
}

static void key_cmdline(console *c, int k)
{
    if (k == TUI_KEY_ESC) {
        c->cl.on = 0;
        c->cl.note = 0;
    } else if (k == TUI_KEY_ENTER) {
        c->cl.on = 0;
        c->cl.text[c->cl.len] = 0;
        if (c->cl.note)
            console_review_note(c, c->cl.text);
        else
            run_cmdline(c, c->cl.text);
        c->cl.note = 0;
    } else if (k == TUI_KEY_BACKSPACE) {
        if (c->cl.len)
            c->cl.text[--c->cl.len] = 0;
        else
            c->cl.on = 0;
    } else if (k == TUI_KEY_UP || k == TUI_KEY_DOWN) {
        int first = c->cl.n > CONSOLE_HIST ? c->cl.n - CONSOLE_HIST : 0;
        c->cl.pos += k == TUI_KEY_UP ? -1 : 1;
        if (c->cl.pos < first)
            c->cl.pos = first;
        if (c->cl.pos >= c->cl.n) {
            c->cl.pos = c->cl.n;
            c->cl.text[0] = 0;
        } else {
            snprintf(c->cl.text, sizeof c->cl.text, "%s", c->cl.hist[c->cl.pos % CONSOLE_HIST]);
        }
        c->cl.len = strlen(c->cl.text);
    } else if (k >= 0x20 && k < 0x7f && c->cl.len + 1 < sizeof c->cl.text) {
        c->cl.text[c->cl.len++] = (char)k;
        c->cl.text[c->cl.len] = 0;
    }
}

/* Apply the typed value of the selected control. */
static void commit_field(console *c)
{
    view_controls *v = &c->live.ctl;
    v->editing = 0;
    double x;
    if (params_parse_double(v->edit, &x) != 0) {
        snprintf(c->live.refusal, sizeof c->live.refusal, "'%s' is not a number", v->edit);
        console_say(c, TUI_ERR, "refused: %s", c->live.refusal);
        return;
    }
    char line[128];
    switch (v->sel) {
    case VIEW_F_BIAS: snprintf(line, sizeof line, "set bias %s", v->edit); break;
    case VIEW_F_OSC: snprintf(line, sizeof line, "set osc %s", v->edit); break;
    case VIEW_F_AMP: snprintf(line, sizeof line, "set amp %s", v->edit); break;
    case VIEW_F_FREQ: snprintf(line, sizeof line, "set freq %s", v->edit); break;
    case VIEW_F_FROM:
    case VIEW_F_TO:
        if (!(x > 0)) {
            snprintf(c->live.refusal, sizeof c->live.refusal, "a sweep frequency must be positive");
            console_say(c, TUI_ERR, "refused: %s", c->live.refusal);
            return;
        }
        *(v->sel == VIEW_F_FROM ? &v->from_hz : &v->to_hz) = x;
        c->live.refusal[0] = 0;
        return;
    case VIEW_F_POINTS:
        if (x < 1 || x > SWEEP_MAX_FREQ || x != floor(x)) {
            snprintf(c->live.refusal, sizeof c->live.refusal, "points must be a whole number in 1..%d",
                     SWEEP_MAX_FREQ);
            console_say(c, TUI_ERR, "refused: %s", c->live.refusal);
            return;
        }
        v->points = (int)x;
        c->live.refusal[0] = 0;
        return;
    default: return;
    }
    shell_line(c, line);
}

static void start_sweep(console *c)
{
    char line[160];
    snprintf(line, sizeof line, "sweep %s %g %g %d %s", mount_test_name(c->live.ctl.test), c->live.ctl.from_hz,
             c->live.ctl.to_hz, c->live.ctl.points, c->live.ctl.log_spacing ? "log" : "lin");
    shell_line(c, line);
}

static void key_scope(console *c, int k)
{
    view_scope_state *s = &c->live.scope;
    switch (k) {
    case ' ': s->paused = !s->paused; break;
    case 'c': s->sel = (s->sel + 1) % VIEW_NCH; break;
    case '+':
    case '=':
    case '-': {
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
        break;
    }
    case 'a': s->autoscale[s->sel] = 1; break;
    case 't': s->cycles = s->cycles > 1 ? s->cycles / 2 : 1; break;
    case 'T': s->cycles = s->cycles < 50 ? s->cycles * 2 : 50; break;
    case '<':
    case '>':
        s->cursor_on = 1;
        s->cursor += k == '<' ? -0.02 : 0.02;
        s->cursor = s->cursor < 0 ? 0 : s->cursor > 1 ? 1 : s->cursor;
        break;
    case TUI_KEY_ESC: s->cursor_on = 0; break;
    case 'b': c->bode_mode = (c->bode_mode + 1) % VIEW_BODE_MODES; break;
    default: return;
    }
    c->dirty = 1;
}

static void key_live(console *c, int k)
{
    view_controls *v = &c->live.ctl;
    if (v->editing) {
        size_t n = strlen(v->edit);
        if (k == TUI_KEY_ENTER)
            commit_field(c);
        else if (k == TUI_KEY_ESC)
            v->editing = 0;
        else if (k == TUI_KEY_BACKSPACE && n > 0)
            v->edit[n - 1] = 0;
        else if (((k >= '0' && k <= '9') || k == '.' || k == '-' || k == 'e') && n + 1 < sizeof v->edit)
            v->edit[n] = (char)k, v->edit[n + 1] = 0;
        c->dirty = 1;
        return;
    }
    int numeric = v->sel != VIEW_F_TEST && v->sel != VIEW_F_SPACING;
    switch (k) {
    case TUI_KEY_UP: v->sel = (v->sel + VIEW_F_COUNT - 1) % VIEW_F_COUNT; break;
    case TUI_KEY_DOWN: v->sel = (v->sel + 1) % VIEW_F_COUNT; break;
    case TUI_KEY_LEFT:
    case TUI_KEY_RIGHT:
    case TUI_KEY_ENTER:
        if (v->sel == VIEW_F_TEST) {
            int d = k == TUI_KEY_LEFT ? TEST_RIG_COUNT - 1 : 1;
            char line[64];
            snprintf(line, sizeof line, "set test %s",
                     mount_test_name((mount_test)((v->test + d) % TEST_RIG_COUNT)));
            shell_line(c, line);
        } else if (v->sel == VIEW_F_SPACING) {
            v->log_spacing = !v->log_spacing;
        } else if (k == TUI_KEY_ENTER) {
            v->editing = 1;
            v->edit[0] = 0;
        }
        break;
    case 's': start_sweep(c); break;
    case 'x':
        if (v->busy) {
            shell_stop(c->sh);
            console_say(c, TUI_WARN, "sweep stopped: excitation off, coil kept at bias");
        }
        break;
    case 'h':
        if (v->busy && v->held) {
            shell_resume(c->sh);
            console_say(c, TUI_OK, "resumed");
        } else {
            shell_hold(c->sh);
            console_say(c, TUI_WARN, "held: excitation off until h again");
        }
        break;
    default:
        if (numeric && ((k >= '0' && k <= '9') || k == '.')) {
            v->editing = 1;
            v->edit[0] = (char)k;
            v->edit[1] = 0;
            break;
        }
        key_scope(c, k);
        return;
    }
    c->dirty = 1;
}

static void key_review(console *c, int k)
{
    view_review *v = &c->review.view;
    if (v->searching) {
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
        c->dirty = 1;
        return;
    }
    switch (k) {
    case TUI_KEY_UP: if (v->sel > 0) v->sel--; break;
    case TUI_KEY_DOWN: if (v->sel + 1 < v->n) v->sel++; break;
    case '/': v->searching = 1; break;
    case TUI_KEY_ENTER: if (v->n) { v->open_id = v->s[v->sel].id; console_review_open(c); } break;
    case 'm':
        if (v->n) {
            v->mark_id = v->mark_id == v->s[v->sel].id ? 0 : v->s[v->sel].id;
            console_review_open(c);
        }
        break;
    case 'n': if (v->n) { c->cl.note = 1; c->cl.on = 1; c->cl.len = 0; c->cl.text[0] = 0; } break;
    case 'r': c->review.stale = 1; break;
    case 'b': c->bode_mode = (c->bode_mode + 1) % VIEW_BODE_MODES; break;
    case 'd': if (v->n) console_diag_start(c, v->s[v->sel].id); break;
    case 'p': console_report(c, 0); break;
    default: return;
    }
    c->dirty = 1;
}

static void key_diag(console *c, int k)
{
    view_diag *d = &c->diag.view;
    switch (k) {
    case TUI_KEY_UP: if (d->sel > 0) d->sel--; break;
    case TUI_KEY_DOWN: if (d->sel + 1 < d->ncand) d->sel++; break;
    case TUI_KEY_ENTER:
    case 'd': console_diag_start(c, d->session_id); break;
    case 'p': console_report(c, d->session_id); break;
    case 'a':
        if (c->diag.have_rep && !d->adopted)
            c->diag.confirm_adopt = 1;
        break;
    case 'b': c->bode_mode = (c->bode_mode + 1) % VIEW_BODE_MODES; break;
    default: return;
    }
    c->dirty = 1;
}

static void on_key(console *c, int k)
{
    c->dirty = 1;
    if (c->confirm_quit) {
        if (k == 'y' || k == 'Y') {
            shell_stop(c->sh);
            c->quit = 1;
        }
        c->confirm_quit = 0;
        return;
    }
    if (c->diag.confirm_adopt) {
        if (k == 'y' || k == 'Y')
            console_diag_adopt(c);
        c->diag.confirm_adopt = 0;
        return;
    }
    if (c->cl.on) {
        key_cmdline(c, k);
        return;
    }
    if (c->help.on) {
        if (k == TUI_KEY_UP && c->help.scroll > 0)
            c->help.scroll--;
        else if (k == TUI_KEY_DOWN)
            c->help.scroll++;
        else if (k == '?' || k == TUI_KEY_ESC || k == TUI_KEY_F1 || k == 'q')
            c->help.on = 0;
        return;
    }
    int editing = c->live.ctl.editing || c->review.view.searching;
    if (!editing) {
        switch (k) {
        case '?': case TUI_KEY_F1: c->help.on = 1; c->help.scroll = 0; return;
        case 'q': request_quit(c); return;
        case ':': c->cl.on = 1; c->cl.len = 0; c->cl.text[0] = 0; c->cl.pos = c->cl.n; return;
        case '1': c->page = PAGE_LIVE; return;
        case '2': c->page = PAGE_REVIEW; c->review.stale = 1; return;
        case '3': c->page = PAGE_DIAG; return;
        case 12: tui_repaint(); return; /* Ctrl-L */
        case TUI_KEY_RESIZE: return; /* already applied; c->dirty is set */
        default: break;
        }
    }
    if (c->page == PAGE_LIVE)
        key_live(c, k);
    else if (c->page == PAGE_REVIEW)
        key_review(c, k);
    else
        key_diag(c, k);
}

/* ---- setup and the loop ----------------------------------------------- */

static int parse_args(console *c, int argc, char **argv, const char **exec)
{
    for (int i = 0; i < argc; i++) {
        if (!strcmp(argv[i], "--ascii"))
            c->ascii = 1;
        else if (!strcmp(argv[i], "--mono"))
            c->mono = 1;
        else if (!strcmp(argv[i], "--exec") && i + 1 < argc)
            *exec = argv[++i];
        else if (!strcmp(argv[i], "--bench-seconds") && i + 1 < argc) {
            if (cli_number("console", "--bench-seconds", argv[++i], &c->bench_s) != 0 ||
                c->bench_s <= 0)
                return cli_usage("console", "--bench-seconds needs a positive number of seconds");
        } else
            return cli_usage("console", "unknown option '%s' (--ascii, --mono, --exec LINES, "
                                        "--bench-seconds N)", argv[i]);
    }
    return 0;
}

/* --exec "a; b; c": each line through the command line, in order, each
 * once the previous one's program has ended (a set-point line is a short
 * program: the rig acknowledges it). */
static void run_exec(console *c)
{
    while (c->exec && *c->exec && !shell_busy(c->sh)) {
        const char *end = strchr(c->exec, ';');
        size_t n = end ? (size_t)(end - c->exec) : strlen(c->exec);
        char line[256];
        snprintf(line, sizeof line, "%.*s", (int)(n < sizeof line ? n : sizeof line - 1), c->exec);
        c->exec += n + (end ? 1 : 0);
        char *l = line;
        while (*l == ' ')
            l++;
        if (*l)
            run_cmdline(c, l);
    }
}

static void console_init(console *c)
{
    memset(c, 0, sizeof *c);
    view_scope_state_init(&c->live.scope);
    c->live.ctl.test = TEST_STIFFNESS;
    c->live.ctl.from_hz = 5;
    c->live.ctl.to_hz = 50;
    c->live.ctl.points = 8;
    c->live.ctl.log_spacing = 1;
    c->live.ctl.sel = VIEW_F_BIAS;
    c->live.params = params_nominal();
    c->live.effects = effects_none();
    c->live.bode_test = TEST_STIFFNESS;
    c->review.stale = 1;
    c->diag.view.status = "no diagnosis yet: Enter diagnoses the opened (review) or the live session";
    c->diag.job.pipe[0] = c->diag.job.pipe[1] = -1;
    c->review.job.pipe[0] = c->review.job.pipe[1] = -1;
    c->dirty = 1;
}

/* The shell's writer answered one of the console's requests. */
static void on_stored(console *c)
{
    shell_write w;
    shell_get_write(c->sh, &w);
    c->dirty = 1;
    if (w.kind != SHELL_WRITE_NOTE) {
        console_diag_stored(c, &w);
        return;
    }
    if (w.status != ML_OK) {
        console_say(c, TUI_ERR, "note: %s", w.error);
        return;
    }
    console_say(c, TUI_OK, "note added to session %lld", w.session);
    c->review.stale = 1;
    if (c->review.view.open_id == w.session)
        console_review_open(c);
}

static int loop(console *c, double t_end)
{
    double next_frame = 0;
    ml_err e = {0};
    unsigned long long samples0 = 0;
    shell_status st;
    shell_get_status(c->sh, &st);
    samples0 = st.samples;
    double t0 = now_s();
    double unshown = 0; /* when samples not yet on screen were read, 0 if none */
    while (!c->quit) {
        double now = now_s();
        int timeout = CONSOLE_IDLE_MS;
        if (c->dirty)
            timeout = next_frame > now ? (int)((next_frame - now) * 1e3) + 1 : 0;
        if (t_end > 0 && (t_end - now) * 1e3 < timeout)
            timeout = t_end > now ? (int)((t_end - now) * 1e3) + 1 : 0;
        struct pollfd extra[4] = {{tui_input_fd(), POLLIN, 0}, {tui_signal_fd(), POLLIN, 0},
                                  {c->diag.job.pipe[0], POLLIN, 0}, {c->review.job.pipe[0], POLLIN, 0}};
        unsigned fl = shell_poll(c->sh, timeout, extra, 4, &e);
        if (extra[2].revents & POLLIN) {
            console_diag_finish(c);
            c->dirty = 1;
        }
        if (extra[3].revents & POLLIN)
            console_review_finish(c);
        if (fl & SHELL_STORED)
            on_stored(c);
        unsigned sig = tui_signals();
        if (sig & TUI_SIG_QUIT) {
            shell_stop(c->sh);
            break;
        }
        if (sig & TUI_SIG_INTR)
            request_quit(c);
        if (sig & TUI_SIG_RESIZE) {
            tui_resize();
            c->dirty = 1;
        }
        for (int k; (k = tui_key()) != TUI_KEY_NONE;)
            on_key(c, k);
        if (c->exec)
            run_exec(c);
        if (fl & (SHELL_SAMPLES | SHELL_STEP | SHELL_STATE | SHELL_EVENT | SHELL_FINISHED))
            c->dirty = 1;
        if ((fl & SHELL_SAMPLES) && unshown == 0)
            unshown = now_s();
        if (fl & SHELL_FINISHED) {
            ml_err pe = {0};
            sweep_progress pg;
            shell_get_progress(c->sh, &pg);
            if (shell_program_status(c->sh, &pe) != ML_OK)
                console_say(c, TUI_ERR, "program ended: %s", pe.msg[0] ? pe.msg : ml_status_str(pe.code));
            else if (pg.steps_total > 0)
                console_say(c, TUI_OK, "sweep done: %d steps", pg.steps_done);
        }
        now = now_s();
        if (t_end > 0 && now >= t_end)
            break;
        if (c->dirty && now >= next_frame) {
            refresh_controls(c);
            refresh_scope(c);
            refresh_bode(c);
            draw(c);
            c->dirty = 0;
            next_frame = now + CONSOLE_FRAME_MS / 1e3;
            if (unshown > 0) { /* sample-to-screen: read from the link to drawn */
                double lat = now_s() - unshown;
                c->lat_sum += lat;
                c->lat_n++;
                if (lat > c->lat_max)
                    c->lat_max = lat;
                unshown = 0;
            }
        }
    }
    shell_get_status(c->sh, &st);
    if (t_end > 0) {
        c->bench_s = now_s() - t0;
        c->live.nscope = (size_t)(st.samples - samples0); /* reported after the terminal is back */
    }
    return 0;
}

int console_main(cli_ctx *cx, int argc, char **argv)
{
    static console con;
    console *c = &con;
    console_init(c);
    build_cmd_words();
    const char *exec = NULL;
    int rc = parse_args(c, argc, argv, &exec); /* main passes the options only */
    if (rc)
        return rc;
    ml_err e = {0};
    const char *db = cli_db_path(cx, &e);
    if (!db)
        return cli_fail(&e);
    shell_opts o = shell_opts_default();
    o.port = cx->port;
    o.db_path = db;
    c->db_path = db;
    c->sh = shell_new(&o, &e);
    if (!c->sh)
        return cli_fail(&e);
    c->live.ring = malloc(sizeof *c->live.ring * CONSOLE_SCOPE_MAX);
    for (int k = 0; k < 4; k++)
        c->live.col[k] = malloc(sizeof(double) * CONSOLE_SCOPE_MAX);
    if (!c->live.ring || !c->live.col[0] || !c->live.col[1] || !c->live.col[2] || !c->live.col[3]) {
        shell_free(c->sh);
        ml_err_set(&e, ML_ENOMEM, "console: out of memory for the scope buffer");
        return cli_fail(&e);
    }
    if (pipe(c->diag.job.pipe) != 0 || pipe(c->review.job.pipe) != 0) {
        shell_free(c->sh);
        ml_err_set(&e, ML_EIO, "console: cannot create the worker pipe");
        return cli_fail(&e);
    }
    tui_opts to = {.ascii = c->ascii, .mono = c->mono};
    if (tui_open(&to, &e) != ML_OK) {
        shell_free(c->sh);
        return cli_fail(&e);
    }
    /* Re-assert the present bias: nothing moves, but the engine switches
     * the stream on, so the scope is live from the start. */
    sweep_progress pg;
    shell_get_progress(c->sh, &pg);
    char line[64];
    snprintf(line, sizeof line, "set bias %.6g", pg.now.sp.bias_a);
    shell_line(c, line);
    c->msg[0] = 0;
    c->exec = exec;
    /* The live curves use the adopted model, as the shell's predictions do. */
    shell_get_model(c->sh, &c->live.params, &c->live.effects, NULL);
    double bench = c->bench_s;
    clock_t cpu0 = clock();
    loop(c, bench > 0 ? now_s() + bench : 0);
    tui_close();
    if (c->diag.job.running) /* a diagnosis still fitting: let it finish, it holds no rig */
        pthread_join(c->diag.job.th, NULL);
    if (c->review.job.running) {
        pthread_join(c->review.job.th, NULL);
        free(c->review.job.pts[0]);
        free(c->review.job.pts[1]);
        free(c->review.job.notes);
    }
    free(c->diag.job.pts);
    close(c->diag.job.pipe[0]);
    close(c->diag.job.pipe[1]);
    close(c->review.job.pipe[0]);
    close(c->review.job.pipe[1]);
    shell_free(c->sh);
    store_close(c->review.st);
    free(c->diag.pts);
    free(c->review.sessions);
    free(c->review.notes);
    free(c->review.pts[0]);
    free(c->review.pts[1]);
    if (bench > 0)
        fprintf(stderr,
                "console-bench: seconds %.2f frames %lu samples %zu cpu_s %.3f latency_ms_mean %.2f "
                "latency_ms_max %.2f\n",
                c->bench_s, c->frames, c->live.nscope, (double)(clock() - cpu0) / CLOCKS_PER_SEC,
                c->lat_n ? 1e3 * c->lat_sum / c->lat_n : NAN, 1e3 * c->lat_max);
    free(c->live.ring);
    for (int k = 0; k < 4; k++)
        free(c->live.col[k]);
    return 0;
}
