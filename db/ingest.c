/*
 * ingest.c - the store's writer thread for live recording (see ingest.h).
 *
 * Two FIFOs under one mutex: a ring of messages and a ring of samples (one
 * array per channel).  A sample batch is a message holding only a count; its
 * values are the next ones in the sample ring, so the producer coalesces
 * consecutive batches into the queue's tail message and a burst of small
 * hand-ins costs one message.  The producer copies into free ring space
 * without the lock (only it writes there, and the writer never reads past
 * what has been published); the writer copies out into its chunk buffer,
 * then frees the space.
 *
 * The writer opens a transaction at the first message after a commit and
 * commits when commit_ms has passed since it began, immediately for the
 * synchronous requests (session start, end, flush), and when stopping.
 */
#include "db/ingest.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

enum msg_kind {
    M_SESSION,
    M_RUN,
    M_STEP,
    M_SAMPLES,
    M_END_STEP,
    M_ABORT_STEP,
    M_EVENT,
    M_END_SESSION,
    M_CONTINUE, /* a stored session is appended to */
    M_FLUSH,
    M_RIG,
    /* the requests: each in a transaction of its own, answered by a reply */
    M_NOTE,
    M_REPORT,
    M_MODEL,
    M_OPERATOR
};

typedef struct msg {
    enum msg_kind kind;
    double arrival;  /* monotonic s, when handed in */
    uint64_t ticket; /* synchronous requests: what to acknowledge */
    union {
        struct {
            int run_no;
            mount_test test;
            char plan[STORE_TEXT];
        } run;
        struct {
            int step_no;
            double freq_hz, bias_a, osc_a, disp_amp_mm, force_amp_n;
        } step;
        size_t n;          /* M_SAMPLES: values waiting in the sample ring */
        int64_t continued; /* M_CONTINUE: the session */
        struct {
            int has;
            store_result r;
        } end;
        struct {
            store_event_kind kind;
            double t_s;
            char text[STORE_TEXT];
        } ev;
        struct {
            char *name, *json;
        } rig;   /* malloc'd, the writer frees */
        struct { /* M_NOTE, M_REPORT, M_MODEL */
            uint64_t token;
            int64_t session, parent;
            char kind[32]; /* report kind, model source */
            char *text;    /* note, report JSON: malloc'd */
            mount_params p;
            effect_set eff;
        } req;
    } u;
} msg;

#define REPLY_KEEP 1024   /* replies not taken yet; the oldest go first */
#define PENDING_STEPS 256 /* step ids reported at the next commit, at most */

enum { NCH_MAX = 4 + DS_MAX_EXTRA };

struct ingest {
    pthread_t thread, ckpt_thread;
    int ckpt_running;
    pthread_mutex_t mu;
    pthread_cond_t more;  /* to the writer: queued, or stop */
    pthread_cond_t space; /* to the producer: queue space freed */
    pthread_cond_t acked; /* to the producer: a synchronous request done */
    char *path;
    ingest_opts o;
    msg *q;
    size_t qcap, qhead, qn;
    double *ring[NCH_MAX];
    size_t rcap, rhead, rn;
    int nch;          /* channels of the current session */
    int stop, opened; /* opened: 1 ok, -1 failed */
    uint64_t next_ticket, done_ticket;
    /* the session being started (M_SESSION), copied from the caller */
    store_session_spec spec;
    char spec_op[256], spec_note[2048], spec_extra[DS_MAX_EXTRA][DS_NAME_LEN];
    mount_params spec_params;
    effect_set spec_effects;
    int64_t new_session;
    ingest_stats st; /* under mu */
    ml_err fail;     /* the writer's failure (st.last_code) */
    /* producer-side state, for refusing calls out of order */
    int p_session, p_run, p_step;
    uint64_t next_token;
    /* the live marks: byte N of PATH-live is locked while session N is
       recorded (live_fd: -1 until the first session; live_session: the
       byte held, 0 none); the writer and the producer take turns on them
       (the synchronous requests) */
    int live_fd;
    int64_t live_session;
    /* replies to the producer, under mu */
    ingest_reply reply[REPLY_KEEP];
    size_t rp_head, rp_n;
};

/* ---- time -------------------------------------------------------------- */

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void abs_deadline(struct timespec *ts, double at)
{
    ts->tv_sec = (time_t)at;
    ts->tv_nsec = (long)((at - (double)ts->tv_sec) * 1e9);
    if (ts->tv_nsec >= 1000000000L) {
        ts->tv_sec++;
        ts->tv_nsec -= 1000000000L;
    }
}

/* ---- the live marks ---------------------------------------------------- */

/* An open file description's lock (OFD: two connections of one process
 * see each other's; it goes with the descriptor, so a crash or SIGKILL
 * drops it) on byte `session` of PATH-live. */
#ifdef F_OFD_SETLK
#define LIVE_SETLK F_OFD_SETLK
#define LIVE_GETLK F_OFD_GETLK
#else
#define LIVE_SETLK F_SETLK
#define LIVE_GETLK F_GETLK
#endif

static int live_open(const char *db_path, int create)
{
    char p[4096];
    if (snprintf(p, sizeof p, "%s-live", db_path) >= (int)sizeof p)
        return -1;
    int fd = open(p, O_RDWR | O_CLOEXEC | (create ? O_CREAT : 0), 0644);
    return fd >= 0 || create ? fd : open(p, O_RDONLY | O_CLOEXEC);
}

