/*
 * link.c - the console's side of the protocol: transports behind one
 * interface, the handshake, heartbeats, stop-and-wait commands with
 * resends, loss accounting and the sample ring.
 *
 * Transports are chosen at open time (as Redis's ae picks a backend): "sim"
 * and pseudo-terminals go through drivers/pty.c, real ports through
 * drivers/serial.c; above transport_read/transport_write nothing knows
 * which.  Commands are stop-and-wait, one in flight: set-points are
 * checked by the rig against each other (osc below bias), so their order
 * must be the order the caller sent them in.
 */
#include "drivers/link.h"

#include <inttypes.h>
#include <math.h>
#include <poll.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "drivers/peer.h"
#include "drivers/pty.h"
#include "drivers/rig.h"
#include "drivers/serial.h"

enum { T_SIM, T_PTY, T_SERIAL };
#define TXBUF 8192
#define READ_MAX (64 * 1024) /* bytes per link_poll at most: the caller's loop stays live */

struct ml_link {
    char port[256];
    link_opts o;
    int kind;
    rig *rig;    /* T_SIM: the built-in rig */
    int fd;      /* T_SIM/T_PTY: the tty, -1 when closed */
    serial *ser; /* T_SERIAL */
    link_state state;
    proto_desc desc;
    int have_desc, was_up;
    ml_status fatal; /* a loss reopening cannot fix: a version refusal, a hung-up pty */
    ml_err loss;     /* why the link went LOST */
    proto_decoder dec;
    proto_seq rxseq;
    uint16_t tx_seq;
    uint8_t tx[TXBUF];
    size_t txn;
    double last_rx, last_hb, last_hello, last_reopen;
    /* sample index, extended to 64 bits.  The stream: the next index
     * expected, raw and extended, and when its last frame came (host s). */
    int have_index;
    uint32_t next_raw;
    uint64_t next_index;
    double index_t;
    /* the rig's clock as last reported (a frame, an ACK, a heartbeat while
     * not streaming): what an ACK's sample index is checked against */
    int have_ref;
    uint32_t ref_raw;
    uint64_t ref_ext;
    double ref_t;
    /* resynchronisation: frames that agree with each other, not the stream */
    int cand_n;
    uint32_t cand_next;
    uint64_t cand_lost;
    /* a restarted rig: stale frames in sequence, its uptime going back */
    int stale_run;
    uint16_t stale_next;
    int have_uptime;
    uint32_t uptime_ms;
    int cmd_have_ref; /* the rig's clock when the command in flight was first sent */
    uint32_t cmd_ref_raw;
    char fw_text[PEER_FW_TEXT];
    char proto_msg[ML_ERR_MSG]; /* the latest protocol error, "" = none */
    char break_msg[ML_ERR_MSG]; /* the latest break in the sample index, "" = none */
    /* ring */
    link_sample *ring;
    size_t cap, head, count;
    /* commands */
    proto_cmd q[LINK_CMDQ];
    size_t qh, qn;
    uint16_t next_tag;
    int inflight, tries;
    double sent_at;
    link_ack acks[LINK_ACKQ];
    size_t ah, an;
    proto_fault faults[LINK_FAULTQ];
    proto_anc_status anc; /* the latest ANC_STATUS */
    uint64_t nanc;        /* how many have come */
    size_t fh, fn;
    int have_fc;
    uint16_t rig_fc; /* the rig's fault count as last seen */
    link_stats st;
};

const char *link_state_str(link_state s)
{
    static const char *const n[] = {"connecting", "up", "lost"};
    return (unsigned)s <= LINK_LOST ? n[s] : "?";
}

link_opts link_opts_default(void)
{
    link_opts o;
    memset(&o, 0, sizeof o);
    o.params = params_nominal();
    o.effects = effects_none();
    o.seed = 1;
    o.rate_hz = RIG_RATE_DEFAULT;
    o.baud = 921600;
    o.open_timeout_s = 2.0;
    o.ring_samples = LINK_RING_DEFAULT;
    return o;
}

double link_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* --- transport ------------------------------------------------------------------ */

static ml_status transport_open(ml_link *l, ml_err *e)
{
    switch (l->kind) {
    case T_SIM:
        return pty_open(rig_port(l->rig), &l->fd, e);
    case T_PTY:
        return pty_open(l->port, &l->fd, e);
    default:
        return serial_open(&l->ser, l->port, l->o.baud, e);
    }
}

static void transport_close(ml_link *l)
{
    if (l->kind == T_SERIAL) {
        serial_close(l->ser);
        l->ser = NULL;
    } else {
        pty_close(l->fd);
        l->fd = -1;
    }
}

static int transport_is_open(const ml_link *l) { return l->kind == T_SERIAL ? l->ser != NULL : l->fd >= 0; }

static ssize_t transport_read(ml_link *l, void *b, size_t n, ml_err *e)
{
    return l->kind == T_SERIAL ? serial_read(l->ser, b, n, e) : pty_read(l->fd, b, n, e);
}

static ssize_t transport_write(ml_link *l, const void *b, size_t n, ml_err *e)
{
    return l->kind == T_SERIAL ? serial_write(l->ser, b, n, e) : pty_write(l->fd, b, n, e);
}

