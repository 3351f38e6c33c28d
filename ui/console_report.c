/*
 * console_report.c - the console's `:report [ID]` word and the `p` key of
 * the review and diagnosis pages: the HTML test report (ui/report.h) of the
 * session in view, written to session-N.html in the current folder; the
 * bottom line says where.
 *
 * The session in view: ID when given; else the diagnosis page's session,
 * the review page's opened (or selected) session, the live recording's.
 * The report reads the store through its own read-only connection, opened
 * for the call (the pages call only console_state, never each other), and is
 * written as a file, not to the store, so it needs no request to the shell.  It runs on the loop: about 50 ms for a 144-step session
 * (bench/report_ms.c), well under a redraw's worth of link buffering.
 */
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>

#include "ui/console_state.h"
#include "ui/report.h"

static long long session_in_view(console *c)
{
    const view_review *v = &c->review.view;
    if (c->page == PAGE_DIAG && c->diag.view.session_id > 0)
        return c->diag.view.session_id;
    if (c->page == PAGE_REVIEW && v->open_id > 0)
        return v->open_id;
    if (c->page == PAGE_REVIEW && v->n > 0)
        return v->s[v->sel].id;
    shell_status ss;
    shell_get_status(c->sh, &ss);
    return ss.session_id;
}

void console_report(console *c, long long session)
{
    if (session <= 0)
        session = session_in_view(c);
    if (session <= 0) {
        console_say(c, TUI_ERR, "report: no session in view (open one in review, record one, or give :report ID)");
        return;
    }
    char path[64], full[PATH_MAX];
    snprintf(path, sizeof path, "session-%lld.html", session);
    ml_err e = {0};
    store *st = NULL;
    ml_status s = store_open(&st, c->db_path, STORE_READONLY, &e);
    if (s == ML_OK)
        s = report_write(st, session, path, &e);
    store_close(st);
    if (s != ML_OK) {
        console_say(c, TUI_ERR, "report: %s", e.msg);
        return;
    }
    console_say(c, TUI_OK, "report of session %lld written to %s", session, realpath(path, full) ? full : path);
}
