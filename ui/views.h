/*
 * views.h - the console's panels, each drawn from plain structs.
 *
 * A view reads; it never changes the rig, the store or the model.  The
 * console (ui/console.c) copies what the shell, the store and the diagnosis
 * say into these structs once per redraw and calls the views with a
 * rectangle of the screen; the views lay themselves out inside it and draw
 * through ui/tui.h (text) and ui/plot.h (charts).  Keeping the views free of
 * the shell's and the store's types lets them be drawn from any source: the
 * live rig, a stored session, a comparison.
 *
 * Every view works from 80x24 upwards and degrades by dropping detail
 * (labels, the second chart), never by drawing outside its rectangle.
 * Units: Hz, A, mm, N, s, degrees.
 */
#ifndef ML_VIEWS_H
#define ML_VIEWS_H

#include <complex.h>
#include <stddef.h>

#include "core/mount.h"

typedef struct view_rect {
    int row, col, w, h;
} view_rect;

/* The largest chart a view draws, in cells (bigger screens are clipped). */
#define VIEW_MAX_W 320
#define VIEW_MAX_H 120

/* ---- the scope --------------------------------------------------------- */

enum { VIEW_CH_FORCE, VIEW_CH_DISP, VIEW_CH_CURR, VIEW_NCH };

/* The operator's scope settings (the console changes them on keys). */
typedef struct view_scope_state {
    int paused;              /* 1: show the frozen copy */
    int sel;                 /* channel whose scale the y axis shows: VIEW_CH_* */
    int autoscale[VIEW_NCH]; /* 1: each channel fits its window */
    double span[VIEW_NCH];   /* half-height of the screen in channel units when not auto */
    double cycles;           /* excitation periods shown (2..50); without excitation,
                              cycles / 10 Hz seconds */
    int cursor_on;           /* 1: show the cursor and its readout */
    double cursor;           /* cursor position, 0..1 of the window */
    int hidden[VIEW_NCH];    /* 1: channel not drawn */
} view_scope_state;

void view_scope_state_init(view_scope_state *s);

/* Samples to draw, oldest first (the console's copy of the ring). */
typedef struct view_scope_data {
    size_t n;
    const double *t;            /* s, rising */
    const double *ch[VIEW_NCH]; /* N, mm, A */
    double freq_hz;             /* excitation now (0 = none): trigger and window */
    int ref;                    /* trigger channel: VIEW_CH_DISP (shaker tests) or
                                  VIEW_CH_CURR (coil tests) */
    double model_force_amp;     /* the model's force amplitude at freq, N (0 = none):
                                  drawn as a dashed envelope +-amp about the mean */
    double limit[VIEW_NCH];     /* the active limit of each channel, |value| (N, mm, A;
                                  0 = none): drawn as marks at +-limit on the y axis
                                  when in range, with the window's peak beside it */
    double gap_a;               /* the current that closes the air gap, A (0 = none):
                                  a second mark on the current channel */
} view_scope_data;

/* Index of the first sample of the window to show: the latest rising
 * crossing of the reference channel through its mean (with hysteresis of
 * 10 % of its range) that leaves window_s of samples after it; without a
 * usable crossing, the phase reference of the rig clock (t * freq integer);
 * without excitation, the newest window.  Stable for a periodic signal: the
 * same phase starts every frame. */
size_t view_scope_trigger(const double *t, const double *ref, size_t n, double freq_hz, double window_s);

/* Window length the state asks for at freq_hz, s. */
double view_scope_window(const view_scope_state *s, double freq_hz);

void view_scope_draw(view_rect r, const view_scope_state *s, const view_scope_data *d);

/* ---- the Bode view ----------------------------------------------------- */

typedef enum view_bode_mode { VIEW_BODE_MAGPHASE, VIEW_BODE_REIM, VIEW_BODE_MODES } view_bode_mode;

typedef struct view_point {
    double freq_hz;
    double complex h;     /* measured transfer function (mount_test_unit) */
    double se;            /* standard error of Re and of Im */
    int has_model;        /* 1: model, resid and thd below are known */
    double complex model; /* the model's value at freq_hz */
    double resid;         /* |h - model| / se (normalised residual) */
    double thd;           /* force harmonic distortion, 1 (NAN = unknown) */
    int run_no, step_no;  /* where it was measured (0 = unknown) */
} view_point;

