/*
 * console_state.h - what the console's files share (private to ui/console*.c).
 *
 * The console is one family of files over one state: console.c (the loop,
 * the live page, drawing and keys), console_review.c (session review: a
 * read-only connection to the store, opened sessions analysed on a worker
 * thread), console_diag.c (the diagnosis on a worker thread),
 * console_next.c (the next experiment beside it: proposed in the same job,
 * run appended to the diagnosed session, diagnosed again) and, below
 * them, console_state.c (what they share: the message line, the model's
 * curve, a stored session's points).  console_keys.c is the loop's key
 * table (its handlers are the loop's actions, declared below as console.c's).
 * Calls go one way: console.c and console_keys.c call the pages, the pages
 * call console_state.c.  console_words.c is the command line's table of
 * the console's own words (`:effect FILE`, `:open ID`, ...).
 * The struct below is that state;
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
#include "core/nextexp.h"
#include "core/params.h"
#include "core/ueffs.h"
#include "db/store.h"
#include "app/shell.h"
#include "ui/tui.h"
#include "ui/views.h"

#define CONSOLE_FRAME_MS 33     /* at most 30 redraws a second */
#define CONSOLE_IDLE_MS 250     /* wait when nothing is pending */
#define CONSOLE_SCOPE_MAX 65536 /* samples copied for the scope at most */
#define CONSOLE_MODEL_N 160     /* points of the model curve */
#define CONSOLE_MAX_PTS 1024    /* Bode points shown */
#define CONSOLE_HIST 32         /* command-line history */

enum page { PAGE_LIVE, PAGE_REVIEW, PAGE_DIAG };

#define CONSOLE_MIN_W 80 /* below this, "terminal too small (need 80x24)" */
#define CONSOLE_MIN_H 24

/* ---- state: one struct per page, and what they share ---------------- */

/* The live page: controls, scope and the latest run's Bode view. */
typedef struct console_live {
    view_controls ctl;
    shell_in_force force; /* the shell's snapshot, taken once per redraw */
    shell_anc anc;        /* the rig's adaptive cancellation, as last reported (extension) */
    char refusal[ML_ERR_MSG];
    view_scope_state scope;
    sweep_sample *ring;
    double *col[4]; /* t, F, x, i */
    size_t nscope;
    view_point pts[CONSOLE_MAX_PTS];
    size_t npts;
    int bode_run;     /* run_no shown */
    int bode_pick;    /* run chosen with [ ] (0: follow the latest) */
    int bode_nruns;   /* runs with results so far */
    double bode_bias; /* the shown run's bias, A */
    mount_test bode_test;
    char bode_title[96];
    double model_f[CONSOLE_MODEL_N];
    double complex model_h[CONSOLE_MODEL_N];
    mount_params params; /* the model in force (the shell's) */
    effect_set effects;
} console_live;

/* Session review: a read-only connection to the store the shell records
 * in; the opened sessions are read and analysed on a worker. */
typedef struct console_review {
    store *st;
    view_review view;
    view_session *sessions;
    char search[128], error[ML_ERR_MSG], title[200], label[2][64];
    char *notes;
    view_point *pts[2];
    size_t npts[2];
    mount_test test;
    double model_f[CONSOLE_MODEL_N];
    double complex model_h[CONSOLE_MODEL_N];
    int stale;                  /* reload the list before the next draw */
    int run;                    /* the opened session's run shown, 0-based ([ ] step) */
    int nruns;                  /* its runs with points */
    int reopen;                 /* open again once the worker is done */
    struct console_review_job { /* the opened sessions' points, on a worker */
        pthread_t th;
        int running, pipe[2];
        char db_path[4096];
        long long ids[2];
        int run;           /* asked: the run of slot 0 to show */
        int nruns;         /* answer: slot 0's runs */
        char label[2][64]; /* answer: each slot's legend, "s3 run 2/3 bias 1.6 A" */
        char title[160];   /* answer: "session 3 run 2/3 actuator bias 1.6 A", and the
                                written effects in force: "+ cubic_rubber (cubic.eff)" */
        ml_status st;
        ml_err e;
        view_point *pts[2];
        size_t npts[2];
        mount_test test;
        char *notes;
        mount_params p; /* the model in force when it was recorded */
        effect_set eff; /* its written effects borrow from `written` */
        ueffs written;  /* the recorded model version's written effects (the worker
                                replaces them; freed with the console) */
        double bias_a, lo, hi;
    } job;
} console_review;

/* The next experiment's proposal, made in the diagnosis's job
 * (console_next.c): nextexp_design on the diagnosed data, and its script. */
typedef struct console_next_plan {
    double budget_s;      /* asked for, s */
    sweep_settings start; /* the shell's settings when asked (settle, dwell): the script runs from them */
    ml_status st;         /* ML_OK: plan and script hold the proposal; else e says why there is none */
    ml_err e;
    nx_plan plan;
    char *script; /* nextexp_script's text, malloc'd (NULL without a proposal) */
} console_next_plan;