static int live_lock(int fd, int64_t session, short type)
{
    struct flock fl = {.l_type = type, .l_whence = SEEK_SET, .l_start = (off_t)session, .l_len = 1};
    return fcntl(fd, LIVE_SETLK, &fl);
}

/* Mark session live (best effort: a store whose folder cannot take the
 * file records unmarked); -1 when another holds the mark. */
static int live_hold(ingest *g, int64_t session)
{
    if (g->live_fd < 0)
        g->live_fd = live_open(g->path, 1);
    if (g->live_fd < 0)
        return 0;
    if (g->live_session && g->live_session != session)
        live_lock(g->live_fd, g->live_session, F_UNLCK);
    g->live_session = 0;
    if (live_lock(g->live_fd, session, F_WRLCK) != 0)
        return errno == EACCES || errno == EAGAIN ? -1 : 0;
    g->live_session = session;
    return 0;
}

static void live_release(ingest *g)
{
    if (g->live_fd >= 0 && g->live_session)
        live_lock(g->live_fd, g->live_session, F_UNLCK);
    g->live_session = 0;
}

int ingest_session_live(const char *db_path, int64_t session)
{
    int fd = db_path && session > 0 ? live_open(db_path, 0) : -1;
    if (fd < 0)
        return 0; /* no recorder ever marked a session of this store */
    struct flock fl = {.l_type = F_WRLCK, .l_whence = SEEK_SET, .l_start = (off_t)session, .l_len = 1};
    int live = fcntl(fd, LIVE_GETLK, &fl) == 0 && fl.l_type != F_UNLCK;
    close(fd);
    return live;
}

/* ---- the writer -------------------------------------------------------- */

typedef struct writer {
    ingest *g;
    store *st;
    int in_tx;
    double tx_start, tx_oldest;
    uint64_t tx_samples;
    int64_t session, run, step;
    int run_no, step_no; /* of the open run and step */
    int64_t rig_id;      /* the rig row for the next session (M_RIG) */
    int appending;       /* the session is a stored one continued (M_CONTINUE):
                            its runs are appended runs, on rig_id */
    int step_open;
    ingest_reply pending[PENDING_STEPS]; /* steps ended in the open transaction */
    size_t npending;
    uint64_t step_samples;            /* handed in for the open step */
    double acc[NCH_MAX][STORE_CHUNK]; /* the step's growing chunk */
    size_t acc_n;
    int acc_dirty; /* acc holds samples not yet written */
    int64_t seq;
    ml_err e;
} writer;

static ml_status write_acc(writer *w)
{
    if (!w->acc_dirty || w->acc_n == 0)
        return ML_OK;
    const double *ch[NCH_MAX];
    for (int c = 0; c < w->g->nch; c++)
        ch[c] = w->acc[c];
    ml_status s = store_write_chunk(w->st, w->step, w->seq, ch, w->g->nch, w->acc_n, &w->e);
    w->acc_dirty = 0;
    if (w->acc_n == STORE_CHUNK) {
        w->seq++;
        w->acc_n = 0;
    }
    return s;
}

/* Under mu: queue a reply for the producer (the oldest is dropped when
 * REPLY_KEEP are waiting). */
static void reply_locked(ingest *g, const ingest_reply *r)
{
    if (g->rp_n == REPLY_KEEP) {
        g->rp_head = (g->rp_head + 1) % REPLY_KEEP;
        g->rp_n--;
        g->st.replies_dropped++;
    }
    g->reply[(g->rp_head + g->rp_n) % REPLY_KEEP] = *r;
    g->rp_n++;
}

static ml_status commit(writer *w)
{
    if (!w->in_tx)
        return ML_OK;
    ml_status s = write_acc(w);
    if (s == ML_OK)
        s = store_tx_commit(w->st, &w->e);
    w->in_tx = 0;
    if (s != ML_OK)
        return s;
    double lat = mono() - w->tx_oldest;
    pthread_mutex_lock(&w->g->mu);
    for (size_t k = 0; k < w->npending; k++) /* the steps are durable now */
        reply_locked(w->g, &w->pending[k]);
    w->npending = 0;
    w->g->st.committed += w->tx_samples;
    w->g->st.commits++;
    w->g->st.last_latency_s = lat;
    if (lat > w->g->st.max_latency_s)
        w->g->st.max_latency_s = lat;
    pthread_mutex_unlock(&w->g->mu);
    w->tx_samples = 0;
    return ML_OK;
}

static ml_status close_step(writer *w, const store_result *r)
{
    if (!w->step_open)
        return ML_OK;
    ml_status s = write_acc(w);
    if (s == ML_OK)
        s = store_end_step(w->st, w->step, r, &w->e);
    w->step_open = 0;
    w->acc_n = 0;
    if (s == ML_OK) {
        if (w->npending == PENDING_STEPS) { /* commit() publishes them: make room */
            s = commit(w);
            if (s == ML_OK)
                s = store_tx_begin(w->st, &w->e);
            w->in_tx = s == ML_OK;
            w->tx_start = w->tx_oldest = mono();
        }
        if (s == ML_OK)
            w->pending[w->npending++] = (ingest_reply){.kind = INGEST_REPLY_STEP,
                                                       .status = ML_OK,
                                                       .session = w->session,
                                                       .run_no = w->run_no,
                                                       .step_no = w->step_no,
                                                       .id = w->step};
    }
    return s;
}

