/*
 * store.h - the session store: one SQLite file holding everything a lab keeps.
 *
 * What it holds (schema in db/schema.c, prose in docs/store.md): rigs (their
 * capability descriptor, JSON), sessions (operator, start, notes, the model
 * parameters in force), runs (test, sweep plan), steps (set-points and the
 * recorded window), raw samples (chunks of up to STORE_CHUNK samples, lossless),
 * per-step results (phasors with standard errors, the transfer function),
 * model versions (parameters + effect set, with a parent link and one adopted
 * version; the texts of the written effects a version uses), diagnosis reports (JSON) and events (limits, faults, link losses,
 * notes).
 *
 * Workloads: `import` writes ~80k samples in one transaction (all or
 * nothing); live recording (db/ingest, on its own thread and connection)
 * appends samples and commits every <= 250 ms; the console and the CLI read.
 * The file is in WAL mode with synchronous=FULL, foreign keys on and a busy
 * timeout, so a second process may review read-only while another records,
 * and a commit that returned survives a crash, SIGKILL or power loss.
 *
 * A `store` is one connection; use it from one thread at a time.  Every
 * function returns ML_OK or fills *e (SQLite's text appended); ML_ENOTFOUND
 * for an unknown id; ML_EINVAL for a bad argument; ML_EDB for SQLite failures.
 *
 * Usage:
 *     store *st; ml_err e = {0};
 *     if (store_open(&st, path, 0, &e) != ML_OK) return cli_fail(&e);
 *     int64_t sid;
 *     store_import_dataset(st, ds, "ada", "first try", &sid, &e);
 *     store_close(st);
 *
 * Text is stored as valid UTF-8: an ill-formed sequence in a name, note or
 * metadata value is stored as U+FFFD (core/json.h's json_utf8_clean).
 *
 * Units: s, A, mm, N, Hz as in dataset.h; wall-clock times are Unix seconds
 * (UTC).
 */
#ifndef ML_STORE_H
#define ML_STORE_H

#include <complex.h>
#include <stddef.h>
#include <stdint.h>

#include "core/dataset.h"
#include "core/effects.h"
#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"
#include "core/sine.h"
#include "core/ueffs.h"

typedef struct store store;

enum {
    STORE_READONLY = 1u << 0,          /* open an existing file read-only (no migration) */
    STORE_NO_AUTOCHECKPOINT = 1u << 1, /* commits never copy the WAL back into the file:
                                          another connection calls store_checkpoint */
};

#define STORE_CHUNK 1000 /* samples per BLOB chunk written by the store */
#define STORE_TEXT 256   /* fixed text fields in the listing structs */

/* Open (creating it unless STORE_READONLY) the store at path, upgrading an
 * older schema in place (store_schema_version).  A read-only open of an
 * older or newer schema is refused (ML_EDB, says which version). */
ml_status store_open(store **st, const char *path, unsigned flags, ml_err *e);
void store_close(store *st); /* NULL is fine */
/* Copy committed WAL content back into the database file without blocking
 * writers (a passive checkpoint); for a helper thread beside a writer opened
 * with STORE_NO_AUTOCHECKPOINT. */
ml_status store_checkpoint(store *st, ml_err *e);
/* The schema version of the open file (PRAGMA user_version). */
int store_schema_version(store *st);

/* Explicit transactions, for batching (db/ingest).  Calls made outside one
 * are each their own transaction.  Nesting is refused (ML_EINVAL). */
ml_status store_tx_begin(store *st, ml_err *e);
ml_status store_tx_commit(store *st, ml_err *e);
void store_tx_rollback(store *st);

/* ---- rigs -------------------------------------------------------------- */

/* Record a rig by its capability descriptor (JSON text); an identical
 * descriptor already stored returns the same id. */
ml_status store_add_rig(store *st, const char *name, const char *descriptor_json, int64_t *rig_id, ml_err *e);