/* The next experiment: the proposal beside the report shown, its run
 * appended to the diagnosed session, and the diagnosis before it. */
typedef struct console_next {
    double budget_s;        /* the budget proposals are made within (`:design BUDGET`), s */
    console_next_plan prop; /* the proposal for the report shown (st, e: why none) */
    int have;               /* prop was made with the report shown */
    view_next_phase phase;
    long long session;   /* the session it was appended to */
    diag_report before;  /* the diagnosis it was proposed from */
    nx_plan before_plan; /* and what it expected */
    char ended[VIEW_NEXT_TEXT];
    int pending; /* it ended while another diagnosis ran: diagnose the grown session after it */
} console_next;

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
        view_point *pts; /* the session's points where the report looks */
        size_t npts;
        mount_test test;
        double bias_a, lo, hi;
        console_next_plan next; /* the proposal, made in the same job */
    } job;
    console_next next;
    int have_rep, confirm_adopt;
    diag_report rep;
    char status[ML_ERR_MSG];
    view_point *pts;
    size_t npts;
    mount_test test;
    double f[CONSOLE_MODEL_N];
    double complex h[3][CONSOLE_MODEL_N]; /* the model before, the proposed one, and the
                                               selected candidate's (before + that effect) */
    char cand_label[48];
    /* `:effect FILE`: the written effects tried as candidates.  The keeper
     * holds every file loaded for the console's whole life (a report, a
     * running job and, once adopted, the shell's model borrow them: freed
     * after shell_free); files[] are the ones in use, at most
     * EFF_USER_MAX, each a distinct name. */
    ueffs written;
    struct console_diag_file {
        const ueff *u;
        char path[256];
    } files[EFF_USER_MAX];
    int nfiles;
    int rerun; /* re-run once the diagnosis running is done */
} console_diag;

/* The help page over any page. */
typedef struct console_help {
    int on, scroll;
} console_help;

/* The command line (`:`) and its history; also the note prompt (`n`). */
typedef struct console_cmdline {
    int on;
    int note; /* the line takes a note for the selected session */
    char text[256];
    size_t len;
    char hist[CONSOLE_HIST][256];
    int n, pos;
} console_cmdline;

typedef struct console {
    shell *sh;
    const char *db_path;
    int quit, confirm_quit, page, dirty;
    const char *exec; /* --exec lines not yet run */
    int ascii, mono;
    double bench_s;
    unsigned long frames;
    double lat_sum, lat_max; /* sample-to-screen delays, s (--bench-seconds) */
    unsigned long lat_n;
    view_bode_mode bode_mode;        /* every page's Bode view */
    int bode_table;                  /* 1: the step table instead of the Bode plot */
    int bode_cursor_on, bode_cursor; /* the Bode cursor: on, index of the point */
    const char *operator_name;       /* --operator (NULL: $USER) */
    char msg[ML_ERR_MSG];            /* the bottom line */
    int msg_role;
    console_live live;
    console_review review;
    console_diag diag;
    console_help help;
    console_cmdline cl;
} console;

/* ---- the key table (console_keys.c) --------------------------------- */

/* Where a key is pressed: a modal context takes every key; otherwise the
 * page's, its charts', then the "any" rows are tried in that order. */
typedef enum console_ctx {
    CONSOLE_CTX_CONFIRM, /* a y/n question */
    CONSOLE_CTX_CMDLINE, /* the `:` line (or a note) */
    CONSOLE_CTX_HELP,    /* the help page */
    CONSOLE_CTX_ENTRY,   /* a value being typed into a control */
    CONSOLE_CTX_SEARCH,  /* review's search text being typed */
    CONSOLE_CTX_LIVE,    /* the live page's controls */
    CONSOLE_CTX_SCOPE,   /* the scope (live page) */
    CONSOLE_CTX_BODE,    /* the Bode view (every page) */
    CONSOLE_CTX_REVIEW,
    CONSOLE_CTX_DIAG,
    CONSOLE_CTX_ANY,
    CONSOLE_CTX_COUNT
} console_ctx;

#define CONSOLE_KEY_ANY (-2) /* code[] entry: every key (a modal context's catch-all) */

/* One row: keys (printable characters in chars, others in code[], up to
 * three, 0-terminated) in ctx do fn; label and what are the help's words. */
typedef struct console_key {
    console_ctx ctx;
    const char *chars;
    int code[3];
    const char *label, *what;
    void (*fn)(struct console *c, int key);
} console_key;

extern const console_key console_keys[];
extern const size_t console_nkeys;
const char *console_ctx_name(console_ctx x);
int console_key_matches(const console_key *r, int key);
/* The modal context in force (a CONSOLE_CTX_*), or -1 for none. */
int console_key_modal(const struct console *c);
/* The row key k would run now (NULL: none, the key does nothing). */
const console_key *console_key_find(const struct console *c, int key);
/* Run that row; returns it (NULL: nothing ran). */
const console_key *console_key_dispatch(struct console *c, int key);
/* The table as the help page lists it; returns the rows written. */
size_t console_keys_help(view_key *out, size_t max);