/* A request (note, report, model) in a transaction of its own, after what
 * came before it is committed: its failure (a session that does not exist,
 * say) is answered to the producer and does not stop the recording. */
static ml_status handle_request(writer *w, msg *m)
{
    ml_status s = commit(w);
    if (s != ML_OK) {
        free(m->u.req.text); /* writer_failed follows; the producer hears of it at its next call */
        m->u.req.text = NULL;
        return s;
    }
    ml_err e = {0};
    ingest_reply r = {.token = m->u.req.token, .session = m->u.req.session};
    switch (m->kind) {
    case M_NOTE:
        r.kind = INGEST_REPLY_NOTE;
        r.status = store_add_note(w->st, m->u.req.session, m->u.req.text, &e);
        break;
    case M_OPERATOR:
        r.kind = INGEST_REPLY_OPERATOR;
        r.status = store_set_operator(w->st, m->u.req.session, m->u.req.text, &e);
        break;
    case M_REPORT:
        r.kind = INGEST_REPLY_REPORT;
        r.status = store_add_report(w->st, m->u.req.session, m->u.req.kind, m->u.req.text, &e);
        break;
    default:
        r.kind = INGEST_REPLY_MODEL;
        r.status = store_tx_begin(w->st, &e);
        if (r.status == ML_OK) {
            r.status = store_add_model(w->st, m->u.req.parent, &m->u.req.p, &m->u.req.eff, m->u.req.kind,
                                       m->u.req.session, &r.id, &e);
            if (r.status == ML_OK)
                r.status = store_adopt_model(w->st, r.id, &e);
            if (r.status == ML_OK)
                r.status = store_tx_commit(w->st, &e);
            else
                store_tx_rollback(w->st);
        }
        if (r.status != ML_OK)
            r.id = 0;
        break;
    }
    free(m->u.req.text);
    m->u.req.text = NULL;
    if (r.status != ML_OK)
        snprintf(r.msg, sizeof r.msg, "%s", e.msg[0] ? e.msg : ml_status_str(r.status));
    pthread_mutex_lock(&w->g->mu);
    reply_locked(w->g, &r);
    pthread_mutex_unlock(&w->g->mu);
    return ML_OK;
}

/* Move n samples from the ring into the step's chunks, then free them. */
static ml_status take_samples(writer *w, size_t n, int discard)
{
    ingest *g = w->g;
    size_t pos = g->rhead, left = n; /* rhead is only moved by this thread */
    ml_status s = ML_OK;
    while (left && !discard && s == ML_OK) {
        size_t k = STORE_CHUNK - w->acc_n;
        if (k > left)
            k = left;
        if (k > g->rcap - pos)
            k = g->rcap - pos;
        for (int c = 0; c < g->nch; c++)
            memcpy(&w->acc[c][w->acc_n], &g->ring[c][pos], k * sizeof(double));
        w->acc_n += k;
        w->acc_dirty = 1;
        pos = (pos + k) % g->rcap;
        left -= k;
        if (w->acc_n == STORE_CHUNK)
            s = write_acc(w);
    }
    if (!discard) {
        w->tx_samples += n;
        w->step_samples += n;
    }
    pthread_mutex_lock(&g->mu);
    g->rhead = (g->rhead + n) % g->rcap;
    g->rn -= n;
    pthread_cond_signal(&g->space);
    pthread_mutex_unlock(&g->mu);
    return s;
}