int link_fd(const ml_link *l)
{
    if (!transport_is_open(l))
        return -1;
    return l->kind == T_SERIAL ? serial_fd(l->ser) : l->fd;
}

/* --- small queues ------------------------------------------------------------------ */

static void push_ack(ml_link *l, const link_ack *a)
{
    if (l->an == LINK_ACKQ) { /* the caller is not reading acks: keep the newest */
        l->ah = (l->ah + 1) % LINK_ACKQ;
        l->an--;
    }
    l->acks[(l->ah + l->an++) % LINK_ACKQ] = *a;
}

static void push_fault(ml_link *l, const proto_fault *f)
{
    if (l->fn == LINK_FAULTQ) {
        l->fh = (l->fh + 1) % LINK_FAULTQ;
        l->fn--;
    }
    l->faults[(l->fh + l->fn++) % LINK_FAULTQ] = *f;
    l->st.has_fault = 1;
    l->st.last_fault = *f;
}

static void push_sample(ml_link *l, const link_sample *s)
{
    if (l->count == l->cap) {
        l->head = (l->head + 1) % l->cap;
        l->count--;
        l->st.ring_overflow++;
    }
    l->ring[(l->head + l->count++) % l->cap] = *s;
}

/* --- output ---------------------------------------------------------------------- */

static void flush_tx(ml_link *l)
{
    size_t done = 0;
    while (done < l->txn && transport_is_open(l)) {
        ssize_t n = transport_write(l, l->tx + done, l->txn - done, NULL);
        if (n <= 0)
            break; /* full now (or failing: the read side will notice the hangup) */
        done += (size_t)n;
    }
    memmove(l->tx, l->tx + done, l->txn - done);
    l->txn -= done;
    l->st.bytes_tx += done;
}

static void send_frame(ml_link *l, proto_frame *f)
{
    uint8_t w[PROTO_MAX_WIRE];
    size_t n;
    f->seq = l->tx_seq++;
    if (proto_encode(f, w, sizeof w, &n) != PROTO_OK || l->txn + n > TXBUF)
        return;
    memcpy(l->tx + l->txn, w, n);
    l->txn += n;
    flush_tx(l);
}

static void send_hello(ml_link *l, double now)
{
    proto_frame f = {.id = PROTO_HELLO, .u.hello_version = PROTO_VERSION};
    send_frame(l, &f);
    l->last_hello = now;
}

static void send_cmd(ml_link *l, const proto_cmd *c, double now)
{
    proto_frame f = {.id = c->id};
    f.u.cmd = *c;
    send_frame(l, &f);
    l->sent_at = now;
}

/* --- state ------------------------------------------------------------------------ */

static void fail_commands(ml_link *l, ml_status why)
{
    while (l->qn) {
        proto_cmd *c = &l->q[l->qh];
        link_ack a = {c->tag, c->id, why, PROTO_ST_OK, NAN, 0};
        push_ack(l, &a);
        l->st.cmd_failed++;
        l->qh = (l->qh + 1) % LINK_CMDQ;
        l->qn--;
    }
    l->inflight = 0;
}

static int go_lost(ml_link *l, double now, ml_status code, const char *why)
{
    ml_err_set(&l->loss, code, "link to %s lost: %s", l->port, why);
    transport_close(l);
    l->state = LINK_LOST;
    l->last_reopen = now;
    l->txn = 0;
    int had = l->qn > 0;
    fail_commands(l, ML_ELINK);
    return LINK_EV_STATE | (had ? LINK_EV_ACK : 0);
}

static void begin_handshake(ml_link *l, double now)
{
    l->state = LINK_CONNECTING;
    l->have_index = 0;
    l->have_ref = 0;
    l->cand_n = 0;
    l->stale_run = 0;
    l->have_uptime = 0;
    l->rxseq.started = 0;
    l->have_fc = 0;
    l->dec.n = 0;
    l->dec.overflow = 0;
    l->last_rx = now;
    l->last_hb = now;
    send_hello(l, now);
}

/* --- input ------------------------------------------------------------------------- */

static ml_status ack_status(proto_status s)
{
    switch (s) {
    case PROTO_ST_OK:
        return ML_OK;
    case PROTO_ST_INTERLOCK:
        return ML_EINTERLOCK;
    case PROTO_ST_RANGE:
        return ML_ERANGE;
    default:
        return ML_EINVAL;
    }
}

/* A frame that is well formed but contradicts the descriptor or the
 * stream: counted, and the sentence kept (link_protocol_error). */