/* ---- console_state.c ---------------------------------------------------- */

/* Show a message on the bottom line (role: TUI_OK, TUI_ERR, ...). */
void console_say(console *c, int role, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* console.c: what the key handlers call.  A zeroed console with its
 * defaults (no shell: the caller sets c->sh); the page (the review page
 * reloads its list); apply the typed value of the selected control; start
 * the sweep plan; quit (asks while a program runs); one line through the
 * shell (a refusal is shown, nothing sent; 0 sent, -1 refused); the
 * command line's keys; step the shown run of the page's Bode view. */
void console_init(console *c);
void console_set_page(console *c, int page);
void console_commit_field(console *c);
void console_start_sweep(console *c);
void console_request_quit(console *c);
int console_line(console *c, const char *line);
void console_key_cmdline(console *c, int k);
void console_step_run(console *c, int d);

/* The model's curve for test t at bias_a over [lo, hi] Hz (1..100 Hz when
 * that is no range): CONSOLE_MODEL_N log-spaced f[] and h[] = H(j 2 pi f). */
void console_model_curve(const mount_params *p, const effect_set *eff, mount_test t, double bias_a, double lo,
                         double hi, double *f, double complex *h);

/* Which run of a stored session to show, and what was found. */
typedef struct console_run_sel {
    int run;           /* in: index among the runs with steps; < 0: pick by want/bias */
    int want;          /* in (run < 0): the test wanted (-1: any) */
    double bias_a;     /* in (run < 0): the bias wanted (NAN: any), A; out: the run's */
    int nruns, run_no; /* out: runs with steps; the picked run's number */
    char appended[24]; /* out: its start when it was appended later (`run --append`), else "" */
    mount_test test;   /* out: its test */
    double lo, hi;     /* out: its points' frequency range, Hz */
} console_run_sel;
/* The Bode points of one run of a stored session for the views, from
 * stored results or analysed from the samples; *out is malloc'd.  Slow for
 * an import (its samples are analysed): workers call it. */
size_t console_detail_points(store *st, const store_detail *d, console_run_sel *sel, view_point **out);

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
/* The candidate selected on the diagnosis page changed: its curve. */
void console_diag_select(console *c);
/* `:effect ARG` (and the diagnosis page): ARG a file: load it (a bad file
 * is refused with its FILE:LINE:COL message and nothing else changes), try
 * it beside the catalogue and the files loaded before, and re-run the
 * diagnosis of the session in view; "": list the files; "-": forget them. */
void console_diag_effect(console *c, const char *arg);

/* console_next.c: the next experiment.  console_next_design runs on the
 * diagnosis's worker (it touches only out): the proposal for the report r
 * of dd within out->budget_s.  console_next_take: the job's proposal is
 * the one beside the report now (ok 0: the diagnosis failed, none), into
 * the view.  console_next_run (the `n` key, `:next`): its script run on the
 * rig appended to the diagnosed session (shell_run_appended; a refusal is
 * shown on the bottom line and nothing moves).  console_next_ended: a
 * program ended (SHELL_FINISHED): if it was the experiment, diagnose the
 * grown session; console_next_after: a diagnosis is done, diagnose the
 * grown session if it waited for it (1: started).  console_next_word:
 * `:design [BUDGET]`.  console_next_free: at exit. */
void console_next_design(diag_data *dd, const diag_report *r, console_next_plan *out);
void console_next_take(console *c, int ok);
void console_next_run(console *c);
void console_next_ended(console *c);
int console_next_after(console *c);
void console_next_word(console *c, const char *arg);
void console_next_free(console *c);
/* The view's words for the proposal p made from r (have, why, goal .. gain;
 * st != ML_OK: why is e's message), and the before/after of the diagnosis
 * before (with the proposal p it led to) and after (verdict .. came). */
void console_next_describe(ml_status st, const ml_err *e, const nx_plan *p, const diag_report *r,
                           view_diag_next *out);
void console_next_compare(const diag_report *before, const nx_plan *p, const diag_report *after,
                          view_diag_next *out);

/* ---- console_words.c: the command line's own words ------------------- */

/* One row: the word, its synopsis and help (NULL: listed with the row
 * above), and what it does with the rest of the line. */
typedef struct console_word {
    const char *name, *usage, *what;
    void (*fn)(struct console *c, const char *arg);
} console_word;
extern const console_word console_words[];
extern const size_t console_nwords;
/* Run line if its first word is a console word (1), else 0 (a script line). */
int console_word_run(console *c, const char *line);
/* The words as the help page lists them, one line each; returns the lines. */
size_t console_words_help(char (*out)[160], size_t max);

/* console_report.c: write the HTML report of session (0: the session in
 * view) to session-N.html and say where (`:report`, the `p` key). */
void console_report(console *c, long long session);

#endif