static ml_status handle(writer *w, msg *m)
{
    ingest *g = w->g;
    ml_status s = ML_OK;
    switch (m->kind) {
    case M_SESSION:
        s = close_step(w, NULL);
        if (s == ML_OK && g->spec.rig_id == 0)
            g->spec.rig_id = w->rig_id;
        if (s == ML_OK)
            s = store_begin_session(w->st, &g->spec, &w->session, &w->e);
        if (s == ML_OK)
            s = commit(w);
        if (s == ML_OK)
            live_hold(g, w->session); /* a new id: no one else holds it */
        w->appending = 0;
        break;
    case M_CONTINUE:
        s = close_step(w, NULL);
        if (s == ML_OK)
            s = store_reopen_session(w->st, m->u.continued, &w->e);
        if (s == ML_OK) {
            w->session = m->u.continued;
            w->appending = 1;
            s = commit(w);
        }
        break;
    case M_RUN:
        s = close_step(w, NULL);
        if (s == ML_OK)
            s = w->appending ? store_append_run(w->st, w->session, m->u.run.run_no, m->u.run.test, m->u.run.plan,
                                                w->rig_id, &w->run, &w->e)
                             : store_begin_run(w->st, w->session, m->u.run.run_no, m->u.run.test, m->u.run.plan,
                                               &w->run, &w->e);
        w->run_no = m->u.run.run_no;
        break;
    case M_STEP:
        s = close_step(w, NULL);
        if (s == ML_OK)
            s = store_begin_step(w->st, w->run, m->u.step.step_no, m->u.step.freq_hz, m->u.step.bias_a,
                                 m->u.step.osc_a, m->u.step.disp_amp_mm, m->u.step.force_amp_n, &w->step, &w->e);
        w->step_open = s == ML_OK;
        w->step_no = m->u.step.step_no;
        w->step_samples = 0;
        w->seq = 0;
        w->acc_n = 0;
        w->acc_dirty = 0;
        break;
    case M_SAMPLES:
        s = take_samples(w, m->u.n, 0);
        break;
    case M_END_STEP:
        s = close_step(w, m->u.end.has ? &m->u.end.r : NULL);
        break;
    case M_ABORT_STEP:
        /* Everything of the step, committed or not: the deletion commits
         * with this transaction, so a crash leaves the step either as it
         * was (a partial window, never ended) or gone - never half-deleted. */
        if (w->step_open) {
            s = store_delete_step(w->st, w->step, &w->e);
            w->step_open = 0;
            w->acc_n = 0;
            w->acc_dirty = 0;
            if (s == ML_OK) {
                pthread_mutex_lock(&g->mu);
                g->st.aborted += w->step_samples;
                pthread_mutex_unlock(&g->mu);
            }
        }
        break;
    case M_EVENT:
        s = store_add_event(w->st, w->session, m->u.ev.kind, m->u.ev.t_s, m->u.ev.text, &w->e);
        break;
    case M_END_SESSION:
        s = close_step(w, NULL);
        if (s == ML_OK && w->session)
            s = store_end_session(w->st, w->session, &w->e);
        if (s == ML_OK)
            s = commit(w);
        if (s == ML_OK)
            live_release(g);
        w->appending = 0;
        break;
    case M_FLUSH:
        s = commit(w);
        break;
    case M_RIG:
        s = store_add_rig(w->st, m->u.rig.name, m->u.rig.json, &w->rig_id, &w->e);
        free(m->u.rig.name);
        free(m->u.rig.json);
        break;
    case M_NOTE:
    case M_REPORT:
    case M_MODEL:
    case M_OPERATOR:
        s = handle_request(w, m);
        break;
    }
    return s;
}

static void writer_failed(writer *w, ml_status s)
{
    ingest *g = w->g;
    if (w->in_tx)
        store_tx_rollback(w->st);
    w->in_tx = 0;
    pthread_mutex_lock(&g->mu);
    if (g->st.last_code == ML_OK) {
        g->fail = w->e;
        g->fail.code = s;
        g->st.last_code = s;
        snprintf(g->st.last_error, sizeof g->st.last_error, "%s", w->e.msg);
    }
    pthread_cond_broadcast(&g->acked);
    pthread_cond_broadcast(&g->space);
    pthread_mutex_unlock(&g->mu);
}

/* A message the stopped writer will not handle: free its payload, answer
 * a request with the writer's failure. */
static void refuse(ingest *g, msg *m)
{
    if (m->kind == M_RIG) {
        free(m->u.rig.name);
        free(m->u.rig.json);
    } else if (m->kind == M_NOTE || m->kind == M_REPORT || m->kind == M_MODEL || m->kind == M_OPERATOR) {
        free(m->u.req.text);
        ingest_reply r = {.kind = m->kind == M_NOTE       ? INGEST_REPLY_NOTE
                                  : m->kind == M_REPORT   ? INGEST_REPLY_REPORT
                                  : m->kind == M_OPERATOR ? INGEST_REPLY_OPERATOR
                                                          : INGEST_REPLY_MODEL,
                          .token = m->u.req.token,
                          .session = m->u.req.session};
        pthread_mutex_lock(&g->mu);
        r.status = g->st.last_code != ML_OK ? g->st.last_code : ML_EDB;
        snprintf(r.msg, sizeof r.msg, "not stored: %s", g->st.last_error);
        reply_locked(g, &r);
        pthread_mutex_unlock(&g->mu);
    }
}

