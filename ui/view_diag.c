/*
 * view_diag.c - the diagnosis: its summary, where model and data disagree
 * (for `unexplained`: what the best model still misses), the candidate
 * effects ranked (with the predictor each used), the named effects with
 * their parameters, the gap before and after, with written effects tried
 * the gap without them (the catalogue alone) and with them, and whether
 * the new model has been adopted (or may not be).
 *
 * The gap is the weighted misfit of core/diagnose (a chi-square per point:
 * about 1 when the model explains the data to within the noise).
 */
#include <stdio.h>
#include <string.h>

#include "ui/tui.h"
#include "ui/views.h"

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
        int role = d->verdict[0] == 'n' ? TUI_OK : d->verdict[0] == 'u' ? TUI_ERR : TUI_WARN;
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
