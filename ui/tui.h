/*
 * tui.h - the terminal: the one module that wraps curses.
 *
 * Nothing else in mountlab includes curses.h; views draw through these calls
 * and plots through tui_blit().  The terminal is a process-wide resource, so
 * this module keeps process-wide state (one screen, one signal self-pipe).
 *
 * What it guarantees:
 *  - the terminal is restored on every exit path: tui_close() (idempotent),
 *    atexit, SIGINT/SIGTERM/SIGHUP (turned into quit requests on the
 *    self-pipe, so the loop ends normally), and the fatal signals SIGSEGV,
 *    SIGBUS, SIGFPE, SIGABRT (restore, then die by the same signal);
 *  - nothing blocks: tui_key() returns TUI_KEY_NONE when no key is waiting;
 *    the caller poll()s on tui_input_fd() and tui_signal_fd();
 *  - SIGWINCH becomes TUI_SIG_RESIZE from tui_signals(); tui_resize() then
 *    re-reads the size;
 *  - Unicode (braille, box drawing) only when the locale's codeset is UTF-8
 *    and --ascii was not asked; colour only when the terminal has it and
 *    NO_COLOR (https://no-color.org) is unset or empty, else attributes
 *    (bold, reverse, underline) stand in for colours.
 *
 * Usage:
 *     tui_opts o = {.ascii = 0, .mono = 0};
 *     if (tui_open(&o, &e) != ML_OK) ...
 *     for (;;) {
 *         poll({tui_input_fd(), tui_signal_fd(), ...}, timeout);
 *         unsigned s = tui_signals();
 *         if (s & TUI_SIG_QUIT) break;
 *         if (s & TUI_SIG_RESIZE) tui_resize();
 *         for (int k; (k = tui_key()) != TUI_KEY_NONE;) handle(k);
 *         tui_erase(); draw ...; tui_flush();
 *     }
 *     tui_close();
 */
#ifndef ML_TUI_H
#define ML_TUI_H

#include "core/ml_err.h"
#include "ui/plot.h"

/* Colour roles: what a thing is, not what colour it has. */
typedef enum tui_role {
    TUI_NORMAL = 0,
    TUI_DIM,   /* axes, frames, secondary text */
    TUI_TITLE, /* panel titles */
    TUI_KEY,   /* key names in help and hints */
    TUI_SEL,   /* selected field or list row */
    TUI_OK,    /* link up, sweep done */
    TUI_WARN,  /* attention: paused, stale */
    TUI_ERR,   /* refused, link lost, interlock */
    TUI_FORCE, /* force trace and force-derived data */
    TUI_DISP,  /* displacement trace */
    TUI_CURR,  /* current trace */
    TUI_MODEL, /* the model's curve */
    TUI_DATA,  /* measured points */
    TUI_DATA2, /* the second session in a comparison */
    TUI_ROLE_COUNT
} tui_role;

/* Keys beyond plain characters (which come as their code). */
enum {
    TUI_KEY_NONE = -1,
    TUI_KEY_UP = 0x1000,
    TUI_KEY_DOWN,
    TUI_KEY_LEFT,
    TUI_KEY_RIGHT,
    TUI_KEY_PGUP,
    TUI_KEY_PGDN,
    TUI_KEY_HOME,
    TUI_KEY_END,
    TUI_KEY_BACKSPACE,
    TUI_KEY_DELETE,
    TUI_KEY_ENTER,
    TUI_KEY_ESC,
    TUI_KEY_TAB,
    TUI_KEY_BTAB,
    TUI_KEY_F1,
    TUI_KEY_RESIZE, /* the size changed (already applied): redraw, nothing else */
};

/* tui_signals() bits */
#define TUI_SIG_RESIZE 1u
#define TUI_SIG_QUIT 2u /* SIGTERM or SIGHUP arrived: leave now */
#define TUI_SIG_INTR 4u /* SIGINT (^C): leave, asking first if work would be lost */

typedef struct tui_opts {
    int ascii; /* 1: no Unicode even in a UTF-8 locale (--ascii) */
    int mono;  /* 1: no colour even if the terminal has it */
} tui_opts;

/* Take over the terminal (stdin/stdout must be a terminal: ML_EINVAL
 * otherwise, with nothing changed).  Sets the locale from the environment. */
ml_status tui_open(const tui_opts *o, ml_err *e);

/* Give the terminal back as it was.  Safe to call twice, or unopened. */
void tui_close(void);

/* 1 when Unicode glyphs may be drawn / colours are in use. */
int tui_unicode(void);
int tui_colour(void);

/* Descriptors to poll for input (the terminal) and for signals. */
int tui_input_fd(void);
int tui_signal_fd(void);

/* Drain the signal pipe: TUI_SIG_* bits of what arrived since last time. */
unsigned tui_signals(void);

/* Re-read the terminal size after a resize. */
void tui_resize(void);

/* Current size in cells. */
int tui_cols(void);
int tui_rows(void);

/* The next key waiting (a character code or TUI_KEY_*), or TUI_KEY_NONE. */
int tui_key(void);

/* Clear the whole back buffer. */
void tui_erase(void);

/* Draw UTF-8 text at (row, col), at most maxw cells (maxw < 0: to the right
 * edge); returns the cells used.  Control characters show as '?'. */
int tui_put(int row, int col, int role, int maxw, const char *s);
int tui_printf(int row, int col, int role, int maxw, const char *fmt, ...) __attribute__((format(printf, 5, 6)));

/* Fill cells [col, col+w) of row with ch in role (e.g. a highlighted bar). */
void tui_fill(int row, int col, int w, int role, char ch);

/* A horizontal rule of w cells (─ or -) with an optional title inset. */
void tui_rule(int row, int col, int w, int role, const char *title);

/* Copy plot p to the screen with its top-left at (row, col).  Plot roles
 * are tui_role values. */
void tui_blit(int row, int col, const plot *p);

/* Show the text cursor at (row, col), or hide it with row < 0. */
void tui_cursor(int row, int col);

/* Send what changed since the last flush to the terminal. */
void tui_flush(void);

/* Force a full repaint at the next flush (after ^L). */
void tui_repaint(void);

#endif