static void *writer_main(void *arg)
{
    ingest *g = arg;
    writer *w = calloc(1, sizeof *w);
    ml_err e = {0};
    store *st = NULL;
    ml_status s = w ? store_open(&st, g->path, STORE_NO_AUTOCHECKPOINT, &e)
                    : ml_err_set(&e, ML_ENOMEM, "ingest: out of memory");
    pthread_mutex_lock(&g->mu);
    g->opened = s == ML_OK ? 1 : -1;
    if (s != ML_OK)
        g->fail = e;
    pthread_cond_broadcast(&g->acked);
    pthread_mutex_unlock(&g->mu);
    if (s != ML_OK) {
        free(w);
        return NULL;
    }
    w->g = g;
    w->st = st;
    double commit_s = g->o.commit_ms / 1e3;
    int failed = 0;
    pthread_mutex_lock(&g->mu);
    for (;;) {
        while (g->qn == 0 && !g->stop) {
            if (!w->in_tx) {
                pthread_cond_wait(&g->more, &g->mu);
                continue;
            }
            double due = w->tx_start + commit_s;
            if (mono() >= due)
                break;
            struct timespec ts;
            abs_deadline(&ts, due);
            pthread_cond_timedwait(&g->more, &g->mu, &ts);
        }
        if (g->qn == 0) { /* the commit is due, or stopping */
            int stopping = g->stop;
            pthread_mutex_unlock(&g->mu);
            if (!failed && (s = commit(w)) != ML_OK) {
                writer_failed(w, s);
                failed = 1;
            }
            pthread_mutex_lock(&g->mu);
            if (stopping && g->qn == 0)
                break;
            continue;
        }
        msg m = g->q[g->qhead];
        g->qhead = (g->qhead + 1) % g->qcap;
        g->qn--;
        pthread_cond_signal(&g->space);
        pthread_mutex_unlock(&g->mu);

        if (failed) {
            if (m.kind == M_SAMPLES)
                take_samples(w, m.u.n, 1);
            else
                refuse(g, &m);
        } else {
            s = ML_OK;
            int handled = 0;
            if (!w->in_tx) {
                s = store_tx_begin(st, &w->e);
                w->in_tx = s == ML_OK;
                w->tx_start = mono();
                w->tx_oldest = m.arrival;
            }
            if (s == ML_OK) {
                handled = 1;
                s = handle(w, &m);
            }
            if (s == ML_OK && w->in_tx &&
                (w->tx_samples >= g->o.commit_samples || mono() - w->tx_start >= commit_s))
                s = commit(w);
            if (s != ML_OK) {
                if (m.kind == M_SAMPLES && !handled) /* free its ring space */
                    take_samples(w, m.u.n, 1);
                writer_failed(w, s);
                failed = 1;
            }
        }
        pthread_mutex_lock(&g->mu);
        if (m.ticket) {
            if (m.kind == M_SESSION || m.kind == M_CONTINUE)
                g->new_session = failed ? 0 : w->session;
            g->done_ticket = m.ticket;
            pthread_cond_broadcast(&g->acked);
        }
    }
    pthread_mutex_unlock(&g->mu);
    store_close(st);
    free(w);
    return NULL;
}

/* The checkpointer: copies the WAL back into the file every 100 ms from
 * its own connection, so the writer's commits never pay for it (with
 * autocheckpoint on, every ~4 MB a commit stalls to copy and fsync). */
static void *ckpt_main(void *arg)
{
    ingest *g = arg;
    store *st;
    ml_err e = {0};
    if (store_open(&st, g->path, 0, &e) != ML_OK)
        return NULL; /* the WAL then grows until the writer closes; no data lost */
    pthread_mutex_lock(&g->mu);
    while (!g->stop) {
        struct timespec ts;
        abs_deadline(&ts, mono() + 0.1);
        pthread_cond_timedwait(&g->acked, &g->mu, &ts);
        if (g->stop)
            break;
        pthread_mutex_unlock(&g->mu);
        store_checkpoint(st, &e);
        pthread_mutex_lock(&g->mu);
    }
    pthread_mutex_unlock(&g->mu);
    store_close(st);
    return NULL;
}

/* ---- the producer side ------------------------------------------------- */

static void ingest_free(ingest *g)
{
    for (size_t k = 0; k < g->qn; k++) /* left by a writer that never started */
        refuse(g, &g->q[(g->qhead + k) % g->qcap]);
    for (int c = 0; c < NCH_MAX; c++)
        free(g->ring[c]);
    free(g->q);
    free(g->path);
    if (g->live_fd >= 0)
        close(g->live_fd); /* drops the live mark with it */
    pthread_mutex_destroy(&g->mu);
    pthread_cond_destroy(&g->more);
    pthread_cond_destroy(&g->space);
    pthread_cond_destroy(&g->acked);
    free(g);
}

ml_status ingest_start(ingest **out, const char *path, const ingest_opts *opts, ml_err *e)
{
    *out = NULL;
    ingest *g = calloc(1, sizeof *g);
    if (!g)
        return ml_err_set(e, ML_ENOMEM, "ingest: out of memory");
    g->live_fd = -1;
    if (opts)
        g->o = *opts;
    if (!g->o.queue_samples)
        g->o.queue_samples = 1u << 17;
    if (!g->o.queue_msgs)
        g->o.queue_msgs = 4096;
    if (g->o.commit_ms <= 0)
        g->o.commit_ms = 100;
    if (g->o.commit_ms > 250)
        g->o.commit_ms = 250;
    if (!g->o.commit_samples)
        g->o.commit_samples = 1u << 17;
    if (g->o.block_ms <= 0)
        g->o.block_ms = 2000;
    pthread_mutex_init(&g->mu, NULL);
    pthread_condattr_t ca;
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    pthread_cond_init(&g->more, &ca);
    pthread_cond_init(&g->space, &ca);
    pthread_cond_init(&g->acked, &ca);
    pthread_condattr_destroy(&ca);
    g->path = strdup(path);
    g->qcap = g->o.queue_msgs;
    g->q = calloc(g->qcap, sizeof *g->q);
    g->rcap = g->o.queue_samples;
    int ok = g->path && g->q;
    /* pages are touched only for the channels a session records */
    for (int c = 0; c < NCH_MAX && ok; c++)
        ok = (g->ring[c] = malloc(g->rcap * sizeof(double))) != NULL;
    g->nch = 4;
    if (!ok) {
        ingest_free(g);
        return ml_err_set(e, ML_ENOMEM, "ingest: out of memory for a %zu-sample queue",
                          opts ? opts->queue_samples : 0);
    }
    if (pthread_create(&g->thread, NULL, writer_main, g) != 0) {
        ingest_free(g);
        return ml_err_set(e, ML_EIO, "ingest: cannot start the writer thread");
    }
    pthread_mutex_lock(&g->mu);
    while (!g->opened)
        pthread_cond_wait(&g->acked, &g->mu);
    pthread_mutex_unlock(&g->mu);
    if (g->opened < 0) {
        if (e)
            *e = g->fail;
        pthread_join(g->thread, NULL);
        ml_status s = g->fail.code;
        ingest_free(g);
        return s;
    }
    g->ckpt_running = pthread_create(&g->ckpt_thread, NULL, ckpt_main, g) == 0;
    *out = g;
    return ML_OK;
}

