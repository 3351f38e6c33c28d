/*
 * console_words.c - the console's own command-line words: one table,
 * console_words[], is both what `:WORD ARG` runs and what the help page
 * lists (STYLE rule 11, as console_keys[] is for keys).  A line whose first
 * word is not in the table is a script line and goes to the shell
 * unchanged (console_line; its grammar is core/script.h's table, which the
 * help lists too).
 *
 * Adding a word is adding a row (and its line in docs/console.md).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ui/console_state.h"

/* ---- handlers: arg is the rest of the line after the word ("" if none) */

static void w_quit(console *c, const char *arg)
{
    (void)arg;
    console_request_quit(c);
}
static void w_live(console *c, const char *arg)
{
    (void)arg;
    console_set_page(c, PAGE_LIVE);
}
static void w_review(console *c, const char *arg)
{
    (void)arg;
    console_set_page(c, PAGE_REVIEW);
}
static void w_diag(console *c, const char *arg)
{
    (void)arg;
    console_set_page(c, PAGE_DIAG);
}
static void w_diagnose(console *c, const char *arg) { console_diag_start(c, atoll(arg)); }
static void w_report(console *c, const char *arg) { console_report(c, atoll(arg)); }
static void w_help(console *c, const char *arg)
{
    (void)arg;
    c->help.on = 1;
    c->help.scroll = 0;
}
static void w_effect(console *c, const char *arg) { console_diag_effect(c, arg); }
static void w_design(console *c, const char *arg) { console_next_word(c, arg); }
static void w_next(console *c, const char *arg)
{
    (void)arg;
    console_next_run(c);
}

static void w_operator(console *c, const char *arg)
{
    ml_err e = {0};
    if (!arg[0])
        console_say(c, TUI_ERR, "usage: operator NAME");
    else if (shell_set_operator(c->sh, 0, arg, &e) != ML_OK)
        console_say(c, TUI_ERR, "operator: %s", e.msg);
    else
        console_say(c, TUI_OK, "operator %s: storing ...", arg);
}

static void open_ids(console *c, long long a, long long b)
{
    c->page = PAGE_REVIEW;
    c->review.stale = 1;
    c->review.view.open_id = a;
    c->review.view.mark_id = b;
    console_review_open(c);
}

static void w_open(console *c, const char *arg)
{
    long long a = 0;
    if (sscanf(arg, "%lld", &a) != 1 || a <= 0)
        console_say(c, TUI_ERR, "usage: open ID (a session id)");
    else
        open_ids(c, a, 0);
}

static void w_compare(console *c, const char *arg)
{
    long long a = 0, b = 0;
    if (sscanf(arg, "%lld %lld", &a, &b) != 2 || a <= 0 || b <= 0)
        console_say(c, TUI_ERR, "usage: compare A B (session ids)");
    else
        open_ids(c, a, b);
}

static void w_search(console *c, const char *arg)
{
    snprintf(c->review.search, sizeof c->review.search, "%s", arg);
    c->page = PAGE_REVIEW;
    c->review.stale = 1;
}

/* ---- the table ---------------------------------------------------------- */

const console_word console_words[] = {
    {"live", "live | review | diag", "switch page (also Tab, Shift-Tab)", w_live},
    {"review", NULL, NULL, w_review},
    {"diag", NULL, NULL, w_diag},
    {"operator", "operator NAME", "the operator recorded with this session", w_operator},
    {"search", "search TEXT", "filter the session list (review)", w_search},
    {"open", "open ID", "open stored session ID's curves (review)", w_open},
    {"diagnose", "diagnose [ID]", "diagnose session ID (default: the opened or the live one)", w_diagnose},
    {"effect", "effect [FILE | -]", "try FILE's written effect in the diagnosis, re-run; alone: list; -: forget",
     w_effect},
    {"design", "design [BUDGET]", "propose the next experiment within BUDGET s of rig time (default 60), re-run",
     w_design},
    {"next", "next", "run the proposal appended to the diagnosed session (the n key of the diagnosis)", w_next},
    {"compare", "compare A B", "overlay sessions A and B (review)", w_compare},
    {"report", "report [ID]", "write session ID's HTML report (default: the one in view)", w_report},
    {"help", "help", "this page", w_help},
    {"quit", "quit", "leave (asks first while a sweep runs)", w_quit},
    {"q", NULL, NULL, w_quit},
};
const size_t console_nwords = sizeof console_words / sizeof console_words[0];

int console_word_run(console *c, const char *line)
{
    while (*line == ' ')
        line++;
    if (!*line)
        return 1; /* an empty line: nothing to do */
    size_t n = strcspn(line, " ");
    const char *arg = line + n;
    while (*arg == ' ')
        arg++;
    char rest[256];
    snprintf(rest, sizeof rest, "%s", arg);
    for (size_t k = strlen(rest); k > 0 && rest[k - 1] == ' ';)
        rest[--k] = 0;
    for (size_t i = 0; i < console_nwords; i++) {
        const console_word *w = &console_words[i];
        if (strlen(w->name) == n && !strncmp(w->name, line, n)) {
            w->fn(c, rest);
            c->dirty = 1;
            return 1;
        }
    }
    return 0;
}

size_t console_words_help(char (*out)[160], size_t max)
{
    size_t n = 0;
    for (size_t i = 0; i < console_nwords && n < max; i++)
        if (console_words[i].usage) /* the rows without one share the row above */
            snprintf(out[n++], sizeof out[0], "%-21s %s", console_words[i].usage, console_words[i].what);
    return n;
}
