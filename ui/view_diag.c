/*
 * view_diag.c - the diagnosis: where model and data disagree, the candidate
 * effects ranked, the named effect with its parameters, the gap before and
 * after, and whether the new model has been adopted.
 *
 * The gap is the weighted misfit of core/diagnose (a chi-square per point:
 * about 1 when the model explains the data to within the noise).
 */
#include <stdio.h>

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
    if (d->status && row < end)
        tui_put(row++, r.col, d->have ? TUI_DIM : TUI_WARN, r.w, d->status);
    if (!d->have)
        return row - r.row;
    if (row < end) {
        int role = d->verdict[0] == 'n' ? TUI_OK : TUI_WARN;
        int col = r.col + tui_put(row, r.col, TUI_NORMAL, r.w, "verdict: ");
        col += tui_put(row, col, role, r.col + r.w - col, d->verdict);
        if (d->effect[0])
            col += tui_printf(row, col, TUI_DATA, r.col + r.w - col, "  %s", d->effect);
        if (d->effect_params[0])
            tui_printf(row, col, TUI_NORMAL, r.col + r.w - col, "  %s", d->effect_params);
        row++;
    }
    if (row < end)
        tui_printf(row++, r.col, TUI_NORMAL, r.w, "gap before %.4g  after %.4g%s", d->gap_before,
                   d->gap_after,
                   d->adopted ? "   [adopted: the new model is in force]"
                   : d->verdict[0] == 'n' ? "" : "   (a: adopt the new model)");
    if (d->refit[0] && row < end)
        tui_printf(row++, r.col, TUI_NORMAL, r.w, "refit: %s", d->refit);
    if (d->nwhere && row < end)
        tui_put(row++, r.col, TUI_TITLE, r.w, "Where model and data disagree");
    for (size_t i = 0; i < d->nwhere && row < end; i++) {
        const view_diag_where *w = &d->where[i];
        tui_printf(row++, r.col + 1, TUI_NORMAL, r.w - 1, "%-10s %6.3g..%-6.3g Hz  bias %.2g..%.2g A  %s",
                   w->test, w->f_lo, w->f_hi, w->bias_lo, w->bias_hi, w->what);
    }
    if (d->ncand && row < end)
        tui_printf(row++, r.col, TUI_TITLE, r.w, "Candidates (ranked)   %-18s %10s %12s  %s", "", "gap",
                   "BIC", "parameters");
    for (size_t i = 0; i < d->ncand && row < end; i++) {
        const view_diag_cand *c = &d->cand[i];
        int sel = i == d->sel;
        if (sel)
            tui_fill(row, r.col, r.w, TUI_SEL, ' ');
        tui_printf(row++, r.col, sel ? TUI_SEL : TUI_NORMAL, r.w, "%2zu. %-36s %10.4g %12.5g  %s",
                   i + 1, c->name, c->gap, c->bic, c->params);
    }
    return row - r.row;
}