/* ---- sessions ---------------------------------------------------------- */

/* What a live session starts with.  NULL / 0 fields are omitted. */
typedef struct store_session_spec {
    const char *operator_;
    const char *note;
    int64_t rig_id;        /* 0: none */
    double sample_rate_hz; /* 0: unknown */
    int nextra;            /* extra channels recorded beyond t,i,x,F */
    const char *extra_name[DS_MAX_EXTRA];
    const mount_params *params; /* the model in force, or NULL */
    const effect_set *effects;  /* its effects, or NULL */
    int64_t model_id;           /* the model version in force, 0: none */
} store_session_spec;

/* One line of the session list. */
typedef struct store_session {
    int64_t id;
    int64_t started;      /* Unix s */
    char started_iso[24]; /* "2026-12-14T01:02:03Z" */
    int64_t ended;        /* Unix s (an import: its start); 0 while a live
                                      recording runs, or if it was interrupted */
    char operator_[64];
    char note[STORE_TEXT]; /* the session note, truncated to fit */
    char tests[64];        /* the tests of its runs, "stiffness,actuator" */
    int nruns;
    size_t nsteps, nsamples;
    int64_t rig_id, model_id; /* 0: none */
} store_session;

/* Filters for store_list_sessions; zero / NULL fields match everything. */
typedef struct store_filter {
    int64_t since, until;  /* started in [since, until), Unix s */
    const char *operator_; /* exact operator name */
    const char *test;      /* has a run of this test ("actuator") */
    const char *search;    /* substring of the note, notes or events */
} store_filter;

/* Sessions matching f (may be NULL), oldest first.  *out is malloc'ed
 * (free() it); *n may be 0. */
ml_status store_list_sessions(store *st, const store_filter *f, store_session **out, size_t *n, ml_err *e);

/* Import a whole dataset as a new session in ONE transaction: either every
 * run, step and sample is stored, or nothing is (the store is unchanged).
 * operator_ / note may be NULL; the dataset's metadata is kept verbatim so
 * an export reproduces it. */
ml_status store_import_dataset(store *st, const dataset *d, const char *operator_, const char *note,
                               int64_t *session_id, ml_err *e);

/* Load a session's runs, steps and samples into a new dataset (ds_free it).
 * Metadata: the stored metadata, plus operator / notes if it had none. */
ml_status store_load_session(store *st, int64_t session, dataset **out, ml_err *e);

/* Append text to the session's notes (one line each) and log a note event. */
ml_status store_add_note(store *st, int64_t session, const char *text, ml_err *e);
/* Set the session's operator (<= 63 bytes kept) and log it as an event.
 * ML_ENOTFOUND for no such session. */
ml_status store_set_operator(store *st, int64_t session, const char *name, ml_err *e);

/* ---- live recording (one step at a time; see db/ingest for the thread) ---- */

ml_status store_begin_session(store *st, const store_session_spec *spec, int64_t *session_id, ml_err *e);
/* Mark the session finished (its `ended` time). */
ml_status store_end_session(store *st, int64_t session, ml_err *e);
/* plan: the sweep plan as text ("stiffness 5..80 Hz, 16 log"), may be NULL.
 * The run's start time is now; its rig is the session's. */
ml_status store_begin_run(store *st, int64_t session, int run_no, mount_test test, const char *plan,
                          int64_t *run_id, ml_err *e);

/* ---- appending to a stored session (`mountlab run --append`) ------------ */

/* What an append needs to know of the session it continues. */
typedef struct store_append_target {
    int64_t session;
    int64_t ended;             /* Unix s; 0: open (being recorded) or interrupted */
    int last_run;              /* its highest run number, 0: no run */
    int64_t rig_id;            /* the rig it was recorded on, 0: none (an import) */
    char rig_name[STORE_TEXT]; /* that rig's name ("" when none) */
    char *rig_descriptor;      /* its descriptor JSON (malloc'd: free() it), NULL when none */
    double sample_rate_hz;     /* 0: unknown */
    int nextra;                /* the extra channels it records, in order */
    char extra_name[DS_MAX_EXTRA][DS_NAME_LEN];
} store_append_target;