ml_status ingest_stop(ingest *g, ml_err *e)
{
    if (!g)
        return ML_OK;
    pthread_mutex_lock(&g->mu);
    g->stop = 1;
    pthread_cond_signal(&g->more);
    pthread_mutex_unlock(&g->mu);
    pthread_cond_broadcast(&g->acked);
    pthread_join(g->thread, NULL);
    if (g->ckpt_running)
        pthread_join(g->ckpt_thread, NULL);
    ml_status s = g->st.last_code;
    if (s != ML_OK && e)
        *e = g->fail;
    ingest_free(g);
    return s;
}

/* Under mu: the writer's failure, if any, copied to e. */
static ml_status failed_locked(ingest *g, ml_err *e)
{
    if (g->st.last_code == ML_OK)
        return ML_OK;
    if (e)
        *e = g->fail;
    return g->st.last_code;
}

/* Under mu: wait for a free message slot (or failure / timeout). */
static ml_status wait_slot(ingest *g, int need_samples, ml_err *e)
{
    struct timespec ts;
    abs_deadline(&ts, mono() + g->o.block_ms / 1e3);
    for (;;) {
        ml_status s = failed_locked(g, e);
        if (s != ML_OK)
            return s;
        int tail_samples = g->qn && g->q[(g->qhead + g->qn - 1) % g->qcap].kind == M_SAMPLES;
        if (need_samples ? g->rn < g->rcap && (g->qn < g->qcap || tail_samples) : g->qn < g->qcap)
            return ML_OK;
        if (pthread_cond_timedwait(&g->space, &g->mu, &ts) == ETIMEDOUT)
            return ml_err_set(e, ML_ETIMEOUT, "the store's writer is %d ms behind; recording cannot keep up",
                              g->o.block_ms);
    }
}

/* Queue m (a copy); if sync, wait until the writer has handled it. */
static ml_status post(ingest *g, msg *m, int sync, ml_err *e)
{
    pthread_mutex_lock(&g->mu);
    ml_status s = wait_slot(g, 0, e);
    if (s == ML_OK) {
        m->arrival = mono();
        m->ticket = sync ? ++g->next_ticket : 0;
        g->q[(g->qhead + g->qn) % g->qcap] = *m;
        g->qn++;
        pthread_cond_signal(&g->more);
        while (sync && g->done_ticket < m->ticket && g->st.last_code == ML_OK)
            pthread_cond_wait(&g->acked, &g->mu);
        s = failed_locked(g, e);
    }
    pthread_mutex_unlock(&g->mu);
    return s;
}

ml_status ingest_begin_session(ingest *g, const store_session_spec *spec, int64_t *session_id, ml_err *e)
{
    if (!spec || spec->nextra < 0 || spec->nextra > DS_MAX_EXTRA)
        return ml_err_set(e, ML_EINVAL, "ingest: bad session description");
    pthread_mutex_lock(&g->mu);
    int busy = g->qn > 0 || g->rn > 0;
    pthread_mutex_unlock(&g->mu);
    if (busy && ingest_flush(g, e) != ML_OK)
        return e ? e->code : ML_EDB;
    /* the writer is idle now: the spec and nch may change under it */
    g->spec = *spec;
    snprintf(g->spec_op, sizeof g->spec_op, "%s", spec->operator_ ? spec->operator_ : "");
    snprintf(g->spec_note, sizeof g->spec_note, "%s", spec->note ? spec->note : "");
    g->spec.operator_ = g->spec_op;
    g->spec.note = g->spec_note;
    for (int k = 0; k < spec->nextra; k++) {
        snprintf(g->spec_extra[k], DS_NAME_LEN, "%s", spec->extra_name[k] ? spec->extra_name[k] : "");
        g->spec.extra_name[k] = g->spec_extra[k];
    }
    if (spec->params) {
        g->spec_params = *spec->params;
        g->spec.params = &g->spec_params;
    }
    if (spec->effects) {
        g->spec_effects = *spec->effects;
        g->spec.effects = &g->spec_effects;
    }
    g->nch = 4 + spec->nextra;
    msg m = {.kind = M_SESSION};
    ml_status s = post(g, &m, 1, e);
    if (s == ML_OK) {
        pthread_mutex_lock(&g->mu);
        *session_id = g->st.session = g->new_session;
        pthread_mutex_unlock(&g->mu);
        g->p_session = 1;
        g->p_run = g->p_step = 0;
    }
    return s;
}

