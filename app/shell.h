/*
 * shell.h - the imperative shell: the rig link, the recorder, the sweep
 * engine and the per-step analysis behind one poll() wait point.
 *
 * Both faces of mountlab use it: the headless `mountlab run` (ui/cli_run)
 * and the ncurses console (ui/console).  The shell owns
 *   - the link to the rig (drivers/link: "sim" or a port path), whose
 *     samples feed a ring buffer for the scope and the sweep engine;
 *   - the sweep engine (core/sweep), whose rig commands it sends and whose
 *     acks it returns;
 *   - the live recorder (db/): one session per shell, a run per sweep run, a
 *     step per recorded window with its samples, its fitted result and the
 *     model's prediction, and every event (or, shell_run_appended, a stored
 *     session continued: its program's runs appended to it);
 *   - the analysis of each step (core/phasor) and the adopted model's
 *     prediction for it (core/mount mount_response where the closed forms
 *     are exact; otherwise core/predict on the step's window: harmonic
 *     balance, or the time-domain predictor for a written effect);
 * and waits in exactly one place, shell_poll(), on the link's descriptor, a
 * timer and whatever descriptors the caller adds (the console's terminal
 * and its signal self-pipe).  The data flows one way: link -> ring -> engine
 * -> analysis -> store and the screen's read-only views.
 *
 * Every operator action is a line of the script grammar (core/script.h):
 * shell_command("set bias 1.0") goes through the same parser and the same
 * interlocks as a script, so the console can do nothing a script cannot.
 *
 * Usage (headless):
 *     shell_opts o = shell_opts_default();  o.port = "sim"; o.db_path = path;
 *     shell *sh = shell_new(&o, &e);
 *     if (shell_load_script(sh, text, "sweep.txt", &e) != ML_OK) ...   // exit 2, nothing moved
 *     while (!(shell_poll(sh, 100, NULL, 0, &e) & SHELL_FINISHED)) ...
 *     ml_status st = shell_program_status(sh, &e);
 *     shell_free(sh);
 *
 * Not thread-safe: one thread calls everything.  Units: A, mm, N, Hz, s.
 */
#ifndef ML_SHELL_H
#define ML_SHELL_H

#include <complex.h>
#include <poll.h>
#include <stddef.h>

#include "core/ml_err.h"
#include "core/mount.h"
#include "core/sweep.h"

struct diag_report;

typedef struct shell_opts {
    const char *port;          /* "sim" (the built-in virtual rig) or a device/pty path */
    const char *db_path;       /* the session store; NULL: record nothing (tests, dry runs) */
    const char *operator_name; /* recorded with the session; NULL = app/login.h's */
    const char *session_note;  /* recorded with the session; NULL = none */
    size_t ring_samples;       /* scope ring capacity in samples (default 65536) */
    int defer_session;         /* 1: create the store session only when the first
                                program starts (run: a refused script leaves the
                                store unchanged); 0: at shell_new */
} shell_opts;

shell_opts shell_opts_default(void);

typedef struct shell shell;

/* Open the link (and the store, when db_path is set) and start the engine
 * idle.  NULL + *e when the port or the store cannot be opened (ML_EIO,
 * ML_ELINK, ML_EPROTO, ML_EDB). */
shell *shell_new(const shell_opts *o, ml_err *e);
/* Closes the session, returns the rig to rest if a program was running. */
void shell_free(shell *sh);

/* shell_poll's flags: what changed this turn (redraw once per turn). */
#define SHELL_SAMPLES 0x01u   /* new samples in the scope ring */
#define SHELL_STEP 0x02u      /* a new step result (shell_result_count grew) */
#define SHELL_STATE 0x04u     /* engine state, progress or status changed */
#define SHELL_EVENT 0x08u     /* a new event or note (shell_event_count grew) */
#define SHELL_FINISHED 0x10u  /* a program ended (this turn) */
#define SHELL_ABORTED 0x20u   /* ... and it did not end well: shell_program_status */
#define SHELL_EXTRA 0x40u     /* one of the caller's extra descriptors has revents */
#define SHELL_LINK_DOWN 0x80u /* the link is down (set every turn until it is back UP) */
#define SHELL_STORED 0x100u   /* the writer answered a request (shell_get_write) */

