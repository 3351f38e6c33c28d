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
#include "ui/console.h"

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
    {"Enter d", "diagnosis", "run the diagnosis on the session shown"},
    {"Up Down", "diagnosis", "select a candidate effect (its curve is overlaid)"},
    {"a", "diagnosis", "adopt the new model (asks first)"},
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

void console_say(console *c, int role, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(c->msg, sizeof c->msg, fmt, ap);
    va_end(ap);
    c->msg_role = role;
    c->dirty = 1;
}

/* Run one command line through the shell; a refusal is shown, not sent. */
static int shell_line(console *c, const char *line)
{
    ml_err e = {0};
    if (shell_command(c->sh, line, &e) != ML_OK) {
        snprintf(c->refusal, sizeof c->refusal, "%s", e.msg[0] ? e.msg : ml_status_str(e.code));
        console_say(c, TUI_ERR, "refused: %s", c->refusal);
        return -1;
    }
    c->refusal[0] = 0;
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
    c->ctl.test = pg.now.sp.test;
    c->ctl.bias_a = pg.now.sp.bias_a;
    c->ctl.osc_a = pg.now.sp.osc_a;
    c->ctl.amp_mm = pg.now.sp.amp_mm;
    c->ctl.freq_hz = pg.now.sp.freq_hz;
    c->ctl.busy = shell_busy(c->sh);
    c->ctl.state = sweep_state_name(pg.state);
    c->ctl.steps_done = pg.steps_done;
    c->ctl.steps_total = pg.steps_total;
    c->ctl.step_freq_hz = pg.step_freq_hz;
    c->ctl.remaining_s = pg.remaining_s;
    c->ctl.refusal = c->refusal[0] ? c->refusal : NULL;
}

/* Copy the newest samples the scope window needs (plus trigger slack). */
static void refresh_scope(console *c)
{
    if (c->scope.paused)
        return;
    shell_status st;
    shell_get_status(c->sh, &st);
    double f = c->ctl.freq_hz, win = view_scope_window(&c->scope, f);
    double need_s = win + (f > 0 ? 4.0 / f : 0) + 0.05;
    double rate = st.rate_hz > 0 ? st.rate_hz : 10000;
    size_t want = (size_t)(need_s * rate) + 16;
    if (want > CONSOLE_SCOPE_MAX)
        want = CONSOLE_SCOPE_MAX;
    c->nscope = shell_scope(c->sh, c->ring, want);
    for (size_t i = 0; i < c->nscope; i++) {
        c->col[0][i] = c->ring[i].t;
        c->col[1][i] = c->ring[i].force_n;
        c->col[2][i] = c->ring[i].disp_mm;
        c->col[3][i] = c->ring[i].current_a;
    }
}

