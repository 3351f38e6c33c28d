/*
 * view_help.c - every key and every command-line word, from the console's
 * tables (ui/console.c), so the help can never disagree with what the keys do.
 */
#include <stdio.h>

#include "ui/tui.h"
#include "ui/views.h"

void view_help_draw(view_rect r, const view_key *keys, size_t nkeys, const char *const *cmds, size_t ncmds,
                    int scroll)
{
    if (r.w < 20 || r.h < 3)
        return;
    int row = r.row, end = r.row + r.h;
    tui_put(row++, r.col, TUI_TITLE, r.w, "Keys (Esc or ? closes, Up/Down scroll)");
    /* Lines: keys, a blank, the command words; scroll skips from the top. */
    size_t total = nkeys + (ncmds ? ncmds + 2 : 0);
    size_t first = scroll > 0 ? (size_t)scroll : 0;
    if (first > total)
        first = total;
    for (size_t i = first; i < total && row < end; i++, row++) {
        if (i < nkeys) {
            tui_put(row, r.col + 1, TUI_KEY, 12, keys[i].keys);
            tui_put(row, r.col + 14, TUI_DIM, 10, keys[i].where);
            tui_put(row, r.col + 25, TUI_NORMAL, r.w - 25, keys[i].what);
        } else if (i == nkeys + 1) {
            tui_put(row, r.col, TUI_TITLE, r.w, "Command line (: then Enter; the script grammar of cli.md)");
        } else if (i > nkeys + 1) {
            tui_put(row, r.col + 1, TUI_NORMAL, r.w - 1, cmds[i - nkeys - 2]);
        }
    }
}