typedef struct view_bode_data {
    mount_test test;       /* unit and labels */
    const view_point *pts; /* measured, in any order */
    size_t npts;
    const view_point *pts2; /* a second session (comparison), or NULL */
    size_t npts2;
    const double *model_f; /* the model's curve on a frequency grid */
    const double complex *model_h;
    size_t nmodel;
    const double complex *model2_h;          /* a second model (the proposed one) on the same
                                       grid, or NULL: drawn as '~' marks */
    const double complex *model3_h;          /* a third (the selected candidate), or NULL: '+' */
    const char *label_model2, *label_model3; /* their legend names */
    const char *title;                       /* e.g. "session 12 run 2/3 actuator bias 1.6 A" */
    const char *label1, *label2;             /* legend names of pts and pts2 */
    int cursor;                              /* index into pts sorted by frequency, -1 = none:
                                      a readout of frequency, measured, model, residual */
} view_bode_data;

void view_bode_draw(view_rect r, view_bode_mode mode, const view_bode_data *d);

/* The step table: one row per point (run, step, Hz, |H|, phase, the model's,
 * the normalised residual, THD), in frequency order, scrolled to keep
 * d->cursor visible. */
void view_steps_draw(view_rect r, const view_bode_data *d);

/* ---- controls and the status line -------------------------------------- */

/* The control fields, in screen order. */
typedef enum view_field {
    VIEW_F_TEST,
    VIEW_F_BIAS,
    VIEW_F_OSC,
    VIEW_F_AMP,
    VIEW_F_FREQ,
    VIEW_F_FROM,
    VIEW_F_TO,
    VIEW_F_POINTS,
    VIEW_F_SPACING,
    VIEW_F_COUNT
} view_field;

/* Name and unit of a field ("Bias", "A"). */
const char *view_field_name(view_field f);
const char *view_field_unit(view_field f);

/* The set-points of the rig, A, mm, Hz. */
typedef struct view_setpoints {
    mount_test test;
    double bias_a, osc_a, amp_mm, freq_hz;
} view_setpoints;

typedef struct view_controls {
    view_setpoints plan;   /* planned: what the operator set */
    view_setpoints force;  /* in force: the rig's acknowledgements */
    int force_known;       /* 0: unknown (link down, nothing acked) */
    double from_hz, to_hz; /* the sweep plan */
    int points, log_spacing;
    int sel;     /* selected field, VIEW_F_* */
    int editing; /* 1: edit[] is being typed into sel */
    char edit[64];
    int busy;                  /* a program runs */
    const char *state;         /* "idle", "record" ... (sweep_state_name) */
    int held;                  /* the program is held (h resumes it) */
    int run_no, runs_total;    /* run r of m (0: none) */
    int step_no, steps_in_run; /* step k of n of the run (0: none) */
    int steps_done, steps_total;
    double step_freq_hz, remaining_s;
    const char *refusal; /* last refusal, or NULL */
} view_controls;

void view_controls_draw(view_rect r, const view_controls *c);

typedef struct view_status {
    const char *port;
    int link_up; /* 0: the rate shows as "--" (nothing arrives) */
    double rate_hz;
    unsigned long long samples, crc_errors, dropped;
    int store_open;
    long long session_id;
    int paused; /* the scope is frozen */
} view_status;

/* One line. */
void view_status_draw(view_rect r, const view_status *s);

/* ---- session review ---------------------------------------------------- */

typedef struct view_session {
    long long id;
    char started[24]; /* ISO 8601, UTC */
    char operator_[32];
    char tests[48];
    int nruns;
    size_t nsteps;
    char note[128];
} view_session;

typedef struct view_review {
    const view_session *s;
    size_t n;
    size_t sel;                 /* selected row */
    size_t top;                 /* first row shown (the view keeps sel visible) */
    long long open_id, mark_id; /* the opened session and the one marked to compare */
    const char *search;         /* the filter in force, "" = none */
    int searching;              /* 1: the search text is being typed */
    const char *error;          /* e.g. "no store" */
    const char *notes;          /* the opened session's notes, or NULL */
} view_review;

/* The list in the top part of r; returns the rows used, so the console can
 * draw the opened session's curves (view_bode_draw) below. */
int view_review_draw(view_rect r, view_review *v);

/* ---- diagnosis --------------------------------------------------------- */

#define VIEW_DIAG_MAX 12

typedef struct view_diag_where {
    char test[16];
    double f_lo, f_hi, bias_lo, bias_hi;
    char what[160];
} view_diag_where;