/* The model's curve for test t over [lo, hi] Hz at the present drive. */
static void model_curve(console *c, mount_test t, double lo, double hi)
{
    if (!(lo > 0) || !(hi > lo)) {
        lo = 1;
        hi = 100;
    }
    mount_drive d = {.bias_a = c->ctl.bias_a > 0 ? c->ctl.bias_a : 1, .amp = 0, .h = 0};
    for (int i = 0; i < CONSOLE_MODEL_N; i++) {
        double f = lo * pow(hi / lo, i / (double)(CONSOLE_MODEL_N - 1));
        c->model_f[i] = f;
        c->model_h[i] = mount_response(&c->params, &c->effects, t, I * 2 * M_PI * f, &d);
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
    c->npts = 0;
    double lo = c->ctl.from_hz, hi = c->ctl.to_hz;
    for (size_t i = 0; i < n && c->npts < CONSOLE_MAX_PTS; i++) {
        const shell_result *r = shell_result_at(c->sh, i);
        if (!r || !r->ok || r->run_no != run)
            continue;
        c->pts[c->npts++] = (view_point){r->sp.freq_hz, r->meas, r->se};
        lo = fmin(lo, r->sp.freq_hz);
        hi = fmax(hi, r->sp.freq_hz);
    }
    c->bode_run = run;
    c->bode_test = t;
    model_curve(c, t, lo, hi);
}

/* ---- drawing ---------------------------------------------------------- */

static void draw_title(console *c, int w)
{
    tui_fill(0, 0, w, TUI_SEL, ' ');
    int col = tui_put(0, 0, TUI_SEL, w, " mountlab ");
    static const char *names[] = {" 1 Live ", " 2 Review ", " 3 Diagnosis "};
    for (int p = 0; p < 3; p++)
        col += tui_put(0, col, p == c->page && !c->help ? TUI_TITLE : TUI_SEL, w - col, names[p]);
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
                      .paused = c->scope.paused};
    view_status_draw((view_rect){h - 2, 0, w, 1}, &vs);
    if (c->cmd_on) {
        const char *prompt = c->note_on ? "note: " : ":";
        int pl = (int)strlen(prompt);
        tui_put(h - 1, 0, TUI_KEY, pl, prompt);
        /* Show the tail when the line is longer than the screen. */
        size_t skip = c->cmd_len + pl + 2 > (size_t)w ? c->cmd_len + pl + 2 - (size_t)w : 0;
        tui_put(h - 1, pl, TUI_NORMAL, w - pl, c->cmd + skip);
        tui_cursor(h - 1, pl + (int)(c->cmd_len - skip));
        return;
    }
    tui_cursor(-1, 0);
    if (c->confirm_quit)
        tui_put(h - 1, 0, TUI_WARN, w, "A sweep is running: stop it and quit? (y/n)");
    else if (c->confirm_adopt)
        tui_put(h - 1, 0, TUI_WARN, w, "Adopt the diagnosed model as the model in force? (y/n)");
    else if (c->msg[0])
        tui_put(h - 1, 0, c->msg_role, w, c->msg);
    else if (st.last_error[0])
        tui_put(h - 1, 0, TUI_ERR, w, st.last_error);
}

static void draw_live(console *c, int w, int bh)
{
    int cw = w >= 100 ? 28 : 24;
    view_controls_draw((view_rect){1, 0, cw - 1, bh}, &c->ctl);
    int rx = cw, rw = w - cw;
    mount_test t = live_test(c);
    int coil = t == TEST_ACTUATOR || t == TEST_PLUNGER;
    double fa = 0;
    if (c->ctl.freq_hz > 0) {
        mount_drive d = {.bias_a = c->ctl.bias_a, .amp = 0, .h = 0};
        double complex hh = mount_response(&c->params, &c->effects, t, I * 2 * M_PI * c->ctl.freq_hz, &d);
        fa = cabs(hh) * (coil ? c->ctl.osc_a : c->ctl.amp_mm);
    }
    view_scope_data sd = {.n = c->nscope, .t = c->col[0],
                          .ch = {c->col[1], c->col[2], c->col[3]},
                          .freq_hz = c->ctl.freq_hz, .ref = coil ? VIEW_CH_CURR : VIEW_CH_DISP,
                          .model_force_amp = t == TEST_PLUNGER ? 0 : fa};
    char title[64];
    snprintf(title, sizeof title, c->bode_run ? "run %d" : "model only", c->bode_run);
    view_bode_data bd = {.test = c->bode_test, .pts = c->pts, .npts = c->npts,
                         .model_f = c->model_f, .model_h = c->model_h, .nmodel = CONSOLE_MODEL_N,
                         .title = title};
    if (w >= 160) {
        int sw = rw / 2;
        view_scope_draw((view_rect){1, rx, sw - 1, bh}, &c->scope, &sd);
        view_bode_draw((view_rect){1, rx + sw, rw - sw, bh}, c->bode_mode, &bd);
    } else {
        int sh = bh * 2 / 5;
        if (sh < 7)
            sh = 7;
        view_scope_draw((view_rect){1, rx, rw, sh}, &c->scope, &sd);
        view_bode_draw((view_rect){1 + sh, rx, rw, bh - sh}, c->bode_mode, &bd);
    }
}

