/*
 * view_review.c - the session list: search, open, mark for comparison.
 *
 * The list scrolls to keep the selection visible; the opened session is
 * flagged with '>' and the one marked for comparison with '*', so the
 * operator always sees which two curves the chart below overlays.
 */
#include <stdio.h>
#include <string.h>

#include "ui/tui.h"
#include "ui/views.h"

#define NOTES_ROWS 3 /* the opened session's newest notes shown */

int view_review_draw(view_rect r, view_review *v)
{
    if (r.w < 20 || r.h < 3)
        return 0;
    int row = r.row;
    char head[160];
    snprintf(head, sizeof head, "Sessions (%zu)%s%s%s", v->n, v->search && *v->search ? "  search: " : "",
             v->search ? v->search : "", v->searching ? "_" : "");
    tui_put(row++, r.col, TUI_TITLE, r.w, head);
    if (v->error) {
        tui_put(row++, r.col, TUI_ERR, r.w, v->error);
        return row - r.row;
    }
    if (v->n == 0) {
        tui_put(row++, r.col, TUI_DIM, r.w, "no sessions (a sweep on the live page records one)");
        return row - r.row;
    }
    tui_printf(row++, r.col, TUI_DIM, r.w, "  %5s %-20s %-10s %-20s %4s %5s  %s", "id", "started", "operator",
               "tests", "runs", "steps", "note");
    int rows = r.h - 2;
    if (v->notes && *v->notes)
        rows -= 1 + NOTES_ROWS;
    if (rows < 1)
        rows = 1;
    if (v->sel >= v->n)
        v->sel = v->n - 1;
    if (v->sel < v->top)
        v->top = v->sel;
    if (v->sel >= v->top + (size_t)rows)
        v->top = v->sel - (size_t)rows + 1;
    for (size_t i = v->top; i < v->n && i < v->top + (size_t)rows; i++) {
        const view_session *s = &v->s[i];
        int sel = i == v->sel;
        if (sel)
            tui_fill(row, r.col, r.w, TUI_SEL, ' ');
        char flag0 = s->id == v->open_id ? '>' : ' ', flag1 = s->id == v->mark_id ? '*' : ' ';
        tui_printf(row++, r.col,
                   sel                   ? TUI_SEL
                   : s->id == v->mark_id ? TUI_DATA2
                                         : TUI_NORMAL,
                   r.w, "%c%c%5lld %-20s %-10.10s %-20.20s %4d %5zu  %s", flag0, flag1, s->id, s->started,
                   s->operator_, s->tests, s->nruns, s->nsteps, s->note);
    }
    if (v->notes && *v->notes) { /* the newest lines, as many as fit in NOTES_ROWS */
        tui_put(row++, r.col, TUI_TITLE, r.w, "Notes");
        const char *start[NOTES_ROWS];
        int n = 0;
        for (const char *p = v->notes; p && *p; p = strchr(p, '\n') ? strchr(p, '\n') + 1 : NULL) {
            if (n == NOTES_ROWS)
                memmove(start, start + 1, sizeof start[0] * (NOTES_ROWS - 1)), n--;
            start[n++] = p;
        }
        for (int i = 0; i < n && row < r.row + r.h; i++) {
            const char *nl = strchr(start[i], '\n');
            tui_printf(row++, r.col + 1, TUI_NORMAL, r.w - 1, "%.*s",
                       nl ? (int)(nl - start[i]) : (int)strlen(start[i]), start[i]);
        }
    }
    return row - r.row;
}
