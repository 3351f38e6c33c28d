/*
 * view_diag.c - the diagnosis: its summary, where model and data disagree
 * (for `unexplained`: what the best model still misses), the candidate
 * effects ranked (with the predictor each used), the named effects with
 * their parameters, the gap before and after, with written effects tried
 * the gap without them (the catalogue alone) and with them, whether
 * the new model has been adopted (or may not be), and the next experiment:
 * its proposal, its run, and the diagnosis before and after it.
 *
 * The gap is the weighted misfit of core/diagnose (a chi-square per point:
 * about 1 when the model explains the data to within the noise).
 */
#include <stdio.h>
#include <string.h>

#include "ui/tui.h"
#include "ui/views.h"

static int verdict_role(const char *v) { return v[0] == 'n' ? TUI_OK : v[0] == 'u' ? TUI_ERR : TUI_WARN; }

/* One row of the before/after table: a label, then the two columns. */
static void side_by_side(int row, view_rect r, const char *label, int role0, const char *before, int role1,
                         const char *after)
{
    int cw = (r.w - 13) / 2;
    tui_put(row, r.col + 2, TUI_DIM, 10, label);
    tui_put(row, r.col + 12, role0, cw, before);
    tui_put(row, r.col + 13 + cw, role1, r.w - 13 - cw, after);
}

/* A label, then text across the rest of the row. */
static void labelled(int row, view_rect r, const char *label, int role, const char *text)
{
    tui_put(row, r.col + 2, TUI_DIM, 10, label);
    tui_put(row, r.col + 12, role, r.w - 12, text);
}

/* The next experiment (ui/console_next.c): the proposal and the key that
 * runs it, the run on the rig, or the diagnosis before and after it side
 * by side with what the proposal expected and what came.  Returns rows. */
static int draw_next(int row, int end, view_rect r, const view_diag_next *x, long long sid)
{
    int row0 = row;
    if (x->phase == VIEW_NEXT_DONE && row < end) {
        char g[2][64];
        tui_printf(row++, r.col, TUI_TITLE, r.w, "Next experiment, appended to session %lld: before and after",
                   x->session);
        if (x->ended[0] && row < end)
            tui_printf(row++, r.col + 2, TUI_WARN, r.w - 2, "%s", x->ended);
        if (row < end)
            side_by_side(row++, r, "", TUI_TITLE, "before", TUI_TITLE, "after");
        if (row < end)
            side_by_side(row++, r, "verdict", verdict_role(x->verdict[0]), x->verdict[0],
                         verdict_role(x->verdict[1]), x->verdict[1]);
        for (int k = 0; k < 2; k++)
            snprintf(g[k], sizeof g[k], "%.4g -> %.4g", x->gap_before[k], x->gap_after[k]);
        if (row < end)
            side_by_side(row++, r, "gap", TUI_NORMAL, g[0], TUI_NORMAL, g[1]);
        if (row < end)
            side_by_side(row++, r, "named", TUI_NORMAL, x->named[0], TUI_DATA, x->named[1]);
        if (row < end)
            labelled(row++, r, "expected", TUI_NORMAL, x->expected);
        if (row < end)
            labelled(row++, r, "came", TUI_DATA, x->came);
        if (row < end && x->have)
            tui_printf(row++, r.col + 2, TUI_DIM, r.w - 2, "next: %s, %d steps, %.1f s of rig time (n: run it)",
                       x->goal, x->nsteps, x->seconds);
        else if (row < end && x->why[0])
            tui_printf(row++, r.col + 2, TUI_DIM, r.w - 2, "next: none proposed: %s", x->why);
        return row - row0;
    }
    if (x->phase == VIEW_NEXT_RUNNING && row < end) {
        tui_printf(row++, r.col, TUI_TITLE, r.w,
                   "Next experiment running on the rig, appended to session %lld: %s, %d steps, %.1f s  %s",
                   x->session, x->goal, x->nsteps, x->seconds, x->progress);
        if (row < end)
            tui_printf(row++, r.col + 2, TUI_NORMAL, r.w - 2, "expected: %s", x->gain);
        return row - row0;
    }
    if (x->phase != VIEW_NEXT_IDLE || row >= end)
        return 0;
    if (x->have) {
        tui_printf(row++, r.col, TUI_TITLE, r.w,
                   "Next experiment (n: run it, appended to session %lld): %s, %d steps, %.1f s of rig time", sid,
                   x->goal, x->nsteps, x->seconds);
        if (row < end)
            row += view_wrap(row, r.col + 2, r.w - 2, end - row > 3 ? 3 : end - row, TUI_NORMAL, x->shape);
        if (row < end)
            tui_printf(row++, r.col + 2, TUI_DATA, r.w - 2, "expected: %s", x->gain);
    } else if (x->why[0]) {
        tui_put(row++, r.col, TUI_TITLE, r.w, "Next experiment: none proposed");
        if (row < end)
            row += view_wrap(row, r.col + 2, r.w - 2, end - row > 2 ? 2 : end - row, TUI_WARN, x->why);
    }
    if (x->ended[0] && row < end)
        tui_printf(row++, r.col + 2, TUI_WARN, r.w - 2, "%s", x->ended);
    return row - row0;
}