ml_status ingest_continue_session(ingest *g, int64_t session, int nextra, ml_err *e)
{
    if (session <= 0 || nextra < 0 || nextra > DS_MAX_EXTRA)
        return ml_err_set(e, ML_EINVAL, "ingest: bad session to continue");
    if (g->p_session)
        return ml_err_set(e, ML_EINVAL, "ingest: a session is being recorded; end it first");
    if (ingest_flush(g, e) != ML_OK)
        return e ? e->code : ML_EDB;
    /* the writer is idle: the mark and nch are the producer's now */
    if (live_hold(g, session) != 0)
        return ml_err_set(e, ML_EINVAL, "session %lld is being recorded by another mountlab process",
                          (long long)session);
    g->nch = 4 + nextra;
    msg m = {.kind = M_CONTINUE};
    m.u.continued = session;
    ml_status s = post(g, &m, 1, e);
    if (s != ML_OK) {
        live_release(g);
        return s;
    }
    pthread_mutex_lock(&g->mu);
    g->st.session = session;
    pthread_mutex_unlock(&g->mu);
    g->p_session = 1;
    g->p_run = g->p_step = 0;
    return ML_OK;
}

ml_status ingest_begin_run(ingest *g, int run_no, mount_test test, const char *plan, ml_err *e)
{
    if (!g->p_session)
        return ml_err_set(e, ML_EINVAL, "ingest: run %d begun outside a session", run_no);
    msg m = {.kind = M_RUN};
    m.u.run.run_no = run_no;
    m.u.run.test = test;
    snprintf(m.u.run.plan, sizeof m.u.run.plan, "%s", plan ? plan : "");
    ml_status s = post(g, &m, 0, e);
    g->p_run = s == ML_OK;
    g->p_step = 0;
    return s;
}

ml_status ingest_begin_step(ingest *g, int step_no, double freq_hz, double bias_a, double osc_a,
                            double disp_amp_mm, double force_amp_n, ml_err *e)
{
    if (!g->p_run)
        return ml_err_set(e, ML_EINVAL, "ingest: step %d begun outside a run", step_no);
    msg m = {.kind = M_STEP};
    m.u.step.step_no = step_no;
    m.u.step.freq_hz = freq_hz;
    m.u.step.bias_a = bias_a;
    m.u.step.osc_a = osc_a;
    m.u.step.disp_amp_mm = disp_amp_mm;
    m.u.step.force_amp_n = force_amp_n;
    ml_status s = post(g, &m, 0, e);
    g->p_step = s == ML_OK;
    return s;
}

ml_status ingest_samples(ingest *g, const double *t, const double *current_a, const double *disp_mm,
                         const double *force_n, const double *const *extra, size_t n, ml_err *e)
{
    if (!g->p_step)
        return ml_err_set(e, ML_EINVAL, "ingest: samples outside a step");
    if (g->nch > 4 && !extra)
        return ml_err_set(e, ML_EINVAL, "ingest: the session records %d extra channels", g->nch - 4);
    const double *src[NCH_MAX] = {t, current_a, disp_mm, force_n};
    for (int c = 4; c < g->nch; c++)
        src[c] = extra[c - 4];
    size_t off = 0;
    while (off < n) {
        pthread_mutex_lock(&g->mu);
        ml_status s = wait_slot(g, 1, e);
        if (s != ML_OK) {
            pthread_mutex_unlock(&g->mu);
            return s;
        }
        size_t k = g->rcap - g->rn, wpos = (g->rhead + g->rn) % g->rcap;
        pthread_mutex_unlock(&g->mu);
        if (k > n - off)
            k = n - off;
        for (size_t done = 0; done < k;) { /* free space may wrap around */
            size_t run = k - done;
            size_t p = (wpos + done) % g->rcap;
            if (run > g->rcap - p)
                run = g->rcap - p;
            for (int c = 0; c < g->nch; c++)
                memcpy(&g->ring[c][p], src[c] + off + done, run * sizeof(double));
            done += run;
        }
        pthread_mutex_lock(&g->mu);
        g->rn += k;
        g->st.received += k;
        msg *tail = g->qn ? &g->q[(g->qhead + g->qn - 1) % g->qcap] : NULL;
        if (tail && tail->kind == M_SAMPLES) {
            tail->u.n += k;
        } else {
            msg *m = &g->q[(g->qhead + g->qn) % g->qcap];
            memset(m, 0, offsetof(msg, u));
            m->kind = M_SAMPLES;
            m->arrival = mono();
            m->u.n = k;
            g->qn++;
        }
        pthread_cond_signal(&g->more);
        pthread_mutex_unlock(&g->mu);
        off += k;
    }
    return ML_OK;
}

ml_status ingest_end_step(ingest *g, const store_result *r, ml_err *e)
{
    if (!g->p_step)
        return ml_err_set(e, ML_EINVAL, "ingest: no step to end");
    msg m = {.kind = M_END_STEP};
    m.u.end.has = r != NULL;
    if (r)
        m.u.end.r = *r;
    g->p_step = 0;
    return post(g, &m, 0, e);
}

ml_status ingest_abort_step(ingest *g, ml_err *e)
{
    if (!g->p_step)
        return ml_err_set(e, ML_EINVAL, "ingest: no step to abort");
    msg m = {.kind = M_ABORT_STEP};
    g->p_step = 0;
    return post(g, &m, 0, e);
}