static void draw_review(console *c, int w, int bh)
{
    if (c->rv_stale)
        console_review_load(c);
    c->rv.search = c->rv_search;
    int list_h = c->rv.open_id > 0 && bh > 14 ? bh * 2 / 5 : bh;
    int used = view_review_draw((view_rect){1, 0, w, list_h}, &c->rv);
    if (c->rv.open_id <= 0 || bh - used < 8)
        return;
    view_bode_data bd = {.test = c->rv_test, .pts = c->rv_pts[0], .npts = c->rv_npts[0],
                         .pts2 = c->rv_pts[1], .npts2 = c->rv_npts[1],
                         .model_f = c->rv_model_f, .model_h = c->rv_model_h,
                         .nmodel = CONSOLE_MODEL_N, .title = c->rv_title,
                         .label1 = c->rv_label[0], .label2 = c->rv_label[1]};
    if (!c->rv_pts[1])
        bd.pts2 = NULL;
    view_bode_draw((view_rect){1 + used, 0, w, bh - used}, c->bode_mode, &bd);
}

static void draw_diag(console *c, int w, int bh)
{
    int used = view_diag_draw((view_rect){1, 0, w, bh}, &c->dg);
    if (!c->dg.have || bh - used < 8)
        return;
    char title[64];
    snprintf(title, sizeof title, "session %lld: model before and after", c->dg.session_id);
    view_bode_data bd = {.test = c->dg_test, .pts = c->dg_pts, .npts = c->dg_npts,
                         .model_f = c->dg_f, .model_h = c->dg_h[0], .nmodel = CONSOLE_MODEL_N,
                         .model2_h = c->dg_h[1], .title = title};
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
    if (c->help)
        view_help_draw((view_rect){1, 0, w, bh}, keys, NKEYS, cmd_words, ncmds, c->help_scroll);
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
        c->page = PAGE_REVIEW, c->rv_stale = 1;
    else if (!strcmp(w, "diag"))
        c->page = PAGE_DIAG;
    else if (!strcmp(w, "diagnose"))
        console_diag_start(c, atoll(arg));
    else if (!strcmp(w, "help"))
        c->help = 1;
    else if (!strcmp(w, "open") || !strcmp(w, "compare")) {
        long long a = 0, b = 0;
        int n = sscanf(arg, "%lld %lld", &a, &b);
        if (n < 1 || a <= 0 || (!strcmp(w, "compare") && (n < 2 || b <= 0))) {
            console_say(c, TUI_ERR, "usage: open ID | compare A B (session ids)");
            return 1;
        }
        c->page = PAGE_REVIEW;
        c->rv_stale = 1;
        c->rv.open_id = a;
        c->rv.mark_id = !strcmp(w, "compare") ? b : 0;
        console_review_open(c);
    }
    else if (!strcmp(w, "search")) {
        snprintf(c->rv_search, sizeof c->rv_search, "%s", arg);
        c->page = PAGE_REVIEW;
        c->rv_stale = 1;
    } else
        return 0;
    c->dirty = 1;
    return 1;
}

static void run_cmdline(console *c, const char *line)
{
    if (c->nhist == 0 || strcmp(c->hist[(c->nhist - 1) % CONSOLE_HIST], line) != 0) {
        snprintf(c->hist[c->nhist % CONSOLE_HIST], sizeof c->hist[0], "%s", line);
        c->nhist++;
    }
    if (!console_word(c, line))
        shell_line(c, line);
}

static void key_cmdline(console *c, int k)
{
    if (k == TUI_KEY_ESC) {
        c->cmd_on = 0;
        c->note_on = 0;
    } else if (k == TUI_KEY_ENTER) {
        c->cmd_on = 0;
        c->cmd[c->cmd_len] = 0;
        if (c->note_on)
            console_review_note(c, c->cmd);
        else
            run_cmdline(c, c->cmd);
        c->note_on = 0;
    } else if (k == TUI_KEY_BACKSPACE) {
        if (c->cmd_len)
            c->cmd[--c->cmd_len] = 0;
        else
            c->cmd_on = 0;
    } else if (k == TUI_KEY_UP || k == TUI_KEY_DOWN) {
        int first = c->nhist > CONSOLE_HIST ? c->nhist - CONSOLE_HIST : 0;
        c->hist_pos += k == TUI_KEY_UP ? -1 : 1;
        if (c->hist_pos < first)
            c->hist_pos = first;
        if (c->hist_pos >= c->nhist) {
            c->hist_pos = c->nhist;
            c->cmd[0] = 0;
        } else {
            snprintf(c->cmd, sizeof c->cmd, "%s", c->hist[c->hist_pos % CONSOLE_HIST]);
        }
        c->cmd_len = strlen(c->cmd);
    } else if (k >= 0x20 && k < 0x7f && c->cmd_len + 1 < sizeof c->cmd) {
        c->cmd[c->cmd_len++] = (char)k;
        c->cmd[c->cmd_len] = 0;
    }
}