typedef struct view_diag_cand {
    char name[32];
    char predictor[20]; /* diagnose_predictor_name: "closed form", "time domain", ... */
    int written;        /* 1: an effect a person wrote (`:effect FILE`) */
    double gap, bic;
    char params[96]; /* "tau_e=0.0009 (0.0008..0.0010)" */
} view_diag_cand;

/* The next experiment beside the diagnosis (ui/console_next.c): the
 * proposal the diagnosis leads to (core/nextexp.h), its run on the rig
 * appended to the session, and the diagnosis before and after it. */
typedef enum view_next_phase {
    VIEW_NEXT_IDLE,    /* a proposal (or why there is none) beside the report */
    VIEW_NEXT_RUNNING, /* its script runs on the rig, appended to the session */
    VIEW_NEXT_REDIAG,  /* it ended: the grown session is being diagnosed */
    VIEW_NEXT_DONE     /* the diagnosis before and after it, side by side */
} view_next_phase;

#define VIEW_NEXT_TEXT 240

typedef struct view_diag_next {
    int have;                  /* 1: a proposal (goal .. gain below) */
    char why[VIEW_NEXT_TEXT];  /* have 0: why there is none ("" : nothing to say) */
    char goal[16];             /* nextexp_goal_name: "separate", "pin", "detect" */
    int nsteps;                /* steps proposed */
    double seconds, budget_s;  /* its rig time and the budget it was made for, s */
    char shape[600];           /* the proposal's sentence for people (nx_plan.summary) */
    char gain[VIEW_NEXT_TEXT]; /* the expected gain, one line */
    view_next_phase phase;
    long long session; /* the session it runs or ran appended to */
    char progress[96]; /* VIEW_NEXT_RUNNING: "run 1/4 step 1/1, 5 s left" */
    /* VIEW_NEXT_DONE: [0] before, [1] after */
    char verdict[2][16];
    double gap_before[2], gap_after[2];
    char named[2][VIEW_NEXT_TEXT]; /* the verdict's effects with parameters, or its alternatives */
    char expected[VIEW_NEXT_TEXT]; /* what the proposal expected */
    char came[VIEW_NEXT_TEXT];     /* what the diagnosis after it says of the same figure */
    char ended[VIEW_NEXT_TEXT];    /* "" : the experiment ended well; else how it stopped */
} view_diag_next;

typedef struct view_diag {
    int have; /* 0: no diagnosis yet (text says how) */
    long long session_id;
    const char *status;      /* "running ...", an error, or NULL */
    char verdict[16];        /* diagnose_verdict_name: "effect", "none", "refit", ... */
    const char *detail;      /* the report's description (e.g. of an unexplained
                                          residual), wrapped; NULL = none */
    int adoptable;           /* the verdict's model may be adopted (core/diagnose) */
    char not_adoptable[200]; /* why not, when a model was proposed but may not be */
    char effect[32];         /* the named effect ("" if none) */
    char effect_params[128];
    char refit[128]; /* moved nominal parameters */
    double gap_before, gap_after;
    int nwritten;         /* written effects that were candidates (0: the catalogue's only) */
    double gap_catalogue; /* ... then the best gap of the catalogue alone (without them) */
    double gap_written;   /* ... and with them: the verdict's (unexplained: the best reached) */
    int gap_is_best;      /* unexplained: gap_after is the best gap any model
                                          reached, not a proposed model's */
    size_t nwhere, ncand;
    view_diag_where where[VIEW_DIAG_MAX];
    view_diag_cand cand[VIEW_DIAG_MAX];
    size_t sel;  /* selected candidate */
    int adopted; /* 1: the new model is in force */
    view_diag_next next;
} view_diag;

/* Text part (verdict, where, candidates) in r; returns the rows used, the
 * console draws the before/after curves below. */
int view_diag_draw(view_rect r, const view_diag *d);

/* Text s wrapped at blanks into rows row.. of width w at col (at most
 * maxrows), in role; returns the rows used.  The views' one wrapper. */
int view_wrap(int row, int col, int w, int maxrows, int role, const char *s);

/* ---- help -------------------------------------------------------------- */

typedef struct view_key {
    const char *keys;  /* "q", "Up/Down", ":" */
    const char *where; /* "any", "live", "review", "diagnosis", "scope" */
    const char *what;
} view_key;

/* The table of keys and, below it, the command-line words (cmds may be NULL). */
void view_help_draw(view_rect r, const view_key *keys, size_t nkeys, const char *const *cmds, size_t ncmds,
                    int scroll);

#endif