/* Read the session an append would continue.  ML_ENOTFOUND for no such
 * session.  Reads only: any connection, read-only included. */
ml_status store_get_append_target(store *st, int64_t session, store_append_target *out, ml_err *e);

/* The session is being appended to: its ended time is cleared (NULL: open)
 * until store_end_session moves it to the end of the appended runs, so a
 * crash in between leaves it as interrupted, never as ended before its last
 * runs.  ML_ENOTFOUND for no such session. */
ml_status store_reopen_session(store *st, int64_t session, ml_err *e);

/* A run appended to a stored session: as store_begin_run, marked appended
 * (store_run_info.appended), started now, taken on rig rig_id (0: the
 * session's).  run_no must be above the session's runs (UNIQUE otherwise:
 * ML_EDB). */
ml_status store_append_run(store *st, int64_t session, int run_no, mount_test test, const char *plan,
                           int64_t rig_id, int64_t *run_id, ml_err *e);
/* force_amp_n: the engine-force amplitude set-point, N (transmissibility; 0 otherwise). */
ml_status store_begin_step(store *st, int64_t run, int step_no, double freq_hz, double bias_a, double osc_a,
                           double disp_amp_mm, double force_amp_n, int64_t *step_id, ml_err *e);
/* Append n samples to a step: t (s, rising, also across calls), current (A),
 * displacement (mm), force (N), and extra[k][0..n) for each of the session's
 * extra channels (extra may be NULL if it has none).  Written as chunks of
 * at most STORE_CHUNK samples; lossless (float32 when every value of a
 * channel in a chunk is exactly a float, else float64). */
ml_status store_append_samples(store *st, int64_t step, const double *t, const double *current_a,
                               const double *disp_mm, const double *force_n, const double *const *extra, size_t n,
                               ml_err *e);
/* Write (or rewrite, same seq) chunk seq of a step from n values of each of
 * the session's channels (t, current, displacement, force, extras...).
 * For writers that batch on their own (db/ingest rewrites the growing
 * last chunk at each commit); n <= STORE_CHUNK is advised, not required. */
ml_status store_write_chunk(store *st, int64_t step, int64_t seq, const double *const *ch, int nch, size_t n,
                            ml_err *e);
/* Close a step: records its window (first and last t) and, if r != NULL,
 * its results (store_put_result). */
struct store_result;
ml_status store_end_step(store *st, int64_t step, const struct store_result *r, ml_err *e);

/* Delete a step with its samples and results (a live recording's retaken
 * window: db/ingest's ingest_abort_step).  ML_ENOTFOUND for an unknown id. */
ml_status store_delete_step(store *st, int64_t step, ml_err *e);

/* The id of step step_no of run run_no of a session (e.g. to attach results
 * to an imported session). */
ml_status store_find_step(store *st, int64_t session, int run_no, int step_no, int64_t *step_id, ml_err *e);

/* ---- per-step results -------------------------------------------------- */

/* The analysis of one step (core/sine's fits of the measured channels and
 * the test's transfer function at the fundamental). */
typedef struct store_result {
    sine_fit current, disp, force; /* fits of i (A), x (mm), F (N) */
    double complex tf;             /* F/X (N/mm) or F/I (N/A): mount_test_unit */
    double tf_se;                  /* standard error of Re and of Im of tf */
    double derived;                /* |tf|: dynamic stiffness N/mm or gain N/A */
    double thd;                    /* THD of the test's output channel (force; acceleration
                                       in the plunger test), 1; NAN: not known (a result
                                       stored before schema version 4) */
    /* extension (the transmissibility test with a current law, issue 24): */
    int has_law;               /* 1: the four below are meaningful */
    double complex law;        /* the current law measured, I/F_e, A/N */
    double complex zeta;       /* the reduction measured: T_r / T_r,passive of the model */
    double complex zeta_model; /* the reduction the model predicts for the law run */
} store_result;