ml_status ingest_event(ingest *g, store_event_kind kind, double t_s, const char *text, ml_err *e)
{
    if ((int)kind < 0 || kind >= STORE_EV_COUNT)
        return ml_err_set(e, ML_EINVAL, "ingest: unknown event kind %d", (int)kind);
    msg m = {.kind = M_EVENT};
    m.u.ev.kind = kind;
    m.u.ev.t_s = t_s;
    snprintf(m.u.ev.text, sizeof m.u.ev.text, "%s", text ? text : "");
    return post(g, &m, 0, e);
}

ml_status ingest_set_rig(ingest *g, const char *name, const char *descriptor_json, ml_err *e)
{
    msg m = {.kind = M_RIG};
    m.u.rig.name = strdup(name ? name : "");
    m.u.rig.json = strdup(descriptor_json ? descriptor_json : "");
    if (!m.u.rig.name || !m.u.rig.json) {
        free(m.u.rig.name);
        free(m.u.rig.json);
        return ml_err_set(e, ML_ENOMEM, "ingest: out of memory for the rig's descriptor");
    }
    ml_status s = post(g, &m, 0, e);
    if (s != ML_OK) {
        free(m.u.rig.name);
        free(m.u.rig.json);
    }
    return s;
}

/* Queue a request; its payload is freed here when it cannot be queued. */
static ml_status post_request(ingest *g, msg *m, uint64_t *token, ml_err *e)
{
    m->u.req.token = ++g->next_token;
    ml_status s = post(g, m, 0, e);
    if (s != ML_OK) {
        free(m->u.req.text);
        return s;
    }
    if (token)
        *token = m->u.req.token;
    return ML_OK;
}

ml_status ingest_add_note(ingest *g, int64_t session, const char *text, uint64_t *token, ml_err *e)
{
    if (session <= 0 || !text || !*text)
        return ml_err_set(e, ML_EINVAL, "ingest: a note needs a session and a text");
    msg m = {.kind = M_NOTE};
    m.u.req.session = session;
    if (!(m.u.req.text = strdup(text)))
        return ml_err_set(e, ML_ENOMEM, "ingest: out of memory for a note");
    return post_request(g, &m, token, e);
}

ml_status ingest_set_operator(ingest *g, int64_t session, const char *name, uint64_t *token, ml_err *e)
{
    if (session <= 0 || !name || !*name)
        return ml_err_set(e, ML_EINVAL, "ingest: an operator needs a session and a name");
    msg m = {.kind = M_OPERATOR};
    m.u.req.session = session;
    if (!(m.u.req.text = strdup(name)))
        return ml_err_set(e, ML_ENOMEM, "ingest: out of memory for an operator");
    return post_request(g, &m, token, e);
}

ml_status ingest_add_report(ingest *g, int64_t session, const char *kind, const char *json, uint64_t *token,
                            ml_err *e)
{
    if (session <= 0 || !kind || !json)
        return ml_err_set(e, ML_EINVAL, "ingest: a report needs a session, a kind and its JSON");
    msg m = {.kind = M_REPORT};
    m.u.req.session = session;
    snprintf(m.u.req.kind, sizeof m.u.req.kind, "%s", kind);
    if (!(m.u.req.text = strdup(json)))
        return ml_err_set(e, ML_ENOMEM, "ingest: out of memory for a report");
    return post_request(g, &m, token, e);
}

ml_status ingest_adopt_model(ingest *g, int64_t parent, const mount_params *p, const effect_set *eff,
                             const char *source, int64_t session, uint64_t *token, ml_err *e)
{
    if (!p || !eff)
        return ml_err_set(e, ML_EINVAL, "ingest: a model needs its parameters and effects");
    msg m = {.kind = M_MODEL};
    m.u.req.parent = parent;
    m.u.req.session = session;
    m.u.req.p = *p;
    m.u.req.eff = *eff;
    snprintf(m.u.req.kind, sizeof m.u.req.kind, "%s", source ? source : "");
    return post_request(g, &m, token, e);
}

int ingest_next_reply(ingest *g, ingest_reply *out)
{
    pthread_mutex_lock(&g->mu);
    int have = g->rp_n > 0;
    if (have) {
        *out = g->reply[g->rp_head];
        g->rp_head = (g->rp_head + 1) % REPLY_KEEP;
        g->rp_n--;
    }
    pthread_mutex_unlock(&g->mu);
    return have;
}

ml_status ingest_end_session(ingest *g, ml_err *e)
{
    if (!g->p_session)
        return ml_err_set(e, ML_EINVAL, "ingest: no session to end");
    msg m = {.kind = M_END_SESSION};
    g->p_session = g->p_run = g->p_step = 0;
    ml_status s = post(g, &m, 1, e);
    pthread_mutex_lock(&g->mu);
    g->st.session = 0;
    pthread_mutex_unlock(&g->mu);
    return s;
}

ml_status ingest_flush(ingest *g, ml_err *e)
{
    msg m = {.kind = M_FLUSH};
    return post(g, &m, 1, e);
}

void ingest_get_stats(ingest *g, ingest_stats *out)
{
    pthread_mutex_lock(&g->mu);
    *out = g->st;
    out->queued_msgs = g->qn;
    out->queued_samples = g->rn;
    pthread_mutex_unlock(&g->mu);
}