/* Wait up to timeout_ms (the shell shortens it to its own timers) on the
 * link, the timer and extra[0..nextra) (their revents are filled in), then
 * do the turn's work: read samples, feed the engine, send its commands,
 * analyse and record finished steps.  Returns SHELL_* flags; a failure of
 * the link or the store is reported through the flags and *e (the program,
 * if any, stops: exit 1), never by returning early without the flags. */
unsigned shell_poll(shell *sh, int timeout_ms, struct pollfd *extra, int nextra, ml_err *e);

/* ---- operator commands ---------------------------------------------- */

/* Parse and check a whole script (core/script: every line, every interlock,
 * simulated from the present set-points), then start it as one program that
 * ends with the rig at rest.  ML_EPARSE / ML_EINTERLOCK with
 * "NAME:LINE: what" (every bad line, one per line of e->msg) and nothing sent
 * when it is refused. */
ml_status shell_load_script(shell *sh, const char *text, const char *name, ml_err *e);

/* Run a script appended to the stored session `session` (`mountlab run
 * --append SESSION SCRIPT`; the console's diagnosis page on the session it
 * has open): the script is parsed and checked exactly as shell_load_script
 * does, then run as one program ending with the rig at rest, but its runs
 * are recorded into that session, numbered after its last run, each with
 * its own start time and the rig it was taken on (store_append_run); when
 * the program ends, the session's ended time moves to the end of these runs
 * (SHELL_FINISHED's turn waits for that commit) and shell_get_status still
 * names the session (appended = 1).  The next program the shell starts
 * records a session of its own again; a session of the shell's own that was
 * being recorded is ended first.  The shell's read-only connection reads the
 * session, so data flows one way: store -> check -> writer.
 *
 * Refused before anything moves or is stored (the rig only opened):
 *   - ML_EPARSE / ML_EINTERLOCK: the script, as shell_load_script;
 *   - ML_ENOTFOUND: no such session;
 *   - ML_EINVAL: the session is still being recorded (here, or by another
 *     process: ingest_session_live), it records a channel this rig does not,
 *     or this rig's descriptor is not the one the session was recorded on
 *     (a session without a rig, an import, included) and force is 0; the
 *     message names both rigs and the descriptor's members that differ.
 * With force, a rig that differs is recorded as an event of the session
 * ("the rig differs (appended with --force): ...").  Also ML_EINVAL with no
 * store or while a program runs, ML_ELINK with the link down.  name is the
 * script's, for messages ("sweep.txt:7: ..."). */
ml_status shell_run_appended(shell *sh, long long session, const char *text, const char *name, int force,
                             ml_err *e);

/* One console command line (script grammar): `set ...` applies at once,
 * `sweep ...`, `stream`, `wait`, `zero` start a one-line program (the rig is
 * not returned to rest afterwards), `note` is recorded at once.  Also the
 * console-only words `stop`, `hold`, `resume`.  While a program runs only
 * note/stop/hold/resume are accepted (ML_EINVAL otherwise). */
ml_status shell_command(shell *sh, const char *line, ml_err *e);

void shell_stop(shell *sh);

/* Use this model (an adopted version, id as in the store) for every
 * prediction from now on (the shell does so itself when an adoption it
 * asked for is stored), so the next step's residual is against it.  The
 * written effects eff borrows (effects.h) must outlive the shell: the
 * caller's keeper (core/ueffs.h) is freed after shell_free. */
void shell_set_model(shell *sh, const mount_params *p, const effect_set *eff, long long model_id);
/* The model in force (any pointer may be NULL). */
void shell_get_model(const shell *sh, mount_params *p, effect_set *eff, long long *model_id);

/* The settings a script loaded now starts from (the last program's `set`
 * lines: settle, dwell, set-points), e.g. for the next experiment's plan
 * (core/nextexp.h, nx_opts.start), whose rig time they decide. */
void shell_get_settings(const shell *sh, sweep_settings *out);
void shell_hold(shell *sh);
void shell_resume(shell *sh);

/* How the last program ended (ML_OK while none has failed). */
ml_status shell_program_status(const shell *sh, ml_err *e);
/* 1 while a program runs. */
int shell_busy(const shell *sh);