/* Write (or replace) the results of a step. */
ml_status store_put_result(store *st, int64_t step, const store_result *r, ml_err *e);
/* Read them; ML_ENOTFOUND if the step has none. */
ml_status store_get_result(store *st, int64_t step, store_result *r, ml_err *e);

/* ---- session detail (console review, overlays) -------------------------- */

typedef struct store_step_info {
    int64_t id;
    int step_no;
    double freq_hz, bias_a, osc_a, disp_amp_mm; /* set-points */
    double force_amp_n;                         /* engine-force amplitude, N (transmissibility) */
    double t0, t1;                              /* recorded window, s */
    size_t nsamples;
    int has_result; /* result below is valid */
    store_result result;
} store_step_info;

typedef struct store_run_info {
    int64_t id;
    int run_no;
    mount_test test;
    char plan[STORE_TEXT];
    int64_t started;      /* when it began, Unix s; 0: the session's start (schema < 6, an import) */
    char started_iso[24]; /* "2026-12-17T21:04:05Z", "" when started is 0 */
    int64_t rig_id;       /* the rig it was taken on, 0: the session's */
    int appended;         /* 1: appended to the session later (`mountlab run --append`) */
    size_t nsteps;
    store_step_info *steps;
} store_run_info;

typedef struct store_detail {
    store_session s;
    char *notes; /* all notes, full text (owned) */
    double sample_rate_hz;
    int has_params; /* params / effects below are the model in force */
    mount_params params;
    effect_set effects; /* its written effects (the session's model version's
                                      texts, compiled) borrow from `written` below */
    ueffs written;      /* owned: freed by store_detail_free */
    size_t nruns;
    store_run_info *runs;
} store_detail;

/* A session's runs, steps (set-points, windows, counts) and stored results,
 * without samples.  Free with store_detail_free (d->effects is valid until
 * then).  A written effect of the session's model version that no longer
 * compiles is ML_EDB naming the version and the file's message. */
ml_status store_get_detail(store *st, int64_t session, store_detail **out, ml_err *e);
/* Two sessions read in one snapshot, to overlay their curves side by side. */
ml_status store_get_pair(store *st, int64_t a, int64_t b, store_detail **da, store_detail **db, ml_err *e);
void store_detail_free(store_detail *d);

/* ---- events ------------------------------------------------------------ */

typedef enum store_event_kind {
    STORE_EV_NOTE,  /* an operator note */
    STORE_EV_LIMIT, /* an abort limit tripped */
    STORE_EV_FAULT, /* the rig reported a fault */
    STORE_EV_LINK,  /* the link was lost or came back */
    STORE_EV_INFO,  /* anything else worth a line in the log */
    STORE_EV_COUNT
} store_event_kind;

const char *store_event_name(store_event_kind k); /* "note", "limit", ... */

typedef struct store_event {
    int64_t id;
    double at;  /* wall clock, Unix s (ms resolution) */
    double t_s; /* rig time, s; NAN if none */
    store_event_kind kind;
    char text[STORE_TEXT];
} store_event;

/* Log an event in a session (session 0: not tied to one). t_s may be NAN. */
ml_status store_add_event(store *st, int64_t session, store_event_kind kind, double t_s, const char *text,
                          ml_err *e);
/* A session's events in time order (malloc'ed; free()). */
ml_status store_list_events(store *st, int64_t session, store_event **out, size_t *n, ml_err *e);

/* ---- model versions ---------------------------------------------------- */

/* Store a model version: parameters, effects (effects_format text), where
 * it came from ("identify", "diagnose", "manual"), the session it was fitted
 * on (0: none) and its parent version (0: none).  The text of every written
 * effect switched on in eff (ueff_text, with its name and file) is stored
 * with it; the effects must stay alive until the call returns. */