static void proto_error(ml_link *l, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void proto_error(ml_link *l, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(l->proto_msg, sizeof l->proto_msg, fmt, ap);
    va_end(ap);
    l->st.proto_errors++;
}

/* A rig that contradicts its own descriptor cannot be believed about
 * anything: the link is lost for good (ML_EPROTO), with the sentence. */
static int proto_fatal(ml_link *l, double now, ml_err *e, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static int proto_fatal(ml_link *l, double now, ml_err *e, const char *fmt, ...)
{
    char why[ML_ERR_MSG - 64];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    snprintf(l->proto_msg, sizeof l->proto_msg, "%s", why);
    l->st.proto_errors++;
    int ev = go_lost(l, now, ML_EPROTO, why);
    l->fatal = ML_EPROTO;
    if (e)
        *e = l->loss;
    return ev;
}

/* A restarted rig forgot the session (its HELLO state, its set-points): the
 * link goes LOST and reconnects, so the caller sees a loss, not a rig that
 * silently stopped obeying. */
static int rig_restarted(ml_link *l, double now, ml_err *e, const char *why)
{
    int ev = go_lost(l, now, ML_ELINK, why);
    l->st.rig_restarts++;
    if (e)
        *e = l->loss;
    return ev;
}

/* Map a raw index the rig sent to the extended index, relative to a known
 * point (raw, ext, host time t): plausible when at most `back` samples
 * behind and no further ahead than the rig's clock can have run since t
 * (its rate over the host's elapsed time plus the link timeout, plus two
 * batches).  Returns 1 and *ext, or 0 with *delta. */
static int index_map(const ml_link *l, uint32_t raw, uint32_t base_raw, uint64_t base_ext, double base_t,
                     double now, double back, uint64_t *ext, int32_t *delta)
{
    *delta = (int32_t)(raw - base_raw);
    double ahead = l->desc.rate_hz * (now - base_t + PROTO_LINK_TIMEOUT_S) + 2.0 * l->desc.max_batch;
    if ((double)*delta < -back || (double)*delta > ahead || (int64_t)base_ext + *delta < 0)
        return 0;
    *ext = base_ext + (uint64_t)(int64_t)*delta;
    return 1;
}

static void set_ref(ml_link *l, uint32_t raw, uint64_t ext, double now)
{
    l->have_ref = 1;
    l->ref_raw = raw;
    l->ref_ext = ext;
    l->ref_t = now;
}

/* A SAMPLES frame not where the stream is: counted, and said in words. */
static void index_break(ml_link *l, const proto_samples *s, int plausible, int32_t delta)
{
    uint32_t ahead = s->first_index - l->next_raw; /* mod 2^32 */
    const char *what = !plausible  ? "not where the rig's clock can be, frame dropped"
                       : delta < 0 ? "samples repeated, frame dropped"
                                   : "samples lost";
    l->st.index_breaks++;
    snprintf(l->break_msg, sizeof l->break_msg,
             "sample index broke: first_index %" PRIu32 " where %" PRIu32 " was next (%+" PRId64 ", %" PRIu32
             " ahead mod 2^32): %s",
             s->first_index, l->next_raw, (int64_t)delta, ahead, what);
}

static int on_samples(ml_link *l, const proto_samples *s, double now, ml_err *e)
{
    if (s->nchannels != l->desc.nchannels)
        return proto_fatal(l, now, e,
                           "protocol error: a SAMPLES frame has %u channels, the descriptor advertised %u",
                           s->nchannels, l->desc.nchannels);
    if (s->count > l->desc.max_batch)
        return proto_fatal(l, now, e,
                           "protocol error: a SAMPLES frame has %u samples, the descriptor's max_batch is %u",
                           s->count, l->desc.max_batch);
    uint64_t at = 0;
    int32_t delta = 0;
    double half = 0.5 * l->desc.rate_hz; /* half a second of samples */
    int ok;
    if (l->have_index)
        ok = index_map(l, s->first_index, l->next_raw, l->next_index, l->index_t, now, half, &at, &delta);
    else if (l->have_ref)
        ok = index_map(l, s->first_index, l->ref_raw, l->ref_ext, l->ref_t, now, l->desc.max_batch, &at, &delta);
    else
        ok = 1, at = s->first_index;
    /* Any index but the next one (mod 2^32) loses or repeats samples,
       whatever the distance: said, whatever the frame's fate below (a jump
       of exactly 2^31 is as far behind as ahead, and used to pass as a
       resynchronisation the session never heard of) */
    if (l->have_index && s->first_index != l->next_raw && !(l->cand_n && s->first_index == l->cand_next))
        index_break(l, s, ok, delta);
    if (ok && l->have_index && delta < 0) {
        l->st.stale++; /* samples we already have: never accept them twice */
        uint64_t back = (uint64_t)(-(int64_t)delta);
        l->st.samples_repeated += back < s->count ? back : s->count; /* its newer ones: lost */
        return 0;
    }
    if (!ok) {
        /* Not where the stream is.  One such frame is dropped; frames that
         * keep agreeing with each other are the rig's stream now (it
         * restarted its index, or jumped): after LINK_RESYNC_FRAMES of them
         * the link follows it, time continuing, and counts the samples of
         * the frames it dropped meanwhile as lost. */
        if (l->cand_n && s->first_index == l->cand_next)
            l->cand_n++;
        else
            l->cand_n = 1, l->cand_lost = 0;
        l->cand_next = s->first_index + s->count;
        l->cand_lost += s->count;
        if (l->cand_n < LINK_RESYNC_FRAMES) {
            proto_error(l, "protocol error: SAMPLES first_index %u is %ld samples from the stream's %u",
                        s->first_index, (long)delta, l->have_index ? l->next_raw : l->ref_raw);
            return 0;
        }
        proto_error(l, "resynchronised: the rig's sample index moved from %u to %u (%d frames agreed)",
                    l->have_index ? l->next_raw : l->ref_raw, s->first_index, LINK_RESYNC_FRAMES);
        l->st.resyncs++;
        l->st.samples_lost += l->cand_lost - s->count;
        at = l->have_index ? l->next_index : l->have_ref ? l->ref_ext : s->first_index;
        delta = 0;
    }
    l->cand_n = 0;
    if (l->have_index)
        l->st.samples_lost += (uint64_t)delta;
    l->have_index = 1;
    l->next_raw = s->first_index + s->count;
    l->next_index = at + s->count;
    l->index_t = now;
    set_ref(l, l->next_raw, l->next_index, now);
    double rate = (double)l->desc.rate_hz;
    const int ca = proto_channel_accel(&l->desc), cf = proto_channel_fe(&l->desc);
    for (int k = 0; k < s->count; k++) {
        const int16_t *v = s->v[k];
        link_sample x = {(double)(at + (uint64_t)k) / rate,
                         v[0] * l->desc.scale[0],
                         v[1] * l->desc.scale[1],
                         v[2] * l->desc.scale[2],
                         ca >= 0 ? v[ca] * l->desc.scale[3] : NAN,
                         cf >= 0 ? v[cf] * l->desc.scale[2] : NAN};
        push_sample(l, &x);
    }
    l->st.samples += s->count;
    return LINK_EV_SAMPLES;
}

static void finish_cmd(ml_link *l, const link_ack *r)
{
    push_ack(l, r);
    l->qh = (l->qh + 1) % LINK_CMDQ;
    l->qn--;
    l->inflight = 0;
}

static int on_ack(ml_link *l, const proto_ack *a, double now, ml_err *e)
{
    if (!l->inflight || l->q[l->qh].tag != a->tag)
        return 0; /* an answer to a resend we no longer wait for */
    const proto_cmd *c = &l->q[l->qh];
    const proto_msg_desc *md = proto_msg_find(c->id);
    if (a->status == PROTO_ST_NO_HELLO) {
        char why[160];
        snprintf(why, sizeof why, "the rig restarted: it answered %s with \"%s\"", md ? md->name : "?",
                 proto_status_str(PROTO_ST_NO_HELLO));
        return rig_restarted(l, now, e, why);
    }
    double rtt = now - l->sent_at;
    if (l->st.acks == 0 || rtt < l->st.ack_rtt_min_s)
        l->st.ack_rtt_min_s = rtt;
    if (rtt > l->st.ack_rtt_max_s)
        l->st.ack_rtt_max_s = rtt;
    l->st.ack_rtt_sum_s += rtt;
    l->st.acks++;
    link_ack r = {a->tag, a->cmd, ack_status((proto_status)a->status), (proto_status)a->status, NAN, a->detail};
    if (a->cmd != c->id) {
        proto_error(l, "protocol error: the ACK for tag %u names command 0x%02x, it was %s", a->tag, a->cmd,
                    md ? md->name : "?");
        r.status = ML_EPROTO;
        finish_cmd(l, &r);
        return LINK_EV_ACK;
    }
    if (a->status >= PROTO_ST_COUNT) {
        proto_error(l, "protocol error: the ACK for %s has status %u, not one of 0..%d", md ? md->name : "?",
                    a->status, PROTO_ST_COUNT - 1);
        r.status = ML_EPROTO;
        finish_cmd(l, &r);
        return LINK_EV_ACK;
    }
    uint64_t ext = a->sample_index;
    int32_t delta = 0;
    /* behind the rig's clock as last reported by no more than it has run
       since the command was first sent (plus a batch); ahead by no more
       than it can have run since that report */
    double back = l->desc.max_batch;
    if (l->cmd_have_ref)
        back += (double)(uint32_t)(l->ref_raw - l->cmd_ref_raw);
    if (l->have_ref && !index_map(l, a->sample_index, l->ref_raw, l->ref_ext, l->ref_t, now, back, &ext, &delta)) {
        /* The raw index would become the step's t_effect: a settle time
         * skipped (far behind) or a wait for ever (far ahead). */
        proto_error(l,
                    "protocol error: the ACK for %s says sample %u, %ld samples from the rig's last known %u "
                    "(accepted -%.0f..+%.0f)",
                    md ? md->name : "?", a->sample_index, (long)delta, l->ref_raw, back,
                    l->desc.rate_hz * (now - l->ref_t + PROTO_LINK_TIMEOUT_S) + 2.0 * l->desc.max_batch);
        r.status = ML_EPROTO;
        finish_cmd(l, &r);
        return LINK_EV_ACK;
    }
    if (delta >= 0 || !l->have_ref)
        set_ref(l, a->sample_index, ext, now);
    r.t_effect = (double)ext / (double)l->desc.rate_hz;
    if (c->id == PROTO_STREAM && !c->u.on && a->status == PROTO_ST_OK)
        l->have_index = 0; /* a stop is no loss: the next stream's first index starts afresh */
    finish_cmd(l, &r);
    return LINK_EV_ACK;
}

static int on_descriptor(ml_link *l, const proto_desc *d, double now, ml_err *e)
{
    char diff[160];
    if (l->state == LINK_UP) {
        /* the answer to a second HELLO of the handshake is the same; any
         * other is a different rig under a running session */
        if (!peer_desc_diff(&l->desc, d, diff, sizeof diff))
            return 0;
        return proto_fatal(l, now, e, "the rig's descriptor changed mid-session (%s): a rebooted or different rig",
                           diff);
    }
    ml_err ve = {0};
    if (peer_desc_check(d, &ve) != ML_OK)
        return proto_fatal(l, now, e, "%s", ve.msg);
    if (l->was_up && peer_desc_diff(&l->desc, d, diff, sizeof diff))
        return proto_fatal(l, now, e,
                           "the rig's descriptor changed across a reconnect (%s): a rebooted or "
                           "different rig, not the one this session recorded",
                           diff);
    l->desc = *d;
    peer_text_sanitise(d->fw, PROTO_FW_LEN, l->fw_text, sizeof l->fw_text);
    l->have_desc = 1;
    l->state = LINK_UP;
    l->last_rx = now;
    if (l->was_up)
        l->st.reconnects++;
    l->was_up = 1;
    return LINK_EV_STATE;
}

static int on_heartbeat(ml_link *l, const proto_heartbeat *hb, double now, ml_err *e)
{
    if (l->have_uptime && (int32_t)(hb->uptime_ms - l->uptime_ms) < 0) {
        char why[128];
        snprintf(why, sizeof why, "the rig restarted: its uptime went back from %.1f s to %.1f s",
                 l->uptime_ms / 1000.0, hb->uptime_ms / 1000.0);
        return rig_restarted(l, now, e, why);
    }
    l->have_uptime = 1;
    l->uptime_ms = hb->uptime_ms;
    if (!l->have_index) { /* not streaming: the heartbeat is the rig's clock */
        int64_t ext = l->have_ref ? (int64_t)l->ref_ext + (int32_t)(hb->sample_index - l->ref_raw)
                                  : (int64_t)hb->sample_index;
        if (ext >= 0)
            set_ref(l, hb->sample_index, (uint64_t)ext, now);
    }
    if (l->have_fc && hb->fault_count != l->rig_fc) {
        /* a FAULT frame was lost: report what the heartbeat knows of it */
        proto_fault x = {hb->last_fault, 1, hb->fault_count, hb->sample_index, NAN, NAN};
        l->rig_fc = hb->fault_count;
        push_fault(l, &x);
        return LINK_EV_FAULT;
    }
    l->have_fc = 1;
    l->rig_fc = hb->fault_count;
    return 0;
}

static int on_frame(ml_link *l, const proto_frame *f, double now, ml_err *e)
{
    if (l->state == LINK_CONNECTING) {
        if (f->id != PROTO_DESCRIPTOR)
            return 0; /* leftovers of an earlier session */
        int ev = on_descriptor(l, &f->u.desc, now, e);
        if (l->state == LINK_UP) {
            uint32_t gap;
            proto_seq_check(&l->rxseq, f->seq, &gap);
        }
        return ev;
    }
    uint32_t gap;
    l->last_rx = now;
    if (!proto_seq_check(&l->rxseq, f->seq, &gap)) {
        l->st.stale++;
        /* Stale frames that follow each other are a rig whose count started
         * again: a reboot that did not drop the line. */
        if (l->stale_run && f->seq == l->stale_next)
            l->stale_run++;
        else
            l->stale_run = 1;
        l->stale_next = (uint16_t)(f->seq + 1);
        if (f->id == PROTO_HEARTBEAT && l->have_uptime &&
            (int32_t)(f->u.hb.uptime_ms - l->uptime_ms) < -LINK_RESTART_UPTIME_MS) {
            /* an old heartbeat replayed is a few ms old, never seconds */
            char why[128];
            snprintf(why, sizeof why,
                     "the rig restarted: its sequence numbers and its uptime went back (%.1f s to %.1f s)",
                     l->uptime_ms / 1000.0, f->u.hb.uptime_ms / 1000.0);
            return rig_restarted(l, now, e, why);
        }
        if (l->stale_run >= LINK_RESTART_FRAMES) {
            char why[128];
            snprintf(why, sizeof why, "the rig restarted: its sequence numbers began again at %u",
                     (unsigned)(uint16_t)(f->seq + 1 - LINK_RESTART_FRAMES));
            return rig_restarted(l, now, e, why);
        }
        return 0;
    }
    l->stale_run = 0;
    l->st.dropped += gap;
    switch (f->id) {
    case PROTO_SAMPLES:
        return on_samples(l, &f->u.samples, now, e);
    case PROTO_ACK:
        return on_ack(l, &f->u.ack, now, e);
    case PROTO_DESCRIPTOR:
        return on_descriptor(l, &f->u.desc, now, e);
    case PROTO_FAULT:
        if (f->u.fault.code >= PROTO_FAULT_COUNT || f->u.fault.code == PROTO_FAULT_NONE)
            proto_error(l, "protocol error: FAULT code %u is not one of 1..%d", f->u.fault.code,
                        PROTO_FAULT_COUNT - 1);
        l->st.faults++;
        l->have_fc = 1;
        l->rig_fc = f->u.fault.count;
        push_fault(l, &f->u.fault);
        return LINK_EV_FAULT;
    case PROTO_HEARTBEAT:
        return on_heartbeat(l, &f->u.hb, now, e);
    case PROTO_ANC_STATUS: /* the peer's numbers: a state outside the table is a protocol error */
        if (f->u.anc.state > 4 || f->u.anc.why > 2) {
            proto_error(l, "protocol error: ANC_STATUS state %u why %u out of range", f->u.anc.state,
                        f->u.anc.why);
            return 0;
        }
        l->anc = f->u.anc;
        l->nanc++;
        return LINK_EV_ANC;
    default:
        return 0;
    }
}

static int read_input(ml_link *l, double now, ml_err *e)
{
    uint8_t buf[4096];
    int ev = 0;
    size_t total = 0;
    while (transport_is_open(l) && total < READ_MAX) {
        ml_err re = {0};
        ssize_t n = transport_read(l, buf, sizeof buf, &re);
        if (n < 0) {
            /* A pty whose other end closed is gone for good: the kernel hands
             * its name to the next terminal opened, which is not our rig. */
            if (l->kind == T_PTY)
                l->fatal = re.code;
            ev |= go_lost(l, now, re.code, re.msg);
            if (e)
                *e = l->loss;
            break;
        }
        if (n == 0)
            break;
        total += (size_t)n;
        l->st.bytes_rx += (uint64_t)n;
        for (ssize_t i = 0; i < n && transport_is_open(l); i++) {
            proto_frame f;
            if (proto_decoder_push(&l->dec, buf[i], &f) == PROTO_OK) {
                l->st.frames++;
                ev |= on_frame(l, &f, now, e);
            }
        }
    }
    l->st.crc_errors = l->dec.crc_errors;
    l->st.bad_frames = l->dec.bad_frames;
    return ev;
}

/* --- the public loop ----------------------------------------------------------------- */

static int pump_commands(ml_link *l, double now)
{
    if (l->state != LINK_UP || !l->qn)
        return 0;
    if (!l->inflight) {
        l->inflight = 1;
        l->tries = 0;
        /* the rig runs the command after this: its ACK's index cannot be
           earlier than the rig's clock now (a resend's ACK repeats the first
           one's index, so the bound is from the first sending) */
        l->cmd_have_ref = l->have_ref;
        l->cmd_ref_raw = l->ref_raw;
        send_cmd(l, &l->q[l->qh], now);
        return 0;
    }
    if (now - l->sent_at < PROTO_ACK_TIMEOUT_S)
        return 0;
    if (l->tries < PROTO_RETRIES) {
        l->tries++;
        l->st.retries++;
        send_cmd(l, &l->q[l->qh], now);
        return 0;
    }
    proto_cmd *c = &l->q[l->qh];
    link_ack a = {c->tag, c->id, ML_ETIMEOUT, PROTO_ST_OK, NAN, 0};
    push_ack(l, &a);
    l->st.cmd_failed++;
    l->qh = (l->qh + 1) % LINK_CMDQ;
    l->qn--;
    l->inflight = 0;
    return LINK_EV_ACK;
}

int link_poll(ml_link *l, double now, ml_err *e)
{
    int ev = 0;
    if (l->state == LINK_LOST) {
        if (l->fatal || now - l->last_reopen < LINK_REOPEN_S)
            return 0;
        l->last_reopen = now;
        if (transport_open(l, NULL) != ML_OK)
            return 0;
        begin_handshake(l, now);
        return LINK_EV_STATE;
    }
    ev |= read_input(l, now, e);
    if (l->state == LINK_LOST)
        return ev;
    if (l->state == LINK_CONNECTING && now - l->last_hello >= PROTO_HELLO_PERIOD_S)
        send_hello(l, now);
    if (l->state == LINK_UP && !l->o.no_heartbeat && now - l->last_hb >= PROTO_HEARTBEAT_S) {
        proto_frame f = {.id = PROTO_HEARTBEAT};
        f.u.hb.uptime_ms = (uint32_t)(now * 1000);
        send_frame(l, &f);
        l->last_hb = now;
    }
    ev |= pump_commands(l, now);
    if (l->state == LINK_UP && now - l->last_rx > PROTO_LINK_TIMEOUT_S) {
        char why[96];
        snprintf(why, sizeof why, "no frame from the rig for %.2f s", now - l->last_rx);
        ev |= go_lost(l, now, ML_ELINK, why);
        if (e)
            *e = l->loss;
    }
    if (l->txn)
        flush_tx(l);
    return ev;
}

ml_status link_open(ml_link **out, const char *port, const link_opts *opts, ml_err *e)
{
    ml_link *l = calloc(1, sizeof *l);
    if (!l)
        return ml_err_set(e, ML_ENOMEM, "open %s: out of memory", port);
    l->o = opts ? *opts : link_opts_default();
    if (l->o.open_timeout_s <= 0)
        l->o.open_timeout_s = 2.0;
    if (l->o.ring_samples == 0)
        l->o.ring_samples = LINK_RING_DEFAULT;
    if (l->o.baud <= 0)
        l->o.baud = 921600;
    snprintf(l->port, sizeof l->port, "%s", port);
    l->fd = -1;
    l->cap = l->o.ring_samples;
    l->ring = malloc(l->cap * sizeof *l->ring);
    proto_decoder_init(&l->dec);
    if (!l->ring) {
        free(l);
        return ml_err_set(e, ML_ENOMEM, "open %s: out of memory for the sample ring", port);
    }
    ml_status st = ML_OK;
    if (strcmp(port, "sim") == 0) {
        l->kind = T_SIM;
        rig_opts ro = rig_opts_default();
        ro.params = l->o.params;
        ro.effects = l->o.effects;
        ro.seed = l->o.seed;
        if (l->o.rate_hz > 0)
            ro.rate_hz = l->o.rate_hz;
        st = rig_new(&l->rig, &ro, e);
        if (st == ML_OK)
            st = rig_start(l->rig, e);
    } else {
        l->kind = pty_is_pty(port) ? T_PTY : T_SERIAL;
    }
    if (st == ML_OK)
        st = transport_open(l, e);
    if (st != ML_OK) {
        link_close(l);
        return st;
    }
    double t0 = link_now();
    begin_handshake(l, t0);
    /* UP, and the rig's clock known (its first HEARTBEAT or SAMPLES): the
       first command's ACK is checked against it like every other */
    while (l->state != LINK_UP || !l->have_ref) {
        double now = link_now();
        if (l->state == LINK_LOST || now - t0 > l->o.open_timeout_s) {
            if (l->state == LINK_LOST)
                *e = l->loss;
            else if (l->state == LINK_UP)
                ml_err_set(e, ML_ETIMEOUT, "open %s: the rig answered HELLO but sent no HEARTBEAT within %.1f s",
                           port, l->o.open_timeout_s);
            else
                ml_err_set(e, ML_ETIMEOUT, "open %s: no answer to HELLO within %.1f s (is a rig there?)", port,
                           l->o.open_timeout_s);
            st = l->state == LINK_LOST ? l->loss.code : ML_ETIMEOUT;
            link_close(l);
            return st;
        }
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, 1, 20);
        link_poll(l, link_now(), NULL);
    }
    *out = l;
    return ML_OK;
}

void link_close(ml_link *l)
{
    if (!l)
        return;
    if (l->state == LINK_UP && transport_is_open(l)) {
        proto_cmd c = {.id = PROTO_SAFE, .tag = (uint16_t)(l->next_tag + 1)};
        send_cmd(l, &c, 0);
        for (int i = 0; i < 20 && l->txn; i++) {
            struct pollfd p = {link_fd(l), POLLOUT, 0};
            poll(&p, 1, 5);
            flush_tx(l);
        }
    }
    if (transport_is_open(l))
        transport_close(l);
    rig_free(l->rig);
    free(l->ring);
    free(l);
}

link_state link_state_of(const ml_link *l) { return l->state; }
const char *link_fw_text(const ml_link *l) { return l->have_desc ? l->fw_text : ""; }
const char *link_protocol_error(const ml_link *l) { return l->proto_msg; }
const char *link_index_break(const ml_link *l) { return l->break_msg; }
const proto_desc *link_desc(const ml_link *l) { return l->have_desc ? &l->desc : NULL; }

void link_get_stats(const ml_link *l, link_stats *out)
{
    *out = l->st;
    out->state = l->state;
    out->last_rx_s = l->last_rx;
}

size_t link_read_samples(ml_link *l, link_sample *buf, size_t max)
{
    size_t n = 0;
    while (n < max && l->count) {
        buf[n++] = l->ring[l->head];
        l->head = (l->head + 1) % l->cap;
        l->count--;
    }
    return n;
}

size_t link_samples_ready(const ml_link *l) { return l->count; }

ml_status link_send(ml_link *l, const proto_cmd *c, uint16_t *tag, ml_err *e)
{
    const proto_msg_desc *md = proto_msg_find(c->id);
    if (!md || !md->is_command)
        return ml_err_set(e, ML_EINVAL, "message 0x%02x is not a command", c->id);
    if (l->state != LINK_UP)
        return ml_err_set(e, ML_ELINK, "link to %s is %s: cannot send %s", l->port, link_state_str(l->state),
                          md->name);
    if (c->id == PROTO_SET_SOS && c->u.sos.nsec > PROTO_SOS_MAX)
        return ml_err_set(e, ML_EINVAL, "controller of %d sections: the protocol carries at most %d",
                          c->u.sos.nsec, PROTO_SOS_MAX);
    if (l->qn == LINK_CMDQ)
        return ml_err_set(e, ML_ERANGE, "link to %s: %d commands already queued", l->port, LINK_CMDQ);
    proto_cmd q = *c;
    q.tag = ++l->next_tag;
    l->q[(l->qh + l->qn++) % LINK_CMDQ] = q;
    if (tag)
        *tag = q.tag;
    pump_commands(l, link_now());
    return ML_OK;
}

int link_next_ack(ml_link *l, link_ack *out)
{
    if (!l->an)
        return 0;
    *out = l->acks[l->ah];
    l->ah = (l->ah + 1) % LINK_ACKQ;
    l->an--;
    return 1;
}

int link_anc_status(const ml_link *l, proto_anc_status *out, uint64_t *count)
{
    if (count)
        *count = l->nanc;
    if (!l->nanc)
        return 0;
    *out = l->anc;
    return 1;
}

int link_next_fault(ml_link *l, proto_fault *out)
{
    if (!l->fn)
        return 0;
    *out = l->faults[l->fh];
    l->fh = (l->fh + 1) % LINK_FAULTQ;
    l->fn--;
    return 1;
}

/* Remove and return the ack for tag, leaving the others queued in order. */
static int take_ack(ml_link *l, uint16_t tag, link_ack *out)
{
    for (size_t i = 0; i < l->an; i++) {
        size_t k = (l->ah + i) % LINK_ACKQ;
        if (l->acks[k].tag != tag)
            continue;
        *out = l->acks[k];
        for (size_t j = i; j + 1 < l->an; j++)
            l->acks[(l->ah + j) % LINK_ACKQ] = l->acks[(l->ah + j + 1) % LINK_ACKQ];
        l->an--;
        return 1;
    }
    return 0;
}

static const char *cmd_unit(uint8_t id)
{
    switch (id) {
    case PROTO_SET_BIAS:
    case PROTO_SET_OSC:
        return "A";
    case PROTO_SET_FREQ:
        return "Hz";
    case PROTO_SET_SHAKER:
        return "mm";
    default:
        return "";
    }
}

void link_cmd_describe(const proto_cmd *c, char *buf, size_t len)
{
    const proto_msg_desc *md = proto_msg_find(c->id);
    const char *name = md ? md->name : "?";
    switch (c->id) {
    case PROTO_SET_BIAS:
    case PROTO_SET_OSC:
    case PROTO_SET_FREQ:
    case PROTO_SET_SHAKER:
        snprintf(buf, len, "%s %g %s", name, c->u.value, cmd_unit(c->id));
        break;
    case PROTO_SET_TEST:
        snprintf(buf, len, "%s %s", name, mount_test_name((mount_test)c->u.test));
        break;
    case PROTO_STREAM:
        snprintf(buf, len, "%s %s", name, c->u.on ? "on" : "off");
        break;
    case PROTO_SET_SOS:
        snprintf(buf, len, "%s (%d sections)", name, c->u.sos.nsec);
        break;
    default:
        snprintf(buf, len, "%s", name);
    }
}

ml_status link_command(ml_link *l, const proto_cmd *c, double timeout_s, link_ack *ack, ml_err *e)
{
    uint16_t tag;
    ml_status st = link_send(l, c, &tag, e);
    if (st != ML_OK)
        return st;
    char what[96];
    link_cmd_describe(c, what, sizeof what);
    double t0 = link_now();
    link_ack a;
    for (;;) {
        ml_err pe = {0};
        int ev = link_poll(l, link_now(), &pe);
        if (take_ack(l, tag, &a))
            break;
        if ((ev & LINK_EV_STATE) && l->state == LINK_LOST)
            return e ? (*e = l->loss, l->loss.code) : l->loss.code;
        if (link_now() - t0 > timeout_s)
            return ml_err_set(e, ML_ETIMEOUT, "%s: no acknowledgement from the rig within %.1f s", what,
                              timeout_s);
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, link_fd(l) >= 0, 10);
    }
    if (ack)
        *ack = a;
    if (a.status == ML_OK)
        return ML_OK;
    if (a.status == ML_ETIMEOUT)
        return ml_err_set(e, ML_ETIMEOUT, "%s: no acknowledgement after %d resends", what, PROTO_RETRIES);
    if (a.status == ML_ELINK)
        return ml_err_set(e, ML_ELINK, "%s: the link was lost before the rig answered", what);
    if (a.status == ML_EPROTO)
        return ml_err_set(e, ML_EPROTO, "%s: %s", what, l->proto_msg);
    if (a.detail != 0)
        return ml_err_set(e, a.status, "the rig refused %s: %s (limit %g %s)", what,
                          proto_status_str(a.rig_status), a.detail, cmd_unit(c->id));
    return ml_err_set(e, a.status, "the rig refused %s: %s", what, proto_status_str(a.rig_status));
}