/* Apply the typed value of the selected control. */
static void commit_field(console *c)
{
    view_controls *v = &c->ctl;
    v->editing = 0;
    double x;
    if (params_parse_double(v->edit, &x) != 0) {
        snprintf(c->refusal, sizeof c->refusal, "'%s' is not a number", v->edit);
        console_say(c, TUI_ERR, "refused: %s", c->refusal);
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
            snprintf(c->refusal, sizeof c->refusal, "a sweep frequency must be positive");
            console_say(c, TUI_ERR, "refused: %s", c->refusal);
            return;
        }
        *(v->sel == VIEW_F_FROM ? &v->from_hz : &v->to_hz) = x;
        c->refusal[0] = 0;
        return;
    case VIEW_F_POINTS:
        if (x < 1 || x > SWEEP_MAX_FREQ || x != floor(x)) {
            snprintf(c->refusal, sizeof c->refusal, "points must be a whole number in 1..%d",
                     SWEEP_MAX_FREQ);
            console_say(c, TUI_ERR, "refused: %s", c->refusal);
            return;
        }
        v->points = (int)x;
        c->refusal[0] = 0;
        return;
    default: return;
    }
    shell_line(c, line);
}

static void start_sweep(console *c)
{
    char line[160];
    snprintf(line, sizeof line, "sweep %s %g %g %d %s", mount_test_name(c->ctl.test), c->ctl.from_hz,
             c->ctl.to_hz, c->ctl.points, c->ctl.log_spacing ? "log" : "lin");
    shell_line(c, line);
}