ml_status store_add_model(store *st, int64_t parent, const mount_params *p, const effect_set *eff,
                          const char *origin, int64_t session, int64_t *id, ml_err *e);
/* Make version id the adopted one (exactly one is adopted at a time). */
ml_status store_adopt_model(store *st, int64_t id, ml_err *e);
/* The adopted version; params_nominal(), effects_none() and *id = 0 when
 * none is.  Any output pointer may be NULL.
 *
 * Written effects: the version's stored texts are compiled into `written`
 * (core/ueffs.h) and registered on *eff before its effects are read, so
 * *eff is valid while `written` keeps them (the caller frees it).
 * `written` may be NULL when eff is NULL; a version with written effects
 * read into an eff with no keeper is ML_EINVAL.  A stored text that does
 * not compile (or names the catalogue) is ML_EDB naming the version. */
ml_status store_get_adopted_model(store *st, mount_params *p, effect_set *eff, int64_t *id, ueffs *written,
                                  ml_err *e);

typedef struct store_model {
    int64_t id, parent, session;
    int64_t created; /* Unix s */
    char origin[64];
    int adopted;
    mount_params params;
    effect_set effects;
} store_model;

/* One version, its effects read as store_get_adopted_model reads them
 * into the keeper `written`.  written NULL: the effects are not read
 * (out->effects is effects_none(); for the lineage: ids, origins). */
ml_status store_get_model(store *st, int64_t id, store_model *out, ueffs *written, ml_err *e);
/* Every version, oldest first (malloc'ed; free()); effects as for
 * store_get_model (a keeper must hold every version's written effects:
 * pass NULL to list, then store_get_model the ones needed). */
ml_status store_list_models(store *st, store_model **out, size_t *n, ueffs *written, ml_err *e);

/* ---- reports ----------------------------------------------------------- */

/* Store a JSON report (kind: "diagnose", "identify", ...) on a session;
 * json must be valid JSON (ML_EINVAL otherwise). */
ml_status store_add_report(store *st, int64_t session, const char *kind, const char *json, ml_err *e);
/* The latest report of that kind (malloc'ed string; free()), ML_ENOTFOUND if none. */
ml_status store_get_report(store *st, int64_t session, const char *kind, char **json, ml_err *e);

/* ---- reading back for reports ------------------------------------------ */

/* A rig's name and capability descriptor (JSON, malloc'ed; free()). */
ml_status store_get_rig(store *st, int64_t rig_id, char name[STORE_TEXT], char **descriptor, ml_err *e);

/* JSON text (a stored report, a rig descriptor) as a flat tree, parsed by
 * SQLite's json_tree so that the project holds no second JSON parser: nodes
 * in document order, each parent before its children, node 0 the root.
 * Callers that render a report walk it generically, so a field added to a
 * report shows without a change here. */
typedef enum store_json_type {
    STORE_JSON_NULL,
    STORE_JSON_TRUE,
    STORE_JSON_FALSE,
    STORE_JSON_NUMBER,
    STORE_JSON_TEXT,
    STORE_JSON_ARRAY,
    STORE_JSON_OBJECT
} store_json_type;

typedef struct store_json_node {
    int parent;   /* index of the parent node, -1 for the root */
    int index;    /* position in the parent array, -1 in an object */
    char key[64]; /* member name in the parent object ("" otherwise; truncated) */
    store_json_type type;
    double num; /* STORE_JSON_NUMBER */
    char *text; /* TEXT: the decoded string; NUMBER: as written; else NULL */
} store_json_node;

/* Parse json into *out (store_json_free it); ML_EPARSE if it is not JSON. */
ml_status store_json_tree(store *st, const char *json, store_json_node **out, size_t *n, ml_err *e);
void store_json_free(store_json_node *nodes, size_t n);

#endif
