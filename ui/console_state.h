/*
 * console_state.h - what the console's files share (private to ui/console*.c).
 *
 * The console is one family of files over one state: console.c (the loop,
 * the live page, drawing and keys), console_review.c (session review: a
 * read-only connection to the store, opened sessions analysed on a worker
 * thread), console_diag.c (the diagnosis on a worker thread) and, below
 * them, console_state.c (what they share: the message line, the model's
 * curve, a stored session's points).  Calls go one way: console.c calls the
 * pages, the pages call console_state.c.  The struct below is that state;
 * nothing outside the family sees it (the rest of the program knows
 * console_main() from ui/cli.h only).
 *
 * The console writes nothing: a note, a report or an adopted model is a
 * request to the shell (app/shell.h), whose writer thread stores it; the
 * console learns the outcome from the shell (SHELL_STORED, shell_get_write)
 * at a later turn.  Anything slow (a diagnosis, re-analysing a stored
 * session's samples) runs on a worker that wakes the loop through a pipe.
 */
#ifndef ML_CONSOLE_STATE_H
#define ML_CONSOLE_STATE_H

#include <complex.h>
#include <pthread.h>

#include "core/diagnose.h"
#include "core/mount.h"
#include "core/params.h"
#include "db/store.h"
#include "app/shell.h"
#include "ui/tui.h"
#include "ui/views.h"

#define CONSOLE_FRAME_MS 33      /* at most 30 redraws a second */
#define CONSOLE_IDLE_MS 250      /* wait when nothing is pending */
#define CONSOLE_SCOPE_MAX 65536  /* samples copied for the scope at most */
#define CONSOLE_MODEL_N 160      /* points of the model curve */
#define CONSOLE_MAX_PTS 1024     /* Bode points shown */
#define CONSOLE_HIST 32          /* command-line history */

enum page { PAGE_LIVE, PAGE_REVIEW, PAGE_DIAG };

/* ---- state: one struct per page, and what they share ---------------- */

/* The live page: controls, scope and the latest run's Bode view. */
typedef struct console_live {
    view_controls ctl;
    char refusal[ML_ERR_MSG];
    view_scope_state scope;
    sweep_sample *ring;
    double *col[4];          /* t, F, x, i */
    size_t nscope;
    view_point pts[CONSOLE_MAX_PTS];
    size_t npts;
    int bode_run;            /* run_no shown */
    mount_test bode_test;
    double model_f[CONSOLE_MODEL_N];
    double complex model_h[CONSOLE_MODEL_N];
    mount_params params;     /* the model in force (the shell's) */
    effect_set effects;
} console_live;

/* Session review: a read-only connection to the store the shell records
 * in; the opened sessions are read and analysed on a worker. */
typedef struct console_review {
    store *st;
    view_review view;
    view_session *sessions;
    char search[128], error[ML_ERR_MSG], title[128], label[2][32];
    char *notes;
    view_point *pts[2];
    size_t npts[2];
    mount_test test;
    double model_f[CONSOLE_MODEL_N];
    double complex model_h[CONSOLE_MODEL_N];
    int stale;               /* reload the list before the next draw */
    int reopen;              /* open again once the worker is done */
    struct console_review_job { /* the opened sessions' points, on a worker */
        pthread_t th;
        int running, pipe[2];
        char db_path[4096];
        long long ids[2];
        ml_status st;
        ml_err e;
        view_point *pts[2];
        size_t npts[2];
        mount_test test;
        char *notes;
        mount_params p;      /* the model in force when it was recorded */
        effect_set eff;
        double bias_a, lo, hi;
    } job;
} console_review;

/* The diagnosis: a worker thread (seconds of fitting must not stop the loop). */
typedef struct console_diag {
    view_diag view;
    struct console_diag_job {
        pthread_t th;
        int running, pipe[2];
        char db_path[4096];
        long long session;
        mount_params p;
        effect_set eff;
        long long model_id;
        diag_report rep;
        ml_status st;
        ml_err e;
        view_point *pts;     /* the session's points where the report looks */
        size_t npts;
        mount_test test;
        double bias_a, lo, hi;
    } job;
    int have_rep, confirm_adopt;
    diag_report rep;
    char status[ML_ERR_MSG];
    view_point *pts;
    size_t npts;
    mount_test test;
    double f[CONSOLE_MODEL_N];
    double complex h[2][CONSOLE_MODEL_N];   /* the model before, and the proposed one */
} console_diag;

/* The help page over any page. */
typedef struct console_help {
    int on, scroll;
} console_help;

/* The command line (`:`) and its history; also the note prompt (`n`). */
typedef struct console_cmdline {
    int on;
    int note;                /* the line takes a note for the selected session */
    char text[256];
    size_t len;
    char hist[CONSOLE_HIST][256];
    int n, pos;
} console_cmdline;

typedef struct console {
    shell *sh;
    const char *db_path;
    int quit, confirm_quit, page, dirty;
    const char *exec;        /* --exec lines not yet run */
    int ascii, mono;
    double bench_s;
    unsigned long frames;
    double lat_sum, lat_max; /* sample-to-screen delays, s (--bench-seconds) */
    unsigned long lat_n;
    view_bode_mode bode_mode; /* every page's Bode view */
    char msg[ML_ERR_MSG];    /* the bottom line */
    int msg_role;
    console_live live;
    console_review review;
    console_diag diag;
    console_help help;
    console_cmdline cl;
} console;

/* ---- console_state.c ---------------------------------------------------- */

/* Show a message on the bottom line (role: TUI_OK, TUI_ERR, ...). */
void console_say(console *c, int role, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* The model's curve for test t at bias_a over [lo, hi] Hz (1..100 Hz when
 * that is no range): CONSOLE_MODEL_N log-spaced f[] and h[] = H(j 2 pi f). */
void console_model_curve(const mount_params *p, const effect_set *eff, mount_test t, double bias_a,
                         double lo, double hi, double *f, double complex *h);

/* The Bode points of a stored session for the views: the runs of one test
 * at one bias, from stored results or analysed from the samples (the
 * definition, with `want`, is in console_state.c); *out is malloc'd; the
 * frequency range of the points in *lo, *hi and their bias in *bias_a.
 * Slow for an import (its samples are analysed): workers call it. */
size_t console_detail_points(store *st, const store_detail *d, int want, mount_test *test,
                             view_point **out, double *bias_a, double *lo, double *hi);

/* console_review.c: open the reading connection (0 ok, -1 shown), (re)load
 * the session list, open the selected session (or two, to compare) on the
 * worker, take the worker's result when it signals, ask the shell to add
 * a note to the selected session. */
int console_review_store(console *c);
void console_review_load(console *c);
void console_review_open(console *c);
void console_review_finish(console *c);
void console_review_note(console *c, const char *text);
/* console_diag.c: diagnose a stored session on the worker thread, take its
 * report when the worker signals (and ask the shell to store it), ask the
 * shell to adopt the extended model it found; the shell's answer. */
void console_diag_start(console *c, long long session);
void console_diag_finish(console *c);
void console_diag_adopt(console *c);
void console_diag_stored(console *c, const shell_write *w);

/* console_report.c: write the HTML report of session (0: the session in
 * view) to session-N.html and say where (`:report`, the `p` key). */
void console_report(console *c, long long session);

#endif
