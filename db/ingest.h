/*
 * ingest.h - live recording into the store, off the console's event loop.
 *
 * One writer thread with its own store connection takes what the loop hands
 * it (session, run and step boundaries, samples, results, events) through a
 * bounded queue and writes it in transactions committed at least every
 * commit_ms (default 100 ms) and sooner once commit_samples are pending
 * (bounding the size, hence the duration, of a commit), so a crash, a
 * SIGKILL or a power cut loses at most the last interval (synchronous=FULL:
 * a commit is on disk).  A step's samples are written as they are handed
 * in, not when the step ends: a kill in the middle of a step keeps its
 * window up to the last commit, as a step never ended (no window times, no
 * result).  A step that must be recorded again is dropped whole with
 * ingest_abort_step.  Samples are gathered into chunks of STORE_CHUNK per
 * step; the growing last chunk is rewritten at each commit, so chunks stay
 * ~1000 samples at any rate.
 *
 * Memory is bounded: the queue holds at most queue_samples samples and
 * queue_msgs messages; when full, the producer waits up to block_ms (default
 * 2000 ms) and then gets ML_ETIMEOUT (the disk cannot keep up).  After a
 * store failure the writer rolls back the open transaction, stops writing
 * and every later call returns that failure (ingest_stats says why), so the
 * loop learns of it at the next call; what was committed before stays.
 *
 * The writer is also the one place where the application's other writes
 * happen while it records: the rig's descriptor row (ingest_set_rig),
 * notes, reports and adopted models (the requests).  A request is queued
 * like everything else, so the producer never waits on its commit; the
 * writer commits what came before it, then runs it in a transaction of its
 * own, so a request that fails (a session that does not exist) is only
 * answered with its failure and does not stop the recording.  Answers come
 * back as replies (ingest_next_reply): one per request, and one per
 * recorded step with the id the store gave it, once that step is committed.
 *
 * One producer thread (the loop) calls everything below; ingest_stats may be
 * called from any thread.
 *
 * Usage:
 *     ingest *g;
 *     ingest_start(&g, path, NULL, &e);
 *     ingest_begin_session(g, &spec, &sid, &e);
 *     ingest_begin_run(g, 1, TEST_STIFFNESS, "5..80 Hz, 16 log", &e);
 *     ingest_begin_step(g, 1, 5.0, 1.0, 0.0, 0.05, &e);
 *     ingest_samples(g, t, i, x, f, NULL, n, &e);      // as they arrive
 *     ingest_end_step(g, &result, &e);   // or ingest_abort_step(g, &e): drop it
 *     ingest_end_session(g, &e);
 *     ingest_stop(g, &e);
 */
#ifndef ML_INGEST_H
#define ML_INGEST_H

#include <stddef.h>
#include <stdint.h>

#include "core/ml_err.h"
#include "db/store.h"

typedef struct ingest ingest;

typedef struct ingest_opts {
    size_t queue_samples;  /* samples the queue holds; 0: 1 << 17 (~40 ms at 3 MS/s) */
    size_t queue_msgs;     /* messages (boundaries, events, sample batches); 0: 4096 */
    int commit_ms;         /* commit interval; 0: 100; at most 250 */
    size_t commit_samples; /* commit sooner once this many are pending; 0: 1 << 17 */
    int block_ms;          /* how long a full queue blocks the producer; 0: 2000 */
} ingest_opts;

typedef struct ingest_stats {
    int64_t session;    /* the session being recorded, 0 if none */
    size_t queued_msgs; /* waiting in the queue */
    size_t queued_samples;
    uint64_t received;  /* samples handed in */
    uint64_t committed; /* samples durable in the store (aborted ones included) */
    uint64_t aborted;   /* samples of aborted steps, deleted again */
    uint64_t commits;
    double last_latency_s;    /* oldest arrival to durable, last commit */
    double max_latency_s;     /* the worst so far */
    uint64_t replies_dropped; /* replies not taken before REPLY_KEEP more came */
    ml_status last_code;      /* ML_OK, or the failure that stopped the writer */
    char last_error[ML_ERR_MSG];
} ingest_stats;

/* Start the writer on the store at path (created/upgraded as store_open).
 * opts may be NULL. */
ml_status ingest_start(ingest **out, const char *path, const ingest_opts *opts, ml_err *e);
/* Write everything queued, commit, stop the thread, close; NULL is fine.
 * Returns the writer's failure, if any. */
ml_status ingest_stop(ingest *g, ml_err *e);