static void key_scope(console *c, int k)
{
    view_scope_state *s = &c->scope;
    switch (k) {
    case ' ': s->paused = !s->paused; break;
    case 'c': s->sel = (s->sel + 1) % VIEW_NCH; break;
    case '+':
    case '=':
    case '-': {
        /* Leave autoscale at the span it showed, then zoom by 2. */
        if (s->autoscale[s->sel] && c->nscope > 1) {
            const double *v = c->col[1 + s->sel];
            double lo = INFINITY, hi = -INFINITY;
            for (size_t i = 0; i < c->nscope; i++) {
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
    view_controls *v = &c->ctl;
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
        if (v->busy && strcmp(v->state ? v->state : "", "held") == 0) {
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
    view_review *v = &c->rv;
    if (v->searching) {
        size_t n = strlen(c->rv_search);
        c->rv_stale = 1;
        if (k == TUI_KEY_ENTER)
            v->searching = 0;
        else if (k == TUI_KEY_ESC)
            v->searching = 0, c->rv_search[0] = 0;
        else if (k == TUI_KEY_BACKSPACE && n)
            c->rv_search[n - 1] = 0;
        else if (k >= 0x20 && k < 0x7f && n + 1 < sizeof c->rv_search)
            c->rv_search[n] = (char)k, c->rv_search[n + 1] = 0;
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
    case 'n': if (v->n) { c->note_on = 1; c->cmd_on = 1; c->cmd_len = 0; c->cmd[0] = 0; } break;
    case 'r': c->rv_stale = 1; break;
    case 'b': c->bode_mode = (c->bode_mode + 1) % VIEW_BODE_MODES; break;
    case 'd': if (v->n) console_diag_start(c, v->s[v->sel].id); break;
    default: return;
    }
    c->dirty = 1;
}

static void key_diag(console *c, int k)
{
    view_diag *d = &c->dg;
    switch (k) {
    case TUI_KEY_UP: if (d->sel > 0) d->sel--; break;
    case TUI_KEY_DOWN: if (d->sel + 1 < d->ncand) d->sel++; break;
    case TUI_KEY_ENTER:
    case 'd': console_diag_start(c, d->session_id); break;
    case 'a':
        if (c->have_rep && !d->adopted)
            c->confirm_adopt = 1;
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
    if (c->confirm_adopt) {
        if (k == 'y' || k == 'Y')
            console_diag_adopt(c);
        c->confirm_adopt = 0;
        return;
    }
    if (c->cmd_on) {
        key_cmdline(c, k);
        return;
    }
    if (c->help) {
        if (k == TUI_KEY_UP && c->help_scroll > 0)
            c->help_scroll--;
        else if (k == TUI_KEY_DOWN)
            c->help_scroll++;
        else if (k == '?' || k == TUI_KEY_ESC || k == TUI_KEY_F1 || k == 'q')
            c->help = 0;
        return;
    }
    int editing = c->ctl.editing || c->rv.searching;
    if (!editing) {
        switch (k) {
        case '?': case TUI_KEY_F1: c->help = 1; c->help_scroll = 0; return;
        case 'q': request_quit(c); return;
        case ':': c->cmd_on = 1; c->cmd_len = 0; c->cmd[0] = 0; c->hist_pos = c->nhist; return;
        case '1': c->page = PAGE_LIVE; return;
        case '2': c->page = PAGE_REVIEW; c->rv_stale = 1; return;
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
    view_scope_state_init(&c->scope);
    c->ctl.test = TEST_STIFFNESS;
    c->ctl.from_hz = 5;
    c->ctl.to_hz = 50;
    c->ctl.points = 8;
    c->ctl.log_spacing = 1;
    c->ctl.sel = VIEW_F_BIAS;
    c->params = params_nominal();
    c->effects = effects_none();
    c->bode_test = TEST_STIFFNESS;
    c->rv_stale = 1;
    c->dg.status = "no diagnosis yet: Enter diagnoses the opened (review) or the live session";
    c->job.pipe[0] = c->job.pipe[1] = -1;
    c->dirty = 1;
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
        struct pollfd extra[3] = {{tui_input_fd(), POLLIN, 0}, {tui_signal_fd(), POLLIN, 0},
                                  {c->job.pipe[0], POLLIN, 0}};
        unsigned fl = shell_poll(c->sh, timeout, extra, 3, &e);
        if (extra[2].revents & POLLIN) {
            console_diag_finish(c);
            c->dirty = 1;
        }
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
        c->nscope = (size_t)(st.samples - samples0); /* reported after the terminal is back */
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
    c->ring = malloc(sizeof *c->ring * CONSOLE_SCOPE_MAX);
    for (int k = 0; k < 4; k++)
        c->col[k] = malloc(sizeof(double) * CONSOLE_SCOPE_MAX);
    if (!c->ring || !c->col[0] || !c->col[1] || !c->col[2] || !c->col[3]) {
        shell_free(c->sh);
        ml_err_set(&e, ML_ENOMEM, "console: out of memory for the scope buffer");
        return cli_fail(&e);
    }
    if (pipe(c->job.pipe) != 0) {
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
    if (console_review_store(c) == 0) {
        ml_err me = {0};
        if (store_get_adopted_model(c->st, &c->params, &c->effects, NULL, &me) != ML_OK) {
            c->params = params_nominal();
            c->effects = effects_none();
        }
    }
    double bench = c->bench_s;
    clock_t cpu0 = clock();
    loop(c, bench > 0 ? now_s() + bench : 0);
    tui_close();
    if (c->job.running) /* a diagnosis still fitting: let it finish, it holds no rig */
        pthread_join(c->job.th, NULL);
    close(c->job.pipe[0]);
    close(c->job.pipe[1]);
    shell_free(c->sh);
    store_close(c->st);
    free(c->dg_pts);
    free(c->sessions);
    free(c->rv_notes);
    free(c->rv_pts[0]);
    free(c->rv_pts[1]);
    if (bench > 0)
        fprintf(stderr,
                "console-bench: seconds %.2f frames %lu samples %zu cpu_s %.3f latency_ms_mean %.2f "
                "latency_ms_max %.2f\n",
                c->bench_s, c->frames, c->nscope, (double)(clock() - cpu0) / CLOCKS_PER_SEC,
                c->lat_n ? 1e3 * c->lat_sum / c->lat_n : NAN, 1e3 * c->lat_max);
    free(c->ring);
    for (int k = 0; k < 4; k++)
        free(c->col[k]);
    return 0;
}