int view_diag_draw(view_rect r, const view_diag *d)
{
    if (r.w < 20 || r.h < 3)
        return 0;
    int row = r.row, end = r.row + r.h;
    if (d->session_id > 0)
        tui_printf(row++, r.col, TUI_TITLE, r.w, "Diagnosis of session %lld", d->session_id);
    else
        tui_put(row++, r.col, TUI_TITLE, r.w, "Diagnosis");
    /* The report's summary (for `unexplained`: the best gap reached and what
     * the residual that remains looks like), or why there is none: wrapped
     * once, whole, keeping a row for the verdict and one for the gaps (it
     * was wrapped twice, and cut at three rows). */
    if (d->status && row < end) {
        int room = end - row - (d->have ? 2 : 0);
        row += view_wrap(row, r.col, r.w, room > 1 ? room : 1, d->have ? TUI_DIM : TUI_WARN, d->status);
    }
    if (!d->have)
        return row - r.row;
    if (row < end) {
        int role = verdict_role(d->verdict);
        int col = r.col + tui_put(row, r.col, TUI_NORMAL, r.w, "verdict: ");
        col += tui_put(row, col, role, r.col + r.w - col, d->verdict);
        if (d->effect[0])
            col += tui_printf(row, col, TUI_DATA, r.col + r.w - col, "  %s", d->effect);
        if (d->effect_params[0])
            tui_printf(row, col, TUI_NORMAL, r.col + r.w - col, "  %s", d->effect_params);
        row++;
    }
    if (d->detail && d->detail[0] && row < end) /* e.g. an unexplained residual, described */
        row += view_wrap(row, r.col + 2, r.w - 2, end - row > 3 ? 3 : end - row, TUI_WARN, d->detail);
    if (row < end)
        tui_printf(row++, r.col, TUI_NORMAL, r.w, "gap before %.4g  %s %.4g%s", d->gap_before,
                   d->gap_is_best ? "best reached" : "after", d->gap_after,
                   d->adopted     ? "   [adopted: the new model is in force]"
                   : d->adoptable ? "   (a: adopt the new model)"
                                  : "");
    if (d->nwritten && row < end) /* `:effect FILE`: what the files changed */
        tui_printf(row++, r.col, TUI_NORMAL, r.w,
                   "written effects (%d): gap without %.4g (the catalogue alone), "
                   "with %.4g",
                   d->nwritten, d->gap_catalogue, d->gap_written);
    if (d->not_adoptable[0] && row < end)
        tui_printf(row++, r.col, TUI_WARN, r.w, "%s", d->not_adoptable);
    row += draw_next(row, end, r, &d->next, d->session_id);
    if (d->refit[0] && row < end)
        tui_printf(row++, r.col, TUI_NORMAL, r.w, "refit: %s", d->refit);
    if (d->nwhere && row < end)
        tui_put(row++, r.col, TUI_TITLE, r.w, "Where model and data disagree");
    for (size_t i = 0; i < d->nwhere && row < end; i++) {
        const view_diag_where *w = &d->where[i];
        char line[256];
        snprintf(line, sizeof line, "%-10s %6.3g..%-6.3g Hz  bias %.2g..%.2g A  %s", w->test, w->f_lo, w->f_hi,
                 w->bias_lo, w->bias_hi, w->what);
        row += view_wrap(row, r.col + 1, r.w - 1, end - row > 2 ? 2 : end - row, TUI_NORMAL, line);
    }
    if (d->ncand && row < end)
        tui_printf(row++, r.col, TUI_TITLE, r.w, "%-26s %10s %12s  %-16s %s", "Candidates (Up/Down: +)", "gap",
                   "BIC", "predictor", "parameters");
    size_t avail = end > row ? (size_t)(end - row) : 0, first = 0;
    if (avail && d->sel >= avail) /* keep the selected candidate in view */
        first = d->sel - avail + 1;
    for (size_t i = first; i < d->ncand && row < end; i++) {
        const view_diag_cand *c = &d->cand[i];
        int sel = i == d->sel;
        if (sel)
            tui_fill(row, r.col, r.w, TUI_SEL, ' ');
        char name[48];
        snprintf(name, sizeof name, "%s%s", c->name, c->written ? " (file)" : "");
        tui_printf(row++, r.col, sel ? TUI_SEL : TUI_NORMAL, r.w, "%2zu. %-22s %10.4g %12.5g  %-16s %s", i + 1,
                   name, c->gap, c->bic, c->predictor, c->params);
    }
    return row - r.row;
}
