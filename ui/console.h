/*
 * console.h - what the console's files share (private to ui/console*.c).
 *
 * The console is one family of files over one state: console.c (the loop,
 * the live page, drawing and keys), console_review.c (session review on a
 * second, reading connection to the store) and console_diag.c (the
 * diagnosis on a worker thread).  The struct below is that state; nothing
 * outside the family sees it (the rest of the program knows console_main()
 * from ui/cli.h only).
 */
#ifndef ML_CONSOLE_H
#define ML_CONSOLE_H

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

/* ---- state ----------------------------------------------------------- */

typedef struct console {
    shell *sh;
    int quit, confirm_quit, page, help, help_scroll, dirty;
    const char *exec;        /* --exec lines not yet run */
    int ascii, mono;
    double bench_s;
    unsigned long frames;
    double lat_sum, lat_max; /* sample-to-screen delays, s (--bench-seconds) */
    unsigned long lat_n;
    /* live */
    view_controls ctl;
    char refusal[ML_ERR_MSG];
    view_scope_state scope;
    sweep_sample *ring;
    double *col[4]; /* t, F, x, i */
    size_t nscope;
    view_bode_mode bode_mode;
    view_point pts[CONSOLE_MAX_PTS];
    size_t npts;
    int bode_run;   /* run_no shown */
    mount_test bode_test;
    double model_f[CONSOLE_MODEL_N];
    double complex model_h[CONSOLE_MODEL_N];
    mount_params params;
    effect_set effects;
    /* command line and messages */
    int cmd_on;
    char cmd[256];
    size_t cmd_len;
    char hist[CONSOLE_HIST][256];
    int nhist, hist_pos;
    char msg[ML_ERR_MSG];
    int msg_role;
    /* review: a second, reading connection to the store the shell records in */
    const char *db_path;
    store *st;
    view_review rv;
    view_session *sessions;
    char rv_search[128], rv_error[ML_ERR_MSG], rv_title[128], rv_label[2][32];
    char *rv_notes;
    view_point *rv_pts[2];
    size_t rv_npts[2];
    mount_test rv_test;
    double rv_model_f[CONSOLE_MODEL_N];
    double complex rv_model_h[CONSOLE_MODEL_N];
    int rv_stale;           /* reload the list before the next draw */
    int note_on;            /* the bottom line takes a note for the selected session */
    /* diagnosis: a worker thread (seconds of fitting must not stop the loop) */
    view_diag dg;
    struct {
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
    } job;
    int have_rep, confirm_adopt;
    diag_report rep;
    char dg_status[ML_ERR_MSG];
    view_point *dg_pts;
    size_t dg_npts;
    mount_test dg_test;
    double dg_f[CONSOLE_MODEL_N];
    double complex dg_h[2][CONSOLE_MODEL_N];
} console;

/* Show a message on the bottom line (role: TUI_OK, TUI_ERR, ...). */
void console_say(console *c, int role, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* console_review.c: open the reading connection (0 ok, -1 shown), (re)load
 * the session list, open the selected session (or two, to compare), add a
 * note to the selected session. */
int console_review_store(console *c);
void console_review_load(console *c);
void console_review_open(console *c);
void console_review_note(console *c, const char *text);
/* The Bode points of a stored session for the views: the runs of one test
 * at one bias, from stored results or analysed from the samples (the
 * definition, with `want`, is in console_review.c); *out is malloc'd. */
size_t console_detail_points(store *st, const store_detail *d, int want, mount_test *test,
                             view_point **out);

/* console_diag.c: diagnose a stored session on the worker thread, take its
 * report when the worker signals, adopt the extended model it found. */
void console_diag_start(console *c, long long session);
void console_diag_finish(console *c);
void console_diag_adopt(console *c);

#endif