/* ---- the views' writes -------------------------------------------------
 * A view never writes to the store: it asks the shell, which queues the
 * write for the store's writer thread (db/ingest) and returns at once; the
 * loop never waits on the commit.  The outcome comes back at a later turn
 * as SHELL_STORED, and shell_get_write says which and how.  ML_EINVAL when
 * there is no store (db_path NULL) or the request makes no sense. */

/* A note on session (<= 0: the one being recorded, whose notes are also
 * events of shell_event_at at once). */
ml_status shell_add_note(shell *sh, long long session, const char *text, ml_err *e);
/* The operator of session (<= 0: the one being recorded): who ran it, as
 * the review list shows it (`:operator NAME` in the console). */
ml_status shell_set_operator(shell *sh, long long session, const char *name, ml_err *e);
/* A report (kind "diagnose", json as diagnose_json writes it) on session. */
ml_status shell_add_report(shell *sh, long long session, const char *kind, const char *json, ml_err *e);
/* Adopt what the diagnosis r of session found: the shell asks core/diagnose
 * for the extended model, and queues it as a new model version (parent:
 * the one in force) adopted in the same transaction; once stored, the
 * shell predicts with it (shell_get_model).  ML_EINVAL when r's verdict is
 * DIAG_NONE (nothing to adopt) or DIAG_UNEXPLAINED (diagnose_adoptable: no
 * model explains the data), or an adoption is still being stored.
 * r's written effects are stored with the version (their texts); the
 * keeper of them must outlive the shell, as for shell_set_model. */
ml_status shell_adopt_diagnosis(shell *sh, const struct diag_report *r, long long session, ml_err *e);

typedef enum shell_write_kind {
    SHELL_WRITE_NONE,
    SHELL_WRITE_NOTE,
    SHELL_WRITE_REPORT,
    SHELL_WRITE_MODEL,
    SHELL_WRITE_OPERATOR
} shell_write_kind;

/* The last request the writer answered, and how many so far. */
typedef struct shell_write {
    shell_write_kind kind;
    ml_status status;       /* ML_OK: stored */
    long long session;      /* the session it was for */
    long long id;           /* SHELL_WRITE_MODEL: the version adopted */
    char error[ML_ERR_MSG]; /* why not, when status is not ML_OK */
    unsigned long long done, failed;
} shell_write;
void shell_get_write(const shell *sh, shell_write *out);

/* ---- read-only views for the screen -------------------------------- */

typedef struct shell_status {
    char port[256];                                  /* what was opened */
    int link_up;                                     /* 1 while the link works */
    char link_state[16];                             /* "connecting", "up", "lost" (link_state_str) */
    double rate_hz;                                  /* measured sample rate */
    unsigned long long samples, crc_errors, dropped; /* link counters */
    int store_open;                                  /* 1 when recording */
    long long session_id;                            /* store session, 0 = none yet */
    int appended;                                    /* 1: session_id is a stored session the
                                                        last program appended to */
    char db_path[256];
    char last_error[ML_ERR_MSG]; /* "" = none */
} shell_status;

void shell_get_status(const shell *sh, shell_status *out);
void shell_get_progress(const shell *sh, sweep_progress *out);

/* What is in force on the rig: the one source the console's Controls
 * panel, scope legend and status line all read.  The set-points are the
 * rig's, from its acknowledgements (a command counts once the rig ACKed
 * it, not when it was sent); the program's position (run r of m, step k of
 * n, time left) and the active limits are the engine's.  After a link loss
 * the set-points are unknown (known = 0) until the rig acknowledges again.
 * Units: A, mm, Hz, s; limits in their channel's unit (N, mm, A). */
typedef struct shell_in_force {
    int known;                 /* 1: sp was acknowledged since the link came up */
    sweep_setpoints sp;        /* acknowledged test, bias, osc, amp, freq (0: no excitation) */
    int pending;               /* commands sent and not yet acknowledged */
    sweep_state state;         /* the engine's state */
    int busy, held;            /* a program runs / it is held */
    int run_no, runs_total;    /* run r of m of the program (0: none) */
    int step_no, steps_in_run; /* step k of n of the run, k from 1 (0: none) */
    int steps_done, steps_total;
    double step_freq_hz; /* the step being taken, Hz (0: none) */
    double remaining_s;  /* expected seconds left */
    int nlimits;         /* the abort limits in force (set limit, the defaults) */
    sweep_limit limits[SWEEP_MAX_LIMITS];
    sweep_interlock il;              /* the hard interlocks: coil rating, gap current, travel */
    int limit_tripped;               /* 1: the last program stopped on a limit */
    char limit_text[SWEEP_TEXT_LEN]; /* its event text, "" = none */
} shell_in_force;
void shell_get_in_force(const shell *sh, shell_in_force *out);