/* Synchronous: returns when the session row is committed (its id is known). */
ml_status ingest_begin_session(ingest *g, const store_session_spec *spec, int64_t *session_id, ml_err *e);
/* Continue the stored session `session` instead of beginning one
 * (`mountlab run --append`; synchronous like ingest_begin_session): the
 * runs begun from now on are appended to it (store_append_run: started
 * now, on the rig of the last ingest_set_rig, numbered as the caller
 * numbers them: after the session's last run), its ended time is cleared
 * until ingest_end_session moves it to their end (store_reopen_session),
 * and nextra is the number of extra channels the session records (the
 * caller hands that many per sample, in the session's order).  ML_EINVAL
 * while a session is being recorded here (end it first) or when another
 * process records this one (ingest_session_live); ML_ENOTFOUND (the
 * writer's) when it does not exist. */
ml_status ingest_continue_session(ingest *g, int64_t session, int nextra, ml_err *e);

/* 1 while some process's writer records session of the store at db_path
 * (began or continued it, and has not ended it): the writer marks the
 * session it records with a lock on byte N of the file PATH-live beside the
 * store, which the system drops with the process, so a session whose
 * recorder crashed (ended NULL, no mark) is interrupted, not live.  0 when
 * no writer ever marked a session of that store. */
int ingest_session_live(const char *db_path, int64_t session);

ml_status ingest_begin_run(ingest *g, int run_no, mount_test test, const char *plan, ml_err *e);
/* Set-points as store_begin_step's (force_amp_n: the engine-force amplitude, N). */
ml_status ingest_begin_step(ingest *g, int step_no, double freq_hz, double bias_a, double osc_a,
                            double disp_amp_mm, double force_amp_n, ml_err *e);
/* Copies n samples (units as store_append_samples; extra[k] for each of the
 * session's extra channels, or NULL if none) into the queue. */
ml_status ingest_samples(ingest *g, const double *t, const double *current_a, const double *disp_mm,
                         const double *force_n, const double *const *extra, size_t n, ml_err *e);
/* Close the current step; r (copied) may be NULL. */
ml_status ingest_end_step(ingest *g, const store_result *r, ml_err *e);
/* Drop the current step (a retaken window): the writer deletes its row and
 * every sample of it - also those already committed - in its transaction
 * (store_delete_step), so after the next commit nothing of it is left, and
 * the same step_no may be begun again.  A crash before that commit leaves
 * the step as it was last committed.  ML_EINVAL when no step is open. */
ml_status ingest_abort_step(ingest *g, ml_err *e);
ml_status ingest_event(ingest *g, store_event_kind kind, double t_s, const char *text, ml_err *e);
ml_status ingest_end_session(ingest *g, ml_err *e);
/* Wait until everything handed in so far is committed. */
ml_status ingest_flush(ingest *g, ml_err *e);

void ingest_get_stats(ingest *g, ingest_stats *out);

/* The rig's descriptor row (store_add_rig), written before the next
 * session begins, which then refers to it. */
ml_status ingest_set_rig(ingest *g, const char *name, const char *descriptor_json, ml_err *e);

/* ---- requests: queued, committed by the writer, answered by a reply ---- */

/* Each returns once the request is queued (ML_EINVAL on bad arguments,
 * the writer's failure, ML_ETIMEOUT when the queue stays full) and sets
 * *token (may be NULL), which its reply carries.  session is any stored
 * session (not only the one being recorded). */
ml_status ingest_add_note(ingest *g, int64_t session, const char *text, uint64_t *token, ml_err *e);
/* The session's operator (store_set_operator); answered as INGEST_REPLY_OPERATOR. */
ml_status ingest_set_operator(ingest *g, int64_t session, const char *name, uint64_t *token, ml_err *e);
ml_status ingest_add_report(ingest *g, int64_t session, const char *kind, const char *json, uint64_t *token,
                            ml_err *e);
/* Store the model as a new version (parent: the version it extends, 0 =
 * none; source "diagnose", ...) and adopt it, in one transaction; the
 * reply's id is the new version. */
ml_status ingest_adopt_model(ingest *g, int64_t parent, const mount_params *p, const effect_set *eff,
                             const char *source, int64_t session, uint64_t *token, ml_err *e);

typedef enum ingest_reply_kind {
    INGEST_REPLY_STEP, /* a recorded step is committed: run_no, step_no, id */
    INGEST_REPLY_NOTE, /* the answers to the requests, by token */
    INGEST_REPLY_REPORT,
    INGEST_REPLY_MODEL, /* id: the model version adopted */
    INGEST_REPLY_OPERATOR
} ingest_reply_kind;

typedef struct ingest_reply {
    ingest_reply_kind kind;
    ml_status status; /* ML_OK, or why the request was not stored */
    uint64_t token;   /* the request's; 0 for INGEST_REPLY_STEP */
    int64_t session;
    int run_no, step_no;  /* INGEST_REPLY_STEP */
    int64_t id;           /* the step's or the model version's id */
    char msg[ML_ERR_MSG]; /* the failure, "" when status is ML_OK */
} ingest_reply;

/* Take the oldest reply not taken yet: 1 and *out filled, or 0 if none.
 * Never waits. */
int ingest_next_reply(ingest *g, ingest_reply *out);

#endif
