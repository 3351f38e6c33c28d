/*
 * console.c - the ncurses console: console_main() and its one event loop.
 *
 *     mountlab [--db PATH] [--port PORT] [--ascii] [--mono] [--operator NAME]
 *              [--exec "LINE; LINE"] [--bench-seconds N]
 *
 * What the operator lives in: the controls (set-points, the sweep plan,
 * start/stop), the live scope, the live Bode view with the model's curve,
 * the status line, the command line (`:`, the script grammar of cli.md),
 * session review and the diagnosis.  docs/console.md describes the screen
 * and every key; the key table (ui/console_keys.c) is the one source the
 * help page and the dispatcher both read.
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

#include "core/anc.h"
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

/* The help's command lines: the script grammar (core/script.h's
 * script_commands[], the parser's own table) and the console's words
 * (console_words.c's table), so neither can drift from what runs. */
#define NCMDS_MAX 64
static const char *cmd_words[NCMDS_MAX];
static char cmd_text[NCMDS_MAX][160];
static size_t ncmds;

static void build_cmd_words(void)
{
    ncmds = 0;
    for (size_t i = 0; i < script_ncommands && ncmds < NCMDS_MAX / 2; i++) {
        snprintf(cmd_text[ncmds], sizeof cmd_text[0], "%-44s %s", script_commands[i].synopsis,
                 script_commands[i].help);
        ncmds++;
    }
    ncmds += console_words_help(cmd_text + ncmds, NCMDS_MAX - ncmds);
    for (size_t i = 0; i < ncmds; i++)
        cmd_words[i] = cmd_text[i];
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* The words a program's line may start with while the rig cannot be
 * reached: they move nothing (a note is a store write, stop/hold/resume
 * only ever bring the rig to rest). */
static int harmless(const char *line)
{
    static const char *const ok[] = {"note", "stop", "hold", "resume"};
    while (*line == ' ')
        line++;
    for (size_t i = 0; i < sizeof ok / sizeof ok[0]; i++) {
        size_t n = strlen(ok[i]);
        if (!strncmp(line, ok[i], n) && (line[n] == 0 || line[n] == ' '))
            return 1;
    }
    return 0;
}

static int refuse(console *c, const char *why)
{
    snprintf(c->live.refusal, sizeof c->live.refusal, "%s", why);
    console_say(c, TUI_ERR, "refused: %s", c->live.refusal);
    return -1;
}

/* Run one command line through the shell; a refusal is shown, not sent.
 * A later success clears the refusal shown before. */
int console_line(console *c, const char *line)
{
    shell_status st;
    shell_get_status(c->sh, &st);
    if (!st.link_up && !harmless(line)) {
        char why[ML_ERR_MSG];
        snprintf(why, sizeof why, "the link to the rig is %s: nothing sent (%s)", st.link_state,
                 st.last_error[0] ? st.last_error : "no rig");
        return refuse(c, why);
    }
    ml_err e = {0};
    if (shell_command(c->sh, line, &e) != ML_OK)
        return refuse(c, e.msg[0] ? e.msg : ml_status_str(e.code));
    c->live.refusal[0] = 0;
    console_say(c, TUI_OK, "%s", line);
    return 0;
}

/* ---- live data -------------------------------------------------------- */

static view_setpoints to_view(const sweep_setpoints *sp)
{
    return (view_setpoints){sp->test, sp->bias_a, sp->osc_a, sp->amp_mm, sp->freq_hz};
}

/* Planned (the engine's set-points between programs: what the operator
 * set) and in force (the shell's snapshot of the rig's acks). */
static void refresh_controls(console *c)
{
    sweep_progress pg;
    shell_get_progress(c->sh, &pg);
    shell_get_in_force(c->sh, &c->live.force);
    shell_get_anc(c->sh, &c->live.anc);
    const shell_in_force *f = &c->live.force;
    view_controls *v = &c->live.ctl;
    v->plan = to_view(&pg.now.sp);
    v->force = to_view(&f->sp);
    v->force_known = f->known;
    v->busy = f->busy;
    v->state = sweep_state_name(f->state);
    v->held = f->held;
    v->run_no = f->run_no;
    v->runs_total = f->runs_total;
    v->step_no = f->step_no;
    v->steps_in_run = f->steps_in_run;
    v->steps_done = f->steps_done;
    v->steps_total = f->steps_total;
    v->step_freq_hz = f->step_freq_hz;
    v->remaining_s = f->remaining_s;
    v->refusal = c->live.refusal[0] ? c->live.refusal : NULL;
}

/* The excitation in force: what the scope triggers on and the legend says. */
static double force_freq(const console *c) { return c->live.force.known ? c->live.force.sp.freq_hz : 0; }

/* Copy the newest samples the scope window needs (plus trigger slack). */
static void refresh_scope(console *c)
{
    if (c->live.scope.paused)
        return;
    shell_status st;
    shell_get_status(c->sh, &st);
    double f = force_freq(c), win = view_scope_window(&c->live.scope, f);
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

/* One run's step results as Bode points: the run chosen with [ ] or,
 * by default, the latest; the model's curve at that run's bias. */
static void refresh_bode(console *c)
{
    console_live *l = &c->live;
    size_t n = shell_result_count(c->sh);
    int last = 0;
    for (size_t i = n; i-- > 0;) {
        const shell_result *r = shell_result_at(c->sh, i);
        if (r) {
            last = r->run_no;
            break;
        }
    }
    int first = 0; /* the oldest run still held */
    const shell_result *r0 = shell_result_at(c->sh, 0);
    if (r0)
        first = r0->run_no;
    if (l->bode_pick && (l->bode_pick > last || l->bode_pick < first))
        l->bode_pick = 0;
    int run = l->bode_pick ? l->bode_pick : last;
    mount_test t = l->force.known ? l->force.sp.test : l->ctl.plan.test;
    double bias = l->ctl.plan.bias_a;
    l->npts = 0;
    double lo = l->ctl.from_hz, hi = l->ctl.to_hz;
    for (size_t i = 0; i < n && l->npts < CONSOLE_MAX_PTS; i++) {
        const shell_result *r = shell_result_at(c->sh, i);
        if (!r || r->run_no != run)
            continue;
        t = r->test;
        bias = r->sp.bias_a;
        if (!r->ok)
            continue;
        l->pts[l->npts++] =
            (view_point){r->sp.freq_hz, r->meas, r->se, 1, r->model, r->resid, r->thd, r->run_no, r->step_no};
        lo = fmin(lo, r->sp.freq_hz);
        hi = fmax(hi, r->sp.freq_hz);
    }
    l->bode_run = run;
    l->bode_nruns = last;
    l->bode_test = t;
    l->bode_bias = bias;
    if (run)
        snprintf(l->bode_title, sizeof l->bode_title, "run %d/%d bias %.3g A%s", run, last, bias,
                 l->bode_pick ? "" : " (latest)");
    else
        snprintf(l->bode_title, sizeof l->bode_title, "model only");
    shell_get_model(c->sh, &l->params, &l->effects, NULL); /* the model in force, as the shell predicts */
    console_model_curve(&l->params, &l->effects, t, bias > 0 ? bias : 1, lo, hi, l->model_f, l->model_h);
}

void console_step_run(console *c, int d)
{
    if (c->page == PAGE_REVIEW) {
        if (c->review.view.open_id <= 0 || c->review.nruns < 1)
            return;
        c->review.run = (c->review.run + d + c->review.nruns) % c->review.nruns;
        console_review_open(c);
        return;
    }
    console_live *l = &c->live;
    if (c->page != PAGE_LIVE || !l->bode_nruns) /* the diagnosis shows its one run */
        return;
    int run = (l->bode_pick ? l->bode_pick : l->bode_nruns) + d;
    if (run < 1)
        run = 1;
    l->bode_pick = run >= l->bode_nruns ? 0 : run; /* past the latest: follow it again */
}

void console_set_page(console *c, int page)
{
    c->page = page;
    if (page == PAGE_REVIEW)
        c->review.stale = 1;
    c->dirty = 1;
}

/* ---- drawing ---------------------------------------------------------- */

static void draw_title(console *c, int w)
{
    tui_fill(0, 0, w, TUI_SEL, ' ');
    int col = tui_put(0, 0, TUI_SEL, w, " mountlab ");
    static const char *names[] = {" Live ", " Review ", " Diagnosis "};
    for (int p = 0; p < 3; p++)
        col += tui_put(0, col, p == c->page && !c->help.on ? TUI_TITLE : TUI_SEL, w - col, names[p]);
    const char *hint = " Tab:page  ?:help  ::command  q:quit ";
    int hl = (int)strlen(hint);
    if (w - col > hl)
        tui_put(0, w - hl, TUI_SEL, hl, hint);
}

/* Banners under the title, in the error role: the link is down, a limit
 * tripped.  Returns the rows used. */
static int draw_banners(console *c, int w)
{
    shell_status st;
    shell_get_status(c->sh, &st);
    int row = 1;
    if (!st.link_up) {
        tui_fill(row, 0, w, TUI_ERR, ' ');
        tui_printf(row++, 0, TUI_ERR, w,
                   " LINK DOWN (%s): link down, no samples; set-points and sweeps are refused  %s", st.link_state,
                   st.last_error);
    }
    if (c->live.force.limit_tripped) {
        tui_fill(row, 0, w, TUI_ERR, ' ');
        tui_printf(row++, 0, TUI_ERR, w, " ALARM: %s", c->live.force.limit_text);
    }
    return row - 1;
}

static void draw_bottom(console *c, int w, int h)
{
    shell_status st;
    shell_get_status(c->sh, &st);
    view_status vs = {.port = st.port,
                      .link_up = st.link_up,
                      .rate_hz = st.rate_hz,
                      .samples = st.samples,
                      .crc_errors = st.crc_errors,
                      .dropped = st.dropped,
                      .store_open = st.store_open,
                      .session_id = st.session_id,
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

/* The Bode chart or the step table in r, with the cursor clamped. */
static void draw_bode(console *c, view_rect r, view_bode_data *bd)
{
    if (c->bode_cursor >= (int)bd->npts)
        c->bode_cursor = bd->npts ? (int)bd->npts - 1 : 0;
    bd->cursor = c->bode_cursor_on && bd->npts ? c->bode_cursor : -1;
    if (c->bode_table)
        view_steps_draw(r, bd);
    else
        view_bode_draw(r, c->bode_mode, bd);
}

/* Extension (issue 24): the adaptive cancellation under the controls: its
 * state, F_T at the frequency against its level at the start (dB), the
 * current it drives against the interlocks' limit, and the model's optimum
 * (the current that cancels F_T) and whether it fits. */
static void draw_anc(const shell_anc *a, int row, int col, int w)
{
    char line[96];
    int role = a->state == ANC_DIVERGED || a->state == ANC_SATURATED ? TUI_WARN
               : a->state == ANC_CONVERGED                           ? TUI_OK
                                                                     : TUI_NORMAL;
    snprintf(line, sizeof line, "adapt %s%s%s @ %g Hz", anc_state_name((anc_state)a->state),
             a->state == ANC_DIVERGED ? ": " : "", a->state == ANC_DIVERGED ? anc_why_name((anc_why)a->why) : "",
             a->freq_hz);
    tui_put(row, col, role, w, line);
    double db = a->ft0 > 0 && cabs(a->ft) > 0 ? 20 * log10(cabs(a->ft) / a->ft0) : NAN;
    snprintf(line, sizeof line, "F_T %.3g N (%+.1f dB)", cabs(a->ft), db);
    tui_put(row + 1, col, TUI_NORMAL, w, line);
    snprintf(line, sizeof line, "I %.3g A of %.3g A", cabs(a->w), a->w_max);
    tui_put(row + 2, col, TUI_NORMAL, w, line);
    snprintf(line, sizeof line, "optimum %.3g A %s", cabs(a->w_opt), a->opt_fits ? "(fits)" : "(beyond limit)");
    tui_put(row + 3, col, a->opt_fits ? TUI_DIM : TUI_WARN, w, line);
}

static void draw_live(console *c, int w, int top, int bh)
{
    int cw = w >= 100 ? 34 : 31;
    int anc_rows = c->live.anc.known && bh > 24 ? 4 : 0;
    view_controls_draw((view_rect){top, 0, cw - 1, bh - anc_rows}, &c->live.ctl);
    if (anc_rows)
        draw_anc(&c->live.anc, top + bh - anc_rows, 1, cw - 2);
    int rx = cw, rw = w - cw;
    const shell_in_force *f = &c->live.force;
    mount_test t = f->known ? f->sp.test : c->live.ctl.plan.test;
    int coil = t == TEST_ACTUATOR || t == TEST_PLUNGER;
    double freq = force_freq(c), fa = 0;
    if (freq > 0) {
        mount_drive d = {.bias_a = f->sp.bias_a, .amp = 0, .h = 0};
        double complex hh = mount_response(&c->live.params, &c->live.effects, t, I * 2 * M_PI * freq, &d);
        fa = cabs(hh) * (coil ? f->sp.osc_a : t == TEST_TRANSMISSIBILITY ? f->sp.force_n : f->sp.amp_mm);
    }
    view_scope_data sd = {.n = c->live.nscope,
                          .t = c->live.col[0],
                          .ch = {c->live.col[1], c->live.col[2], c->live.col[3]},
                          .freq_hz = freq,
                          .ref = coil ? VIEW_CH_CURR : VIEW_CH_DISP,
                          .model_force_amp = t == TEST_PLUNGER ? 0 : fa,
                          .limit = {0, f->il.shaker_max_mm, f->il.coil_rating_a},
                          .gap_a = f->il.gap_close_a};
    static const int ch_of[SWEEP_CH_COUNT] = {
        [SWEEP_CH_FORCE] = VIEW_CH_FORCE, [SWEEP_CH_DISP] = VIEW_CH_DISP, [SWEEP_CH_CURRENT] = VIEW_CH_CURR};
    for (int i = 0; i < f->nlimits; i++) { /* a program's own limits are the tighter ones */
        const sweep_limit *l = &f->limits[i];
        if ((unsigned)l->ch < SWEEP_CH_COUNT) {
            int k = ch_of[l->ch];
            if (sd.limit[k] <= 0 || l->max_abs < sd.limit[k])
                sd.limit[k] = l->max_abs;
        }
    }
    view_bode_data bd = {.test = c->live.bode_test,
                         .pts = c->live.pts,
                         .npts = c->live.npts,
                         .model_f = c->live.model_f,
                         .model_h = c->live.model_h,
                         .nmodel = CONSOLE_MODEL_N,
                         .title = c->live.bode_title};
    if (w >= 160) {
        int sw = rw / 2;
        view_scope_draw((view_rect){top, rx, sw - 1, bh}, &c->live.scope, &sd);
        draw_bode(c, (view_rect){top, rx + sw, rw - sw, bh}, &bd);
    } else {
        int sh = bh * 2 / 5;
        if (sh < 8)
            sh = 8;
        view_scope_draw((view_rect){top, rx, rw, sh}, &c->live.scope, &sd);
        draw_bode(c, (view_rect){top + sh, rx, rw, bh - sh}, &bd);
    }
}

static void draw_review(console *c, int w, int top, int bh)
{
    if (c->review.stale)
        console_review_load(c);
    c->review.view.search = c->review.search;
    int list_h = c->review.view.open_id > 0 && bh > 14 ? bh * 2 / 5 : bh;
    int used = view_review_draw((view_rect){top, 0, w, list_h}, &c->review.view);
    if (c->review.view.open_id <= 0 || bh - used < 8)
        return;
    view_bode_data bd = {.test = c->review.test,
                         .pts = c->review.pts[0],
                         .npts = c->review.npts[0],
                         .pts2 = c->review.pts[1],
                         .npts2 = c->review.npts[1],
                         .model_f = c->review.model_f,
                         .model_h = c->review.model_h,
                         .nmodel = CONSOLE_MODEL_N,
                         .title = c->review.title,
                         .label1 = c->review.label[0],
                         .label2 = c->review.label[1]};
    if (!c->review.pts[1])
        bd.pts2 = NULL;
    draw_bode(c, (view_rect){top + used, 0, w, bh - used}, &bd);
}

static void draw_diag(console *c, int w, int top, int bh)
{
    view_diag_next *nx = &c->diag.view.next;
    nx->progress[0] = 0;
    if (nx->phase == VIEW_NEXT_RUNNING && c->live.force.busy) /* the shell's snapshot of this redraw */
        snprintf(nx->progress, sizeof nx->progress, "run %d/%d step %d/%d, %.0f s left", c->live.force.run_no,
                 c->live.force.runs_total, c->live.force.step_no, c->live.force.steps_in_run,
                 c->live.force.remaining_s);
    int text_h = bh > 26 ? bh - 14 : bh - 8; /* the curves keep their rows */
    int used = view_diag_draw((view_rect){top, 0, w, text_h > 4 ? text_h : bh}, &c->diag.view);
    if (!c->diag.view.have || bh - used < 8)
        return;
    char title[64];
    snprintf(title, sizeof title, "session %lld: models before, proposed, candidate", c->diag.view.session_id);
    view_bode_data bd = {.test = c->diag.test,
                         .pts = c->diag.pts,
                         .npts = c->diag.npts,
                         .model_f = c->diag.f,
                         .model_h = c->diag.h[0],
                         .nmodel = CONSOLE_MODEL_N,
                         .model2_h = c->diag.h[1],
                         .label_model2 = "proposed",
                         .model3_h = c->diag.cand_label[0] ? c->diag.h[2] : NULL,
                         .label_model3 = c->diag.cand_label,
                         .title = title};
    draw_bode(c, (view_rect){top + used, 0, w, bh - used}, &bd);
}

static void draw(console *c)
{
    int w = tui_cols(), h = tui_rows();
    tui_erase();
    if (w < CONSOLE_MIN_W || h < CONSOLE_MIN_H) {
        char msg[96];
        snprintf(msg, sizeof msg, "terminal too small (need %dx%d)", CONSOLE_MIN_W, CONSOLE_MIN_H);
        int used = view_wrap(0, 0, w, h, TUI_WARN, msg);
        snprintf(msg, sizeof msg, "it is %dx%d: enlarge it and the console comes back", w, h);
        view_wrap(used, 0, w, h - used, TUI_NORMAL, msg);
        tui_cursor(-1, 0);
        tui_flush();
        return;
    }
    draw_title(c, w);
    int nb = draw_banners(c, w), top = 1 + nb, bh = h - 3 - nb;
    if (c->help.on) {
        view_key vk[128];
        size_t nk = console_keys_help(vk, 128);
        view_help_draw((view_rect){top, 0, w, bh}, vk, nk, cmd_words, ncmds, c->help.scroll);
    } else if (c->page == PAGE_LIVE)
        draw_live(c, w, top, bh);
    else if (c->page == PAGE_REVIEW)
        draw_review(c, w, top, bh);
    else
        draw_diag(c, w, top, bh);
    draw_bottom(c, w, h);
    tui_flush();
    c->frames++;
}

/* ---- input ------------------------------------------------------------ */

void console_request_quit(console *c)
{
    if (shell_busy(c->sh)) {
        c->confirm_quit = 1;
        c->dirty = 1;
    } else {
        c->quit = 1;
    }
}

static void run_cmdline(console *c, const char *line)
{
    if (c->cl.n == 0 || strcmp(c->cl.hist[(c->cl.n - 1) % CONSOLE_HIST], line) != 0) {
        snprintf(c->cl.hist[c->cl.n % CONSOLE_HIST], sizeof c->cl.hist[0], "%s", line);
        c->cl.n++;
    }
    if (!console_word_run(c, line))
        console_line(c, line);
}

void console_key_cmdline(console *c, int k)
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
void console_commit_field(console *c)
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
    case VIEW_F_BIAS:
        snprintf(line, sizeof line, "set bias %s", v->edit);
        break;
    case VIEW_F_OSC:
        snprintf(line, sizeof line, "set osc %s", v->edit);
        break;
    case VIEW_F_AMP:
        snprintf(line, sizeof line, "set amp %s", v->edit);
        break;
    case VIEW_F_FREQ:
        snprintf(line, sizeof line, "set freq %s", v->edit);
        break;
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
    default:
        return;
    }
    console_line(c, line);
}

void console_start_sweep(console *c)
{
    char line[160];
    snprintf(line, sizeof line, "sweep %s %g %g %d %s", mount_test_name(c->live.ctl.plan.test),
             c->live.ctl.from_hz, c->live.ctl.to_hz, c->live.ctl.points, c->live.ctl.log_spacing ? "log" : "lin");
    console_line(c, line);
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
        else if (!strcmp(argv[i], "--operator") && i + 1 < argc)
            c->operator_name = argv[++i];
        else if (!strcmp(argv[i], "--bench-seconds") && i + 1 < argc) {
            if (cli_number("console", "--bench-seconds", argv[++i], &c->bench_s) != 0 || c->bench_s <= 0)
                return cli_usage("console", "--bench-seconds needs a positive number of seconds");
        } else
            return cli_usage("console",
                             "unknown option '%s' (--ascii, --mono, --exec LINES, "
                             "--operator NAME, --bench-seconds N)",
                             argv[i]);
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

void console_init(console *c)
{
    memset(c, 0, sizeof *c);
    view_scope_state_init(&c->live.scope);
    c->live.ctl.plan.test = TEST_STIFFNESS;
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
    c->diag.next.budget_s = NX_BUDGET_S;
    c->review.job.pipe[0] = c->review.job.pipe[1] = -1;
    c->dirty = 1;
}

/* The shell's writer answered one of the console's requests. */
static void on_stored(console *c)
{
    shell_write w;
    shell_get_write(c->sh, &w);
    c->dirty = 1;
    if (w.kind == SHELL_WRITE_OPERATOR) {
        if (w.status != ML_OK)
            console_say(c, TUI_ERR, "operator: %s", w.error);
        else
            console_say(c, TUI_OK, "operator of session %lld stored", w.session);
        c->review.stale = 1;
        return;
    }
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
        struct pollfd extra[4] = {{tui_input_fd(), POLLIN, 0},
                                  {tui_signal_fd(), POLLIN, 0},
                                  {c->diag.job.pipe[0], POLLIN, 0},
                                  {c->review.job.pipe[0], POLLIN, 0}};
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
            console_request_quit(c);
        if (sig & TUI_SIG_RESIZE) {
            tui_resize();
            c->dirty = 1;
        }
        for (int k; (k = tui_key()) != TUI_KEY_NONE;) {
            c->dirty = 1;
            if (k != TUI_KEY_RESIZE) /* a resize is applied already: redraw, nothing else */
                console_key_dispatch(c, k);
        }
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
            console_next_ended(c); /* the next experiment's: diagnose the grown session */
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
    o.operator_name = c->operator_name; /* NULL: the shell takes $USER */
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
    console_line(c, line);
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
    console_next_free(c);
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
    ueffs_free(&c->review.job.written);
    ueffs_free(&c->diag.written); /* after shell_free: an adopted model borrows the `:effect` files */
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