proto_cmd link_cmd_test(mount_test t) { return (proto_cmd){.id = PROTO_SET_TEST, .u.test = (uint8_t)t}; }
proto_cmd link_cmd_value(proto_msg id, double v) { return (proto_cmd){.id = (uint8_t)id, .u.value = v}; }
proto_cmd link_cmd_stream(int on) { return (proto_cmd){.id = PROTO_STREAM, .u.on = (uint8_t)(on != 0)}; }
proto_cmd link_cmd_plain(proto_msg id) { return (proto_cmd){.id = (uint8_t)id}; }

proto_cmd link_cmd_sos(const sim_ctrl_sos *s)
{
    proto_cmd c = {.id = PROTO_SET_SOS};
    int n = s->nsec < 0 ? 0 : s->nsec > PROTO_SOS_MAX ? PROTO_SOS_MAX + 1 : s->nsec;
    c.u.sos.nsec = (uint8_t)n; /* an oversized controller stays oversized: the encoder refuses it */
    c.u.sos.gain = s->gain;
    for (int k = 0; k < SIM_SOS_MAX && k < PROTO_SOS_MAX; k++)
        for (int j = 0; j < 3; j++) {
            c.u.sos.b[k][j] = s->b[k][j];
            c.u.sos.a[k][j] = s->a[k][j];
        }
    return c;
}