/* Copy the newest n (at most max) samples of the scope ring into out,
 * oldest first; returns n. */
size_t shell_scope(const shell *sh, sweep_sample *out, size_t max);

/* A step's result: the measured transfer function with its standard error,
 * the model's prediction and their normalised distance. */
typedef struct shell_result {
    long long step_id; /* store id, once the writer has committed the step and
                                  said so (a later turn than SHELL_STEP's first); 0
                                  before, or if not recorded */
    int run_no, step_no;
    mount_test test;
    sweep_setpoints sp; /* freq_hz is the step's frequency */
    size_t nsamples;
    double complex meas;  /* F/X (N/mm) or F/I (N/A): mount_test_unit(test) */
    double se;            /* standard error of Re and of Im of meas, same unit */
    double complex model; /* mount_response with the adopted model */
    double resid;         /* |meas - model| / se (normalised residual) */
    double thd;           /* force harmonic distortion, 1 */
    int ok;               /* 0: the fit failed (too few samples); meas invalid */
    /* transmissibility (extension, issue 24): the current law measured (I/F_e, A/N), the
     * reduction zeta_Tr = T_r over the model's passive T_r measured (its standard error
     * per component, zeta_se), and the reduction the model predicts for the law in
     * force (the controller's H(s) as the rig runs it: Tustin at its rate, held); with
     * no law in force, the model's reduction is that of the measured law */
    double complex law, zeta, zeta_model;
    double zeta_se;
} shell_result;

/* ---- adaptive cancellation (extension, issue 24) ------------------------ */

/* The secondary path F_T/I at freq_hz (N/A) in test t.  With x_e imposed
 * (stiffness, tuning) it is eq. 4.24's F_T/I, which an actuator step of this
 * session measures: the latest one at this frequency and bias is used when
 * there is one (*measured = 1), else the model in force.  With the engine
 * mass on the mount (transmissibility) the path is T_r(I/F_e = 1) - T_r(0)
 * of eq. 4.30, from the model (an actuator step holds x_e: another
 * configuration).  measured may be NULL. */
double complex shell_secondary_path(const shell *sh, mount_test t, double freq_hz, int *measured);

/* The cancellation as the rig last reported it, and what the model says of it. */
typedef struct shell_anc {
    int known;            /* 1: the rig has reported (the rest is meaningful) */
    int state;            /* anc_state (core/anc.h) */
    int why;              /* anc_why, when it stopped itself */
    double complex w;     /* the current's component at the frequency, A */
    double complex ft;    /* F_T's phasor there, N */
    double w_max;         /* the rig's limit on |W|, A */
    double ft0;           /* |F_T| there when the adaptation began, N (0: unknown) */
    double freq_hz;       /* the frequency in force, Hz */
    double complex w_opt; /* the model's optimum: the current that cancels F_T, A */
    int opt_fits;         /* 1: |w_opt| within w_max */
    int path_measured;    /* 1: the secondary path sent was a measured actuator step's */
} shell_anc;
void shell_get_anc(const shell *sh, shell_anc *out);

size_t shell_result_count(const shell *sh);
/* i in 0..count-1, oldest first; NULL if out of range.  Valid until the
 * next shell_poll. */
const shell_result *shell_result_at(const shell *sh, size_t i);

/* Events and notes, oldest first (the last SHELL_EVENT_KEEP are kept). */
#define SHELL_EVENT_KEEP 64
typedef struct shell_event {
    double t_host; /* seconds since shell_new */
    sweep_level level;
    int line; /* program line, 0 = none */
    char text[SWEEP_TEXT_LEN];
} shell_event;
size_t shell_event_count(const shell *sh);                    /* total ever, not only kept */
const shell_event *shell_event_at(const shell *sh, size_t i); /* i < count, NULL if dropped */

#endif
