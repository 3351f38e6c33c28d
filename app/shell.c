/*
 * shell.c - the imperative shell around the sweep engine.
 *
 * One turn of shell_poll: wait on the link (and the caller's descriptors)
 * at most until the link's next housekeeping is due, let the link do its
 * work, then push what arrived through the engine in arrival order -
 * samples, then acks, then faults, then a tick - and carry out whatever the
 * engine asked after each: send commands, open runs, analyse and record
 * finished steps, record events.  Nothing here decides what the rig does;
 * core/sweep does.
 *
 * Recording goes through the recorder (app/recorder: the window protocol)
 * to the store's writer thread (db/ingest: its own connection, committing
 * at least every 100 ms), so the loop never waits on SQLite.  What is
 * guaranteed:
 *   - a crash or SIGKILL loses at most the samples of the last commit
 *     interval (<= 250 ms; the link's and the queue's backlog aside); a
 *     step it interrupts is kept as far as it was committed, as a step
 *     never ended (no window times, no result);
 *   - the store keeps exactly the windows that were analysed (a retaken
 *     window is dropped before it is recorded again; a program that ends
 *     inside a window drops it);
 *   - the rig's acceleration is stored as the extra channel accel_ms2
 *     whenever its descriptor has PROTO_CAP_ACCEL, and its engine force F_e
 *     as the extra channel fe_n whenever it has PROTO_CAP_FORCE_E.
 * Every other write the application makes - the rig's descriptor, notes,
 * reports, adopted models - is a request to the same writer
 * (shell_add_note, shell_add_report, shell_adopt_diagnosis), answered by a
 * reply that the next turn takes (so are the step ids the store assigns).
 * The shell's own connection is read-only: it reads the adopted model at
 * start, and can write nothing.
 */
#include "app/shell.h"

#include "app/login.h"
#include "app/recorder.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/anc.h"
#include "core/diagnose.h"
#include "core/json.h"
#include "core/ueffs.h"
#include "core/phasor.h"
#include "core/predict.h"
#include "core/script.h"
#include "core/sine.h"
#include "core/tf.h"
#include "db/ingest.h"
#include "db/store.h"
#include "drivers/link.h"
#include "drivers/proto_json.h"

#define READ_BATCH 512
#define MAX_PEND 64
#define NHARM 3
#define MAX_ASKED 32

typedef struct pend {
    uint16_t tag;
    uint32_t seq;
    sweep_cmd cmd; /* what it asks: in force once acknowledged */
} pend;

struct shell {
    shell_opts o;
    char port[256], db_path[256];
    ml_link *ln;
    int link_down;
    double rate_hz;

    store *st; /* read-only: the adopted model at start, an append's target */
    ingest *g; /* every write, off the loop */
    int64_t session, model_id;
    int appended;          /* session is a stored one continued (shell_run_appended) */
    int session_ended;     /* ... and its program has ended it: the next program
                          records a fresh session */
    size_t first_unsynced; /* results before it all have their step ids */
    uint64_t adopt_token;  /* the adoption asked for, 0 = none: */
    mount_params adopt_p;  /*  the model it will put in force */
    effect_set adopt_eff;
    shell_write write;         /* the last view's request answered */
    uint64_t asked[MAX_ASKED]; /* tokens of the views' requests not answered yet */
    int nasked;
    mount_params params;
    effect_set eff;
    ueffs written; /* the adopted version's written effects (eff borrows them) */

    sweep *sw;
    sweep_interlock il;
    int busy;
    ml_status prog_status;
    char prog_msg[ML_ERR_MSG];
    mount_test run_test;
    sweep_setpoints inforce; /* acknowledged by the rig */
    uint64_t anc_seen;       /* ANC_STATUS frames taken */
    int anc_state;           /* the last state recorded as an event (-1 none) */
    shell_anc anc;           /* the cancellation as last reported */
    int inforce_known;
    int runs_total; /* runs of the program started last */
    int *op_nfreq;  /* steps per run of each of its ops */
    size_t nops;
    int limit_tripped;
    char limit_text[SWEEP_TEXT_LEN];

    sweep_sample *ring;
    size_t rcap, rhead, rn;

    recorder *rec; /* the window protocol and the window in memory */

    pend pend[MAX_PEND];
    int npend;

    shell_result *res;
    size_t nres, rescap;
    shell_event ev[SHELL_EVENT_KEEP];
    size_t nev;

    double t0;
    uint64_t lost_seen;   /* link samples lost or overwritten, as last seen */
    uint64_t breaks_seen; /* breaks in the link's sample index, as last seen */
    uint64_t prog_breaks; /* ... during the program in flight: it fails (issue 22) */
    char last_error[ML_ERR_MSG];
    unsigned flags; /* accumulated during a turn */
};

shell_opts shell_opts_default(void)
{
    shell_opts o;
    memset(&o, 0, sizeof o);
    o.port = "sim";
    o.ring_samples = 65536;
    return o;
}

/* ---- small helpers ---------------------------------------------------- */

static double host_s(const shell *sh) { return link_now() - sh->t0; }

static void remember_error(shell *sh, const ml_err *e)
{
    snprintf(sh->last_error, sizeof sh->last_error, "%s", e->msg[0] ? e->msg : ml_status_str(e->code));
}

/* 1 while the shell's session takes what the loop records. */
static int recording(const shell *sh) { return sh->g && sh->session && !sh->session_ended; }

static void log_event(shell *sh, sweep_level lv, int line, const char *text)
{
    shell_event *x = &sh->ev[sh->nev % SHELL_EVENT_KEEP];
    x->t_host = host_s(sh);
    x->level = lv;
    x->line = line;
    snprintf(x->text, sizeof x->text, "%s", text);
    sh->nev++;
    sh->flags |= SHELL_EVENT;
}

/* Record in the store (when a session is open) and in the event list. */
static void record_event(shell *sh, store_event_kind kind, sweep_level lv, int line, double t_rig,
                         const char *text)
{
    log_event(sh, lv, line, text);
    if (recording(sh)) {
        ml_err e = {0};
        if (ingest_event(sh->g, kind, t_rig, text, &e) != ML_OK)
            remember_error(sh, &e);
    }
}

/* ---- the session ----------------------------------------------------- */

/* The rig's descriptor as the store keeps it (*out malloc'd; NULL when the
 * link has none).  The firmware name is the rig's text: sanitised by the
 * link, escaped by the one JSON writer (a '"' in it used to make every run
 * refuse); one writer, so one rig is always the same text (rigs.descriptor
 * is UNIQUE on it). */
static ml_status rig_json(const shell *sh, char **out, ml_err *e)
{
    *out = NULL;
    const proto_desc *d = link_desc(sh->ln);
    if (!d)
        return ML_OK;
    json_w w;
    json_init(&w, JSON_SPACED);
    proto_json_desc(d, &w);
    const char *json = json_finish(&w, e);
    if (json && !(*out = strdup(json)))
        ml_err_set(e, ML_ENOMEM, "out of memory for the rig's descriptor");
    json_free(&w);
    return *out ? ML_OK : e->code;
}

/* The rig's descriptor row, to the writer (before the session that refers to it). */
static ml_status send_rig(shell *sh, ml_err *e)
{
    char *json;
    if (rig_json(sh, &json, e) != ML_OK)
        return e->code;
    ml_status st = json ? ingest_set_rig(sh->g, link_fw_text(sh->ln), json, e) : ML_OK;
    free(json);
    return st;
}

static ml_status ensure_session(shell *sh, ml_err *e)
{
    if (!sh->g || recording(sh))
        return ML_OK;
    if (sh->session_ended) { /* after an appended program: a session of its own again, from run 1 */
        sh->session = 0;
        sh->session_ended = sh->appended = 0;
        if (sweep_set_run_no(sh->sw, 0, e) != ML_OK)
            return e->code;
    }
    const proto_desc *d = link_desc(sh->ln);
    if (send_rig(sh, e) != ML_OK)
        return e->code;
    char who[LOGIN_NAME_LEN];
    const char *op = sh->o.operator_name ? sh->o.operator_name : login_name(who, sizeof who);
    store_session_spec spec = {
        .operator_ = op,
        .note = sh->o.session_note,
        .rig_id = 0, /* the writer's, from ingest_set_rig */
        .sample_rate_hz = sh->rate_hz,
        .params = &sh->params,
        .effects = &sh->eff,
        .model_id = sh->model_id,
    };
    /* the plunger test's output; recorded whenever the rig has the channel */
    int accel = d && (d->caps & PROTO_CAP_ACCEL), fe = d && (d->caps & PROTO_CAP_FORCE_E);
    if (accel)
        spec.extra_name[spec.nextra++] = "accel_ms2";
    /* the transmissibility test's input (extension) */
    if (fe)
        spec.extra_name[spec.nextra++] = "fe_n";
    recorder_set_accel(sh->rec, accel);
    recorder_set_fe(sh->rec, fe);
    return ingest_begin_session(sh->g, &spec, &sh->session, e);
}

/* ---- rig commands ----------------------------------------------------- */

static ml_status to_proto(shell *sh, const sweep_cmd *c, proto_cmd *out, ml_err *e)
{
    switch (c->kind) {
    case SWEEP_CMD_TEST:
        *out = link_cmd_test((mount_test)(int)c->value);
        return ML_OK;
    case SWEEP_CMD_BIAS:
        *out = link_cmd_value(PROTO_SET_BIAS, c->value);
        return ML_OK;
    case SWEEP_CMD_OSC:
        *out = link_cmd_value(PROTO_SET_OSC, c->value);
        return ML_OK;
    case SWEEP_CMD_AMP:
        *out = link_cmd_value(PROTO_SET_SHAKER, c->value);
        return ML_OK;
    case SWEEP_CMD_FORCE:
        *out = link_cmd_value(PROTO_SET_FORCE, c->value);
        return ML_OK;
    case SWEEP_CMD_ADAPT: { /* the secondary path from the model in force, where it adapts */
        proto_cmd pc = {.id = PROTO_SET_ANC};
        pc.u.anc.on = c->value > 0;
        pc.u.anc.tau_s = c->value > 0 ? c->value : 1;
        int measured = 0;
        double complex s = shell_secondary_path(sh, (mount_test)(int)c->aux[2], c->aux[0], &measured) *
                           cexp(I * c->aux[1] * M_PI / 180);
        sh->anc.path_measured = measured;
        pc.u.anc.s_re = creal(s);
        pc.u.anc.s_im = cimag(s);
        if (pc.u.anc.on && !(cabs(s) > 0 && isfinite(cabs(s))))
            return ml_err_set(e, ML_EINVAL, "adaptive cancellation: no secondary path at %g Hz", c->aux[0]);
        *out = pc;
        return ML_OK;
    }
    case SWEEP_CMD_FREQ:
        *out = link_cmd_value(PROTO_SET_FREQ, c->value);
        return ML_OK;
    case SWEEP_CMD_STREAM:
        *out = link_cmd_stream(c->value != 0);
        return ML_OK;
    case SWEEP_CMD_TARE:
        *out = link_cmd_plain(PROTO_ZERO);
        return ML_OK;
    case SWEEP_CMD_SAFE:
        *out = link_cmd_plain(PROTO_SAFE);
        return ML_OK;
    case SWEEP_CMD_CONTROLLER: {
        /* the rig runs what its firmware runs: Tustin biquads at its own rate */
        sim_ctrl_sos sos;
        memset(&sos, 0, sizeof sos);
        if (c->text[0]) {
            tf h;
            if (tf_parse(&h, c->text, e) != ML_OK ||
                tf_tustin(&h, sh->rate_hz > 0 ? sh->rate_hz : 10000, 0, &sos, e) != ML_OK)
                return ml_err_prefix(e, "controller '%s': ", c->text);
        }
        *out = link_cmd_sos(&sos);
        return ML_OK;
    }
    default:
        return ml_err_set(e, ML_EINVAL, "unknown rig command %d", (int)c->kind);
    }
}

static void send_cmd(shell *sh, const sweep_action *a)
{
    proto_cmd pc;
    uint16_t tag = 0;
    ml_err e = {0};
    double now = host_s(sh);
    if (to_proto(sh, &a->cmd, &pc, &e) != ML_OK || link_send(sh->ln, &pc, &tag, &e) != ML_OK ||
        sh->npend >= MAX_PEND) {
        if (e.code == ML_OK)
            ml_err_set(&e, ML_EIO, "too many commands in flight");
        remember_error(sh, &e);
        if (sweep_get_state(sh->sw) == SWEEP_FINISHING)
            sweep_on_ack(sh->sw, a->seq, 1, NAN, now); /* going to rest regardless: the rig's watchdog
                                                          drops the drive when the link is gone */
        else
            sweep_fail(sh->sw, e.code == ML_EINTERLOCK || e.code == ML_ERANGE ? ML_EPROTO : e.code, e.msg, now);
        return;
    }
    sh->pend[sh->npend++] = (pend){tag, a->seq, a->cmd};
}

/* ---- steps ------------------------------------------------------------ */

/* The recorder failed: the program cannot go on (what is committed stays). */
static void record_failed(shell *sh, const ml_err *e)
{
    ml_err ae = {0};
    remember_error(sh, e);
    recorder_abort(sh->rec, &ae); /* when the writer is only behind, not stopped */
    sweep_fail(sh->sw, ML_EDB, e->msg, host_s(sh));
}

/* The first sample of a window (SWEEP_IN_FIRST): a fresh step, or the same
 * step again - then what was recorded of it is dropped first.  The engine
 * numbers a step when it completes: this one will be step_no + 1 of the
 * open run, at the run's set-points and the step's frequency. */
static void begin_window(shell *sh)
{
    sweep_progress pr;
    sweep_get_progress(sh->sw, &pr);
    ml_err e = {0};
    if (recorder_first_sample(sh->rec, pr.run_no, pr.step_no + 1, pr.step_freq_hz, &e) != ML_OK)
        record_failed(sh, &e);
}

/* The model in force's prediction for the step just analysed: the closed
 * forms where they are exact (mount_response, phasor_predict), else the
 * predictor the diagnosis uses (core/predict: harmonic balance, or the
 * time-domain predictor for a written effect and stick-slip) on the
 * step's own window, so that an adopted written effect is in the
 * prediction beside each measured point.  Where that predictor refuses
 * (a plunger test with a nonlinear effect) or fails, the closed forms. */
static void predict_step(shell *sh, phasor_step *ps, const recorder_window *w)
{
    phasor_predict(ps, &sh->params, &sh->eff);
    if (!predict_needs_balance(&sh->eff) || w->n < 2 || ps->test == TEST_PLUNGER)
        return;
    const double t_mid = 0.5 * (w->t[0] + w->t[w->n - 1]);
    predict_point pt = {ps->test, ps->freq_hz, ps->bias_a, ps->in_amp, ps->ctrl.v, t_mid};
    pt.win_t0 = w->t[0];
    pt.win_dt = (w->t[w->n - 1] - w->t[0]) / (double)(w->n - 1);
    pt.win_n = (int)w->n;
    pt.in_phase = carg(ps->in.ph[0]);
    double complex h[PREDICT_NHARM];
    ml_err e = {0};
    if (predict_point_response(&sh->params, &sh->eff, &pt, NULL, h, &e) == ML_OK && isfinite(creal(h[0])) &&
        isfinite(cimag(h[0])))
        ps->pred[0] = h[0];
}

/* The law in force as the rig runs it (the controller's H(s), Tustin at the
 * rig's rate, held), I_s/F_e at freq_hz; NAN when there is none. */
static double complex law_as_run(const shell *sh, const char *text, double freq_hz)
{
    if (!text[0])
        return CMPLX(NAN, NAN);
    tf h;
    sim_ctrl_sos sos;
    double fs = sh->rate_hz > 0 ? sh->rate_hz : 10000;
    if (tf_parse(&h, text, NULL) != ML_OK || tf_tustin(&h, fs, 0, &sos, NULL) != ML_OK)
        return CMPLX(NAN, NAN);
    return tf_sos_response(&sos, fs, freq_hz);
}

/* Extension (issue 24): the reduction zeta_Tr (eq. 4.32) of a transmissibility
 * step, measured and predicted, into r and the stored result. */
static void reduction(shell *sh, const phasor_step *ps, const sweep_setpoints *sp, shell_result *r,
                      store_result *sr)
{
    double complex s = I * ps->omega, hd = law_as_run(sh, sp->controller, sp->freq_hz);
    mount_drive d0 = {.bias_a = sp->bias_a, .amp = ps->in_amp, .h = 0};
    mount_drive dl = d0;
    dl.h = isfinite(creal(hd)) ? hd : ps->ctrl.v;
    double complex t0 = mount_response(&sh->params, &sh->eff, TEST_TRANSMISSIBILITY, s, &d0);
    r->law = ps->ctrl.v;
    r->zeta = ps->h[0].v / t0;
    r->zeta_se = ps->h[0].se / cabs(t0);
    r->zeta_model = mount_response(&sh->params, &sh->eff, TEST_TRANSMISSIBILITY, s, &dl) / t0;
    sr->has_law = 1;
    sr->law = r->law;
    sr->zeta = r->zeta;
    sr->zeta_model = r->zeta_model;
}

static void analyse_step(shell *sh, const sweep_action *a)
{
    shell_result r;
    memset(&r, 0, sizeof r);
    r.run_no = a->run_no;
    r.step_no = a->step_no;
    r.test = a->sp.test;
    r.sp = a->sp;
    recorder_window w = recorder_get_window(sh->rec);
    r.nsamples = w.n;
    ml_err e = {0};
    store_result sr;
    memset(&sr, 0, sizeof sr);
    int have_fit = 0;
    if (a->sp.freq_hz > 0 && w.n > 4 * NHARM + 4) {
        const double *in = (r.test == TEST_STIFFNESS || r.test == TEST_TUNING) ? w.disp_mm
                           : r.test == TEST_TRANSMISSIBILITY                   ? w.fe_n
                                                                               : w.current_a;
        const double *out = r.test == TEST_PLUNGER ? w.accel_ms2 : w.force_n;
        int law = r.test == TEST_TUNING || r.test == TEST_TRANSMISSIBILITY; /* the current law is measured too */
        phasor_step ps;
        if (phasor_analyse_arrays(r.test, a->sp.freq_hz, a->sp.bias_a, w.t, in, out, law ? w.current_a : NULL, w.n,
                                  NHARM, &ps, &e) == ML_OK) {
            predict_step(sh, &ps, &w);
            r.meas = ps.h[0].v;
            r.se = ps.h[0].se;
            r.model = ps.pred[0];
            r.resid = phasor_nresid(&ps, 0);
            r.thd = ps.thd;
            r.ok = 1;
            if (r.test == TEST_TRANSMISSIBILITY)
                reduction(sh, &ps, &a->sp, &r, &sr);
            have_fit = sine_fit_channel(w.t, w.current_a, w.n, a->sp.freq_hz, NHARM, &sr.current, NULL) == ML_OK &&
                       sine_fit_channel(w.t, w.disp_mm, w.n, a->sp.freq_hz, NHARM, &sr.disp, NULL) == ML_OK &&
                       sine_fit_channel(w.t, w.force_n, w.n, a->sp.freq_hz, NHARM, &sr.force, NULL) == ML_OK;
            sr.tf = r.meas;
            sr.tf_se = r.se;
            sr.derived = cabs(r.meas);
            sr.thd = r.thd;
            if (have_fit && !(isfinite(creal(sr.tf)) && isfinite(cimag(sr.tf)) && isfinite(sr.tf_se) &&
                              isfinite(sr.derived))) {
                /* SQLite stores NaN as NULL: a NOT NULL failure would stop the
                   writer and leave the session open; a non-finite fit is no
                   result */
                have_fit = 0;
                char msg[SWEEP_TEXT_LEN];
                snprintf(msg, sizeof msg, "step %d.%d at %g Hz: the fit is not finite, no result stored",
                         a->run_no, a->step_no, a->sp.freq_hz);
                record_event(sh, STORE_EV_INFO, SWEEP_WARN, a->line, a->t0, msg);
            }
        } else {
            char msg[ML_ERR_MSG + 64];
            snprintf(msg, sizeof msg, "step %d.%d at %g Hz not analysed: %s", a->run_no, a->step_no, a->sp.freq_hz,
                     e.msg);
            record_event(sh, STORE_EV_INFO, SWEEP_WARN, a->line, a->t0, msg);
        }
    }
    if (recorder_step_done(sh->rec, a->run_no, a->step_no, &a->sp, have_fit ? &sr : NULL, &e) != ML_OK)
        record_failed(sh, &e);
    if (sh->nres == sh->rescap) {
        size_t cap = sh->rescap ? 2 * sh->rescap : 64;
        shell_result *p = realloc(sh->res, cap * sizeof *p);
        if (!p) {
            sweep_fail(sh->sw, ML_ENOMEM, "out of memory for step results", host_s(sh));
            return;
        }
        sh->res = p;
        sh->rescap = cap;
    }
    sh->res[sh->nres++] = r;
    sh->flags |= SHELL_STEP;
}

static void begin_run(shell *sh, const sweep_action *a)
{
    sh->run_test = a->sp.test;
    ml_err e = {0};
    char plan[160];
    if (a->sp.test == TEST_TRANSMISSIBILITY)
        snprintf(plan, sizeof plan, "%s bias %g A force %g N (script line %d)", mount_test_name(a->sp.test),
                 a->sp.bias_a, a->sp.force_n, a->line);
    else
        snprintf(plan, sizeof plan, "%s bias %g A osc %g A amp %g mm (script line %d)",
                 mount_test_name(a->sp.test), a->sp.bias_a, a->sp.osc_a, a->sp.amp_mm, a->line);
    if ((sh->g && ensure_session(sh, &e) != ML_OK) ||
        recorder_begin_run(sh->rec, a->run_no, &a->sp, plan, &e) != ML_OK) {
        remember_error(sh, &e);
        recorder_abort(sh->rec, &e);
        sweep_fail(sh->sw, ML_EDB, e.msg, host_s(sh));
    }
}

static void finished(shell *sh)
{
    ml_err e = {0};
    if (recorder_abort(sh->rec, &e) != ML_OK) /* the program ended inside a window */
        remember_error(sh, &e);
    sh->prog_status = sweep_status(sh->sw, &e);
    snprintf(sh->prog_msg, sizeof sh->prog_msg, "%s", e.msg);
    if (sh->prog_status == ML_OK && sh->prog_breaks) {
        sh->prog_status = ML_ELINK;
        snprintf(sh->prog_msg, sizeof sh->prog_msg,
                 "the rig's sample index broke %llu time%s during the program: samples were lost or repeated "
                 "(the session's events say where); the latest: %s",
                 (unsigned long long)sh->prog_breaks, sh->prog_breaks == 1 ? "" : "s", link_index_break(sh->ln));
    }
    sh->busy = 0;
    sh->flags |= SHELL_FINISHED | SHELL_STATE;
    if (sh->prog_status != ML_OK)
        sh->flags |= SHELL_ABORTED;
    if (sh->appended && recording(sh)) {
        /* the session's end moves to the end of the appended runs (a bounded
           wait for the commit, once per appended program) */
        ml_err ee = {0};
        if (ingest_end_session(sh->g, &ee) != ML_OK)
            remember_error(sh, &ee);
        sh->session_ended = 1;
    }
}

/* A note on the live session: in the event list at once, to the writer. */
static void live_note(shell *sh, int line, const char *text)
{
    log_event(sh, SWEEP_INFO, line, text);
    ml_err e = {0};
    if (recording(sh) && ingest_add_note(sh->g, sh->session, text, NULL, &e) != ML_OK)
        remember_error(sh, &e);
}

static void handle(shell *sh, const sweep_action *a)
{
    switch (a->kind) {
    case SWEEP_ACT_SEND:
        send_cmd(sh, a);
        break;
    case SWEEP_ACT_RUN_BEGIN:
        begin_run(sh, a);
        sh->flags |= SHELL_STATE;
        break;
    case SWEEP_ACT_STEP:
        analyse_step(sh, a);
        sh->flags |= SHELL_STATE;
        break;
    case SWEEP_ACT_RUN_END:
        break;
    case SWEEP_ACT_EVENT:
        if (a->event == SWEEP_EV_LIMIT) { /* the screen's alarm banner reads it */
            sh->limit_tripped = 1;
            snprintf(sh->limit_text, sizeof sh->limit_text, "%s", a->text);
        }
        record_event(sh, a->event == SWEEP_EV_LIMIT ? STORE_EV_LIMIT : STORE_EV_INFO, a->level, a->line, NAN,
                     a->text);
        break;
    case SWEEP_ACT_NOTE:
        live_note(sh, a->line, a->text);
        break;
    case SWEEP_ACT_FINISHED:
        finished(sh);
        break;
    default:
        break;
    }
}

static void drain(shell *sh)
{
    sweep_action a;
    while (sweep_next_action(sh->sw, &a))
        handle(sh, &a);
}

/* ---- new / free --------------------------------------------------------- */

/* The rig may be stricter than the table: take the tighter of each limit. */
static void tighten(sweep_interlock *il, const proto_desc *d)
{
    if (!d)
        return;
    if (d->coil_limit_a > 0 && d->coil_limit_a < il->coil_rating_a)
        il->coil_rating_a = d->coil_limit_a;
    if (d->gap_current_a > 0 && d->gap_current_a < il->gap_close_a)
        il->gap_close_a = d->gap_current_a;
    if (d->travel_mm > 0 && d->travel_mm < il->shaker_max_mm)
        il->shaker_max_mm = d->travel_mm;
    if (d->freq_max_hz > 0 && d->freq_max_hz < il->freq_max_hz)
        il->freq_max_hz = d->freq_max_hz;
}

shell *shell_new(const shell_opts *o, ml_err *e)
{
    shell *sh = calloc(1, sizeof *sh);
    if (sh)
        sh->anc_state = -1; /* no cancellation reported yet */
    if (!sh) {
        ml_err_set(e, ML_ENOMEM, "out of memory for the shell");
        return NULL;
    }
    sh->o = *o;
    sh->t0 = link_now();
    snprintf(sh->port, sizeof sh->port, "%s", o->port ? o->port : "sim");
    if (o->db_path)
        snprintf(sh->db_path, sizeof sh->db_path, "%s", o->db_path);
    sh->rcap = o->ring_samples ? o->ring_samples : 65536;
    sh->ring = calloc(sh->rcap, sizeof *sh->ring);
    sh->params = params_nominal();
    sh->eff = effects_none();
    if (!sh->ring) {
        ml_err_set(e, ML_ENOMEM, "out of memory for the sample buffers");
        goto fail;
    }
    if (o->db_path) {
        /* the writer first: it creates or upgrades the file */
        if (ingest_start(&sh->g, o->db_path, NULL, e) != ML_OK)
            goto fail;
        if (store_open(&sh->st, o->db_path, STORE_READONLY, e) != ML_OK)
            goto fail;
        if (store_get_adopted_model(sh->st, &sh->params, &sh->eff, &sh->model_id, &sh->written, e) != ML_OK)
            goto fail;
    }
    if (!(sh->rec = recorder_new(sh->g, e)))
        goto fail;
    link_opts lo = link_opts_default();
    if (link_open(&sh->ln, sh->port, &lo, e) != ML_OK) {
        ml_err_prefix(e, "rig %s: ", sh->port);
        goto fail;
    }
    const proto_desc *d = link_desc(sh->ln);
    sh->rate_hz = d ? d->rate_hz : 0;
    sh->il = sweep_interlock_default();
    tighten(&sh->il, d);
    sweep_config cfg = sweep_config_default();
    cfg.interlock = sh->il;
    cfg.start = sweep_settings_default(&sh->il);
    sh->sw = sweep_new(&cfg, e);
    if (!sh->sw)
        goto fail;
    if (!o->defer_session && ensure_session(sh, e) != ML_OK)
        goto fail;
    return sh;
fail:
    shell_free(sh);
    return NULL;
}

void shell_free(shell *sh)
{
    if (!sh)
        return;
    if (sh->ln && sh->sw && sh->busy) {
        /* return the rig to rest before leaving: a bounded wait for the acks */
        sweep_fail(sh->sw, ML_ECANCEL, "the shell closed with a program running", host_s(sh));
        drain(sh);
        for (int i = 0; i < 100 && sh->busy; i++)
            shell_poll(sh, 20, NULL, 0, NULL);
    }
    link_close(sh->ln);
    if (sh->g) {
        ml_err e = {0};
        recorder_abort(sh->rec, &e); /* the rig would not go to rest in time */
        if (recording(sh))
            ingest_end_session(sh->g, &e);
        ingest_stop(sh->g, &e);
    }
    store_close(sh->st);
    sweep_free(sh->sw);
    free(sh->ring);
    recorder_free(sh->rec);
    free(sh->res);
    free(sh->op_nfreq);
    ueffs_free(&sh->written);
    free(sh);
}

/* ---- the turn ------------------------------------------------------------ */

static void take_samples(shell *sh)
{
    link_sample buf[READ_BATCH];
    size_t n;
    while ((n = link_read_samples(sh->ln, buf, READ_BATCH)) > 0) {
        for (size_t k = 0; k < n; k++) {
            sweep_sample s = {buf[k].t, buf[k].current_a, buf[k].disp_mm, buf[k].force_n, buf[k].fe_n};
            sh->ring[sh->rhead] = s;
            sh->rhead = (sh->rhead + 1) % sh->rcap;
            if (sh->rn < sh->rcap)
                sh->rn++;
            int in = sweep_on_sample(sh->sw, &s);
            if (in == SWEEP_IN_FIRST)
                begin_window(sh);
            ml_err me = {0};
            if (in && recorder_add_sample(sh->rec, &s, buf[k].accel_ms2, &me) != ML_OK)
                sweep_fail(sh->sw, ML_ENOMEM, me.msg, host_s(sh));
            drain(sh);
        }
        /* this batch's part of the window to the recorder, now: a kill loses
           at most what its writer has not committed yet */
        ml_err e = {0};
        if (recorder_flush(sh->rec, &e) != ML_OK)
            record_failed(sh, &e);
        sh->flags |= SHELL_SAMPLES;
    }
}

/* The rig acknowledged c: it is in force. */
static void acknowledged(shell *sh, const sweep_cmd *c)
{
    sweep_setpoints *p = &sh->inforce;
    switch (c->kind) {
    case SWEEP_CMD_TEST:
        p->test = (mount_test)(int)c->value;
        break;
    case SWEEP_CMD_BIAS:
        p->bias_a = c->value;
        break;
    case SWEEP_CMD_OSC:
        p->osc_a = c->value;
        break;
    case SWEEP_CMD_AMP:
        p->amp_mm = c->value;
        break;
    case SWEEP_CMD_FORCE:
        p->force_n = c->value;
        break;
    case SWEEP_CMD_FREQ:
        p->freq_hz = c->value;
        break;
    case SWEEP_CMD_CONTROLLER:
        snprintf(p->controller, sizeof p->controller, "%s", c->text);
        break;
    case SWEEP_CMD_SAFE:
        p->bias_a = p->osc_a = p->amp_mm = p->force_n = p->freq_hz = 0;
        break;
    default:
        return;
    }
    sh->inforce_known = 1;
    sh->flags |= SHELL_STATE;
}

/* A command that did not succeed, said as what happened: refused by the
 * rig, never acknowledged, answered in breach of the protocol, or cut off by
 * the link's loss (its own event says so: no second one).  The program
 * stops with that sentence as its status. */
static void command_failed(shell *sh, const link_ack *a)
{
    const proto_msg_desc *md = proto_msg_find(a->cmd);
    const char *what = md ? md->name : "a command";
    char msg[SWEEP_TEXT_LEN];
    ml_status st = a->status;
    store_event_kind kind = STORE_EV_LINK;
    switch (a->status) {
    case ML_ELINK:
        snprintf(msg, sizeof msg, "link lost before the rig acknowledged %s", what);
        sweep_fail(sh->sw, ML_ELINK, msg, host_s(sh));
        return;
    case ML_ETIMEOUT:
        snprintf(msg, sizeof msg, "ACK timeout: the rig never acknowledged %s (%d sendings, %g s apart)", what,
                 PROTO_RETRIES + 1, PROTO_ACK_TIMEOUT_S);
        break;
    case ML_EPROTO:
        snprintf(msg, sizeof msg, "%s", link_protocol_error(sh->ln));
        break;
    default: /* refused: ML_EINTERLOCK, ML_ERANGE, ML_EINVAL */
        kind = STORE_EV_FAULT;
        st = ML_EPROTO; /* the script passed the console's interlocks: the rig disagrees */
        if (a->detail != 0)
            snprintf(msg, sizeof msg, "the rig refused %s: %s (limit %g)", what, proto_status_str(a->rig_status),
                     a->detail);
        else
            snprintf(msg, sizeof msg, "the rig refused %s: %s", what, proto_status_str(a->rig_status));
    }
    record_event(sh, kind, SWEEP_ALARM, 0, NAN, msg);
    sweep_fail(sh->sw, st, msg, host_s(sh));
}

static void take_acks(shell *sh)
{
    link_ack a;
    while (link_next_ack(sh->ln, &a)) {
        uint32_t seq = 0;
        sweep_cmd cmd = {0};
        for (int i = 0; i < sh->npend; i++)
            if (sh->pend[i].tag == a.tag) {
                seq = sh->pend[i].seq;
                cmd = sh->pend[i].cmd;
                sh->pend[i] = sh->pend[--sh->npend];
                break;
            }
        if (!seq)
            continue;
        if (a.status == ML_OK)
            acknowledged(sh, &cmd);
        else
            command_failed(sh, &a);
        sweep_on_ack(sh->sw, seq, a.status == ML_OK, a.t_effect, host_s(sh));
        drain(sh);
    }
}

static void take_faults(shell *sh)
{
    proto_fault f;
    while (link_next_fault(sh->ln, &f)) {
        char msg[SWEEP_TEXT_LEN];
        if (f.code == PROTO_FAULT_MODEL && f.active) /* value: the file's line, limit: simulated time */
            snprintf(msg, sizeof msg,
                     "rig fault raised: the rig's simulation failed: the written effect it hides gave a term "
                     "that is not finite at line %g of its effect file (simulated t = %.4g s); drive off, "
                     "streaming stopped",
                     f.value, f.limit);
        else
            snprintf(msg, sizeof msg, "rig fault %s: %s (value %g, limit %g)", f.active ? "raised" : "cleared",
                     proto_fault_str(f.code), f.value, f.limit);
        record_event(sh, STORE_EV_FAULT, f.active ? SWEEP_ALARM : SWEEP_INFO, 0,
                     sh->rate_hz > 0 ? f.sample_index / sh->rate_hz : NAN, msg);
        /* the rig has turned its drive off (watchdog, travel): the program cannot go on */
        if (f.active && (f.code == PROTO_FAULT_WATCHDOG || f.code == PROTO_FAULT_TRAVEL))
            sweep_fail(sh->sw, ML_ELIMIT, msg, host_s(sh));
        else if (f.active && f.code == PROTO_FAULT_MODEL) /* no more samples will come */
            sweep_fail(sh->sw, ML_ENUMERIC, msg, host_s(sh));
        else if (f.active && f.code == PROTO_FAULT_OVERRUN)
            sweep_retake_step(sh->sw, "the rig fell behind and skipped samples", host_s(sh));
        drain(sh);
    }
}

double complex shell_secondary_path(const shell *sh, mount_test t, double freq_hz, int *measured)
{
    double complex s = I * 2 * M_PI * freq_hz;
    mount_drive d = {.bias_a = sh->inforce.bias_a > 0 ? sh->inforce.bias_a : 1, .amp = 0, .h = 0};
    if (measured)
        *measured = 0;
    if (t != TEST_TRANSMISSIBILITY)
        for (size_t i = sh->nres; i-- > 0;) { /* the session's own actuator step there, the latest */
            const shell_result *r = &sh->res[i];
            if (r->ok && r->test == TEST_ACTUATOR && fabs(r->sp.freq_hz - freq_hz) <= 1e-9 * freq_hz &&
                fabs(r->sp.bias_a - d.bias_a) <= 1e-9 && cabs(r->meas) > 0) {
                if (measured)
                    *measured = 1;
                return r->meas;
            }
        }
    if (t == TEST_TRANSMISSIBILITY) { /* F_T = T0 F_e + S I: eq. 4.30 is affine in I/F_e */
        double complex t0 = mount_response(&sh->params, &sh->eff, t, s, &d);
        d.h = 1;
        return mount_response(&sh->params, &sh->eff, t, s, &d) - t0;
    }
    return mount_response(&sh->params, &sh->eff, TEST_ACTUATOR, s, &d);
}

void shell_get_anc(const shell *sh, shell_anc *out) { *out = sh->anc; }

/* The rig's cancellation reports: kept for the console, each change of
 * state an event (with F_T's fall in dB and the current against its limit),
 * beside the model's optimum, the current that cancels F_T. */
static void take_anc(shell *sh)
{
    proto_anc_status a;
    uint64_t n;
    if (!link_anc_status(sh->ln, &a, &n) || n == sh->anc_seen)
        return;
    sh->anc_seen = n;
    shell_anc *s = &sh->anc;
    double f = sh->inforce.freq_hz;
    s->known = 1;
    s->state = a.state;
    s->why = a.why;
    s->w = a.w_re + I * a.w_im;
    s->ft = a.ft_re + I * a.ft_im;
    s->w_max = a.w_max;
    s->freq_hz = f;
    s->ft0 = a.ft_start;
    /* the optimum: F_T = D + S W = 0, D the F_T phasor of the excitation alone (F_e = F sin theta,
       phasor -j F, through T_r(0); or the shaker's X through eq. 4.23) */
    mount_test t = sh->inforce.test;
    double complex sp = shell_secondary_path(sh, t, f, NULL), jw = I * 2 * M_PI * f, d;
    mount_drive dr = {.bias_a = sh->inforce.bias_a, .amp = 0, .h = 0};
    if (t == TEST_TRANSMISSIBILITY)
        d = mount_response(&sh->params, &sh->eff, t, jw, &dr) * (-I * sh->inforce.force_n);
    else
        d = mount_response(&sh->params, &sh->eff, TEST_STIFFNESS, jw, &dr) * (-I * sh->inforce.amp_mm);
    s->w_opt = cabs(sp) > 0 && f > 0 ? -d / sp : CMPLX(NAN, NAN);
    s->opt_fits = cabs(s->w_opt) <= s->w_max;
    sh->flags |= SHELL_STATE;
    if (a.state == sh->anc_state)
        return;
    sh->anc_state = a.state;
    char msg[SWEEP_TEXT_LEN];
    char db[64] = "start level pending", opt[64] = "none (no excitation)";
    if (isfinite(cabs(s->w_opt)))
        snprintf(opt, sizeof opt, "%.3g A%s", cabs(s->w_opt), s->opt_fits ? "" : " (beyond the limit)");
    if (s->ft0 > 0 && cabs(s->ft) > 0)
        snprintf(db, sizeof db, "%+.1f dB", 20 * log10(cabs(s->ft) / s->ft0));
    snprintf(msg, sizeof msg,
             "adaptive cancellation %s%s%s at %g Hz: |F_T| %.3g N (%s), |I| %.3g A of %.3g A; "
             "the model's optimum %s; secondary path %s",
             anc_state_name((anc_state)a.state), a.state == ANC_DIVERGED ? ", " : "",
             a.state == ANC_DIVERGED
                 ? (a.why == ANC_WHY_GREW ? "stopped itself: F_T grew"
                                          : "stopped itself: held at the limit, F_T not falling")
                 : "",
             f, cabs(s->ft), db, cabs(s->w), s->w_max, opt,
             s->path_measured ? "measured (actuator step)" : "the model's");
    record_event(sh, STORE_EV_INFO, a.state == ANC_DIVERGED || a.state == ANC_SATURATED ? SWEEP_WARN : SWEEP_INFO,
                 0, sh->rate_hz > 0 ? a.sample_index / sh->rate_hz : NAN, msg);
}

/* The writer's answers: step ids for the results, the fate of requests. */
static void take_replies(shell *sh)
{
    ingest_reply r;
    while (sh->g && ingest_next_reply(sh->g, &r)) {
        if (r.kind == INGEST_REPLY_STEP) {
            for (size_t i = sh->first_unsynced; i < sh->nres; i++)
                if (sh->res[i].run_no == r.run_no && sh->res[i].step_no == r.step_no && r.session == sh->session)
                    sh->res[i].step_id = r.id;
            while (sh->first_unsynced < sh->nres && sh->res[sh->first_unsynced].step_id)
                sh->first_unsynced++;
            sh->flags |= SHELL_STEP;
            continue;
        }
        int asked = 0;
        for (int k = 0; k < sh->nasked && !asked; k++)
            if (sh->asked[k] == r.token) {
                sh->asked[k] = sh->asked[--sh->nasked];
                asked = 1;
            }
        if (!asked) { /* a note of the program or the command line: only its failure matters */
            if (r.status != ML_OK) {
                ml_err fe = {.code = r.status};
                snprintf(fe.msg, sizeof fe.msg, "note not stored: %s", r.msg);
                remember_error(sh, &fe);
            }
            continue;
        }
        shell_write *w = &sh->write;
        w->kind = r.kind == INGEST_REPLY_NOTE       ? SHELL_WRITE_NOTE
                  : r.kind == INGEST_REPLY_REPORT   ? SHELL_WRITE_REPORT
                  : r.kind == INGEST_REPLY_OPERATOR ? SHELL_WRITE_OPERATOR
                                                    : SHELL_WRITE_MODEL;
        w->status = r.status;
        w->session = r.session;
        w->id = r.id;
        snprintf(w->error, sizeof w->error, "%s", r.msg);
        if (r.status == ML_OK)
            w->done++;
        else
            w->failed++;
        if (r.kind == INGEST_REPLY_MODEL && r.token == sh->adopt_token) {
            sh->adopt_token = 0;
            if (r.status == ML_OK)
                shell_set_model(sh, &sh->adopt_p, &sh->adopt_eff, r.id);
        }
        sh->flags |= SHELL_STORED;
    }
}

unsigned shell_poll(shell *sh, int timeout_ms, struct pollfd *extra, int nextra, ml_err *e)
{
    struct pollfd fds[17];
    int n = 0, lfd = link_fd(sh->ln);
    if (lfd >= 0)
        fds[n++] = (struct pollfd){lfd, POLLIN, 0};
    int first_extra = n;
    for (int i = 0; i < nextra && n < 17; i++) {
        fds[n] = extra[i];
        fds[n++].revents = 0;
    }
    int cap = (int)(LINK_POLL_MAX_S * 1000);
    if (timeout_ms < 0 || timeout_ms > cap)
        timeout_ms = cap;
    sh->flags = 0;
    if (poll(fds, (nfds_t)n, timeout_ms) < 0 && errno != EINTR) {
        ml_err_set(e, ML_EIO, "poll: %s", strerror(errno));
        return 0;
    }
    for (int i = 0; i < nextra && first_extra + i < n; i++) {
        extra[i].revents = fds[first_extra + i].revents;
        if (extra[i].revents)
            sh->flags |= SHELL_EXTRA;
    }
    ml_err le = {0};
    link_state before = link_state_of(sh->ln);
    int ev = link_poll(sh->ln, link_now(), &le);
    if (ev & LINK_EV_STATE) {
        link_state now = link_state_of(sh->ln);
        sh->flags |= SHELL_STATE;
        if (now == LINK_LOST && before != LINK_LOST) {
            char msg[SWEEP_TEXT_LEN];
            /* the link's sentence says why: silent, hung up, restarted, or a
               protocol error (a descriptor that changed, a frame that
               contradicts it) */
            snprintf(msg, sizeof msg, "%s: %s", le.code == ML_EPROTO ? "protocol error" : "link lost",
                     le.msg[0] ? le.msg : "the rig went silent");
            sh->link_down = 1;
            sh->inforce_known = 0;
            remember_error(sh, &le);
            record_event(sh, STORE_EV_LINK, SWEEP_ALARM, 0, NAN, msg);
            sweep_fail(sh->sw, le.code == ML_EPROTO ? ML_EPROTO : ML_ELINK, msg, host_s(sh));
            drain(sh);
        } else if (now == LINK_UP) {
            sweep_rig_reset(sh->sw);
            sh->link_down = 0;
            sh->inforce_known = 0; /* its HELLO put the rig at rest; the next acks say more */
            memset(&sh->inforce, 0, sizeof sh->inforce);
            record_event(sh, STORE_EV_LINK, SWEEP_INFO, 0, NAN, "link up");
        }
    }
    take_samples(sh);
    link_stats ls;
    link_get_stats(sh->ln, &ls);
    uint64_t lost = ls.samples_lost + ls.ring_overflow;
    if (lost > sh->lost_seen) {
        char why[64];
        snprintf(why, sizeof why, "%llu samples lost on the link", (unsigned long long)(lost - sh->lost_seen));
        sweep_retake_step(sh->sw, why, host_s(sh));
        sh->lost_seen = lost;
        drain(sh);
    }
    if (ls.index_breaks > sh->breaks_seen) {
        /* samples lost or repeated, however far the index went: the session
           says so, and the program in flight fails when it ends */
        record_event(sh, STORE_EV_LINK, SWEEP_ALARM, 0, NAN, link_index_break(sh->ln));
        if (sh->busy)
            sh->prog_breaks += ls.index_breaks - sh->breaks_seen;
        sh->breaks_seen = ls.index_breaks;
    }
    take_acks(sh);
    take_faults(sh);
    take_anc(sh);
    take_replies(sh);
    sweep_on_tick(sh->sw, host_s(sh));
    drain(sh);
    if (sh->link_down)
        sh->flags |= SHELL_LINK_DOWN;
    if ((sh->flags & SHELL_ABORTED) && e)
        ml_err_set(e, sh->prog_status, "%s", sh->prog_msg);
    return sh->flags;
}

/* ---- operator commands --------------------------------------------------- */

static ml_status start_program(shell *sh, const sweep_program *p, ml_err *e)
{
    if (sh->link_down)
        return ml_err_set(e, ML_ELINK, "the link to the rig is down");
    if (ensure_session(sh, e) != ML_OK)
        return e->code;
    int *nf = p->nops ? calloc(p->nops, sizeof *nf) : NULL;
    if (p->nops && !nf)
        return ml_err_set(e, ML_ENOMEM, "out of memory for the program's progress");
    int runs = 0;
    for (size_t i = 0; i < p->nops; i++) {
        const sweep_op *op = &p->ops[i];
        if (op->kind == SWEEP_OP_SWEEP) {
            const sweep_plan *pl = &op->plan;
            nf[i] = pl->nfreq;
            runs += (pl->nbias ? pl->nbias : 1) * (pl->nosc ? pl->nosc : 1) * (pl->namp ? pl->namp : 1);
        } else if (op->kind == SWEEP_OP_STREAM) {
            nf[i] = 1;
            runs++;
        }
    }
    if (sweep_start(sh->sw, p, host_s(sh), e) != ML_OK) {
        free(nf);
        return e->code;
    }
    free(sh->op_nfreq);
    sh->op_nfreq = nf;
    sh->nops = p->nops;
    sh->runs_total = runs;
    sh->limit_tripped = 0;
    sh->limit_text[0] = 0;
    sh->busy = 1;
    sh->prog_status = ML_OK;
    sh->prog_msg[0] = 0;
    sh->prog_breaks = 0;
    drain(sh);
    return ML_OK;
}

static sweep_settings present(const shell *sh)
{
    sweep_progress pr;
    sweep_get_progress(sh->sw, &pr);
    return pr.now;
}

void shell_get_settings(const shell *sh, sweep_settings *out) { *out = present(sh); }

ml_status shell_load_script(shell *sh, const char *text, const char *name, ml_err *e)
{
    if (sh->busy)
        return ml_err_set(e, ML_EINVAL, "a program is running");
    sweep_program p;
    sweep_settings now = present(sh);
    if (script_parse(text, name, &now, &sh->il, &p, NULL, e) != ML_OK)
        return e->code;
    ml_status st = start_program(sh, &p, e);
    sweep_program_free(&p);
    return st;
}

/* ---- appending to a stored session ---------------------------------------- */

/* The descriptors' members that differ ("rate_hz 10000 there, 5000 here"),
 * read by the store's one JSON reader; "" when it cannot tell. */
static void rig_differences(shell *sh, const char *there, const char *here, char *buf, size_t cap)
{
    buf[0] = 0;
    store_json_node *a = NULL, *b = NULL;
    size_t na = 0, nb = 0, len = 0;
    if (store_json_tree(sh->st, there, &a, &na, NULL) == ML_OK &&
        store_json_tree(sh->st, here, &b, &nb, NULL) == ML_OK)
        for (size_t i = 1; i < na && len < cap; i++) {
            if (a[i].parent != 0)
                continue;
            const char *va = a[i].text ? a[i].text : "null", *vb = NULL;
            for (size_t j = 1; j < nb && !vb; j++)
                if (b[j].parent == 0 && strcmp(a[i].key, b[j].key) == 0)
                    vb = b[j].text ? b[j].text : "null";
            if (vb && strcmp(va, vb) == 0)
                continue;
            len += (size_t)snprintf(buf + len, cap - len, "%s%s %s there, %s here", len ? "; " : "", a[i].key, va,
                                    vb ? vb : "none");
        }
    store_json_free(a, na);
    store_json_free(b, nb);
}

/* Is this rig the one session t was recorded on?  Identity is the stored
 * descriptor's text (one writer: rig_json).  A session without a rig (an
 * import) cannot be shown to be this rig: that is a difference too.  Not
 * the same: refused (ML_EINVAL) naming both rigs, unless force: then *why
 * says how they differ, for the session's event. */
static ml_status check_rig(shell *sh, const store_append_target *t, const char *here, int force, char *why,
                           size_t cap, ml_err *e)
{
    why[0] = 0;
    if (t->rig_descriptor && here && strcmp(t->rig_descriptor, here) == 0)
        return ML_OK;
    const char *name = link_fw_text(sh->ln);
    char diff[192] = "";
    if (!t->rig_descriptor)
        snprintf(why, cap,
                 "session %lld has no recorded rig (imported from raw CSV), so it cannot be shown to be this "
                 "rig '%s' (%s)",
                 (long long)t->session, name, sh->port);
    else if (!here)
        snprintf(why, cap,
                 "session %lld was recorded on rig '%s' (rig %lld); this rig '%s' (%s) sent no descriptor",
                 (long long)t->session, t->rig_name, (long long)t->rig_id, name, sh->port);
    else {
        rig_differences(sh, t->rig_descriptor, here, diff, sizeof diff);
        snprintf(why, cap, "session %lld was recorded on rig '%s' (rig %lld); this rig '%s' (%s) differs: %s",
                 (long long)t->session, t->rig_name, (long long)t->rig_id, name, sh->port,
                 diff[0] ? diff : "another descriptor");
    }
    if (force)
        return ML_OK;
    return ml_err_set(e, ML_EINVAL, "%s; nothing appended (--force appends anyway)", why);
}

/* The session's extra channels are the ones the appended samples carry: a
 * rig that cannot record one of them cannot append to it; a channel the
 * rig has beyond them is analysed but not stored. */
static ml_status check_channels(const shell *sh, const store_append_target *t, int *accel, int *fe, ml_err *e)
{
    const proto_desc *d = link_desc(sh->ln);
    int k = 0;
    *accel = k < t->nextra && strcmp(t->extra_name[k], "accel_ms2") == 0;
    k += *accel;
    *fe = k < t->nextra && strcmp(t->extra_name[k], "fe_n") == 0;
    k += *fe;
    if (k < t->nextra)
        return ml_err_set(e, ML_EINVAL,
                          "session %lld records the channel '%s', which a rig does not record live "
                          "(accel_ms2 and fe_n, in that order): nothing appended",
                          (long long)t->session, t->extra_name[k]);
    if ((*accel && !(d && (d->caps & PROTO_CAP_ACCEL))) || (*fe && !(d && (d->caps & PROTO_CAP_FORCE_E))))
        return ml_err_set(e, ML_EINVAL, "session %lld records %s, which this rig (%s) does not: nothing appended",
                          (long long)t->session,
                          *accel && !(d && (d->caps & PROTO_CAP_ACCEL)) ? "accel_ms2" : "fe_n", sh->port);
    return ML_OK;
}

/* Every check passed: end a session of the shell's own, continue the
 * stored one in the writer, number the runs after its last, record why. */
static ml_status begin_append(shell *sh, const store_append_target *t, int accel, int fe, const char *name,
                              const char *forced, ml_err *e)
{
    if (recording(sh) && ingest_end_session(sh->g, e) != ML_OK)
        return e->code;
    sh->session = 0;
    sh->session_ended = sh->appended = 0;
    if (ingest_continue_session(sh->g, t->session, t->nextra, e) != ML_OK)
        return e->code;
    sh->session = t->session;
    sh->appended = 1;
    recorder_set_accel(sh->rec, accel);
    recorder_set_fe(sh->rec, fe);
    ml_status st = send_rig(sh, e);
    if (st == ML_OK)
        st = sweep_set_run_no(sh->sw, t->last_run, e);
    if (st != ML_OK) {
        ml_err ee = {0};
        ingest_end_session(sh->g, &ee);
        sh->session_ended = 1;
        return st;
    }
    char msg[SWEEP_TEXT_LEN];
    snprintf(msg, sizeof msg, "appended from run %d: %s on rig '%s' (%s)", t->last_run + 1,
             name ? name : "a script", link_fw_text(sh->ln), sh->port);
    record_event(sh, STORE_EV_INFO, SWEEP_INFO, 0, NAN, msg);
    if (forced[0]) {
        snprintf(msg, sizeof msg, "the rig differs (appended with --force): %s", forced);
        record_event(sh, STORE_EV_INFO, SWEEP_WARN, 0, NAN, msg);
    }
    return ML_OK;
}

ml_status shell_run_appended(shell *sh, long long session, const char *text, const char *name, int force,
                             ml_err *e)
{
    if (!sh->g)
        return ml_err_set(e, ML_EINVAL, "append: no store is open");
    if (sh->busy)
        return ml_err_set(e, ML_EINVAL, "a program is running");
    if (sh->link_down)
        return ml_err_set(e, ML_ELINK, "the link to the rig is down");
    if (recording(sh) && session == sh->session)
        return ml_err_set(e, ML_EINVAL,
                          "session %lld is the one being recorded here: run the script without --append", session);
    sweep_program p;
    sweep_settings now = present(sh);
    if (script_parse(text, name, &now, &sh->il, &p, NULL, e) != ML_OK)
        return e->code;
    store_append_target t;
    char *here = NULL, forced[SWEEP_TEXT_LEN] = "";
    int accel = 0, fe = 0;
    ml_status st = store_get_append_target(sh->st, session, &t, e);
    if (st == ML_OK && ingest_session_live(sh->db_path, session))
        st = ml_err_set(e, ML_EINVAL,
                        "session %lld is still being recorded (by another mountlab): append once it has ended",
                        session);
    if (st == ML_OK)
        st = check_channels(sh, &t, &accel, &fe, e);
    if (st == ML_OK)
        st = rig_json(sh, &here, e);
    if (st == ML_OK)
        st = check_rig(sh, &t, here, force, forced, sizeof forced, e);
    if (st == ML_OK)
        st = begin_append(sh, &t, accel, fe, name, forced, e);
    if (st == ML_OK && (st = start_program(sh, &p, e)) != ML_OK) {
        ml_err ee = {0};
        ingest_end_session(sh->g, &ee);
        sh->session_ended = 1;
    }
    free(here);
    free(t.rig_descriptor);
    sweep_program_free(&p);
    return st;
}

ml_status shell_command(shell *sh, const char *line, ml_err *e)
{
    char word[16] = "";
    sscanf(line, " %15s", word);
    if (strcmp(word, "stop") == 0) {
        shell_stop(sh);
        return ML_OK;
    }
    if (strcmp(word, "hold") == 0) {
        shell_hold(sh);
        return ML_OK;
    }
    if (strcmp(word, "resume") == 0) {
        shell_resume(sh);
        return ML_OK;
    }
    sweep_program p;
    sweep_settings now = present(sh);
    if (script_parse_line(line, &now, &sh->il, &p, e) != ML_OK)
        return e->code;
    ml_status st = ML_OK;
    if (sh->busy) {
        if (p.nops == 1 && p.ops[0].kind == SWEEP_OP_NOTE) {
            live_note(sh, 0, p.ops[0].text);
        } else {
            st = ml_err_set(e, ML_EINVAL, "a program is running: only note, stop, hold and resume now");
        }
    } else {
        st = start_program(sh, &p, e);
    }
    sweep_program_free(&p);
    return st;
}

void shell_stop(shell *sh)
{
    sweep_stop(sh->sw, host_s(sh));
    drain(sh);
}
void shell_hold(shell *sh)
{
    sweep_hold(sh->sw, host_s(sh));
    drain(sh);
}
void shell_resume(shell *sh)
{
    sweep_resume(sh->sw, host_s(sh));
    drain(sh);
}

ml_status shell_program_status(const shell *sh, ml_err *e)
{
    if (sh->prog_status != ML_OK)
        return ml_err_set(e, sh->prog_status, "%s", sh->prog_msg);
    return ML_OK;
}

int shell_busy(const shell *sh) { return sh->busy; }

/* ---- views ------------------------------------------------------------------- */

void shell_get_status(const shell *sh, shell_status *out)
{
    memset(out, 0, sizeof *out);
    snprintf(out->port, sizeof out->port, "%s", sh->port);
    link_stats ls;
    link_get_stats(sh->ln, &ls);
    out->link_up = ls.state == LINK_UP;
    snprintf(out->link_state, sizeof out->link_state, "%s", link_state_str(ls.state));
    out->rate_hz = sh->rate_hz;
    out->samples = ls.samples;
    out->crc_errors = ls.crc_errors;
    out->dropped = ls.dropped + ls.samples_lost;
    out->store_open = sh->st != NULL;
    out->session_id = sh->session;
    out->appended = sh->appended;
    snprintf(out->db_path, sizeof out->db_path, "%s", sh->db_path);
    snprintf(out->last_error, sizeof out->last_error, "%s", sh->last_error);
}

void shell_get_progress(const shell *sh, sweep_progress *out) { sweep_get_progress(sh->sw, out); }

void shell_get_in_force(const shell *sh, shell_in_force *out)
{
    memset(out, 0, sizeof *out);
    sweep_progress pg;
    sweep_get_progress(sh->sw, &pg);
    out->known = sh->inforce_known && !sh->link_down;
    out->sp = sh->inforce;
    out->pending = sh->npend;
    out->state = pg.state;
    out->busy = sh->busy;
    out->held = pg.state == SWEEP_HELD;
    out->steps_done = pg.steps_done;
    out->steps_total = pg.steps_total;
    out->remaining_s = pg.remaining_s;
    if (sh->busy) {
        out->run_no = pg.run_no;
        out->runs_total = sh->runs_total;
        int n = pg.op < sh->nops && sh->op_nfreq ? sh->op_nfreq[pg.op] : 0;
        if (pg.run_no > 0 && n > 0) {
            out->steps_in_run = n;
            out->step_no = pg.step_no < n ? pg.step_no + 1 : n;
            out->step_freq_hz = pg.step_freq_hz;
        }
    }
    out->nlimits = pg.now.nlimits;
    memcpy(out->limits, pg.now.limits, sizeof out->limits);
    out->il = sh->il;
    out->limit_tripped = sh->limit_tripped;
    snprintf(out->limit_text, sizeof out->limit_text, "%s", sh->limit_text);
}

size_t shell_scope(const shell *sh, sweep_sample *out, size_t max)
{
    size_t n = sh->rn < max ? sh->rn : max;
    size_t start = (sh->rhead + sh->rcap - n) % sh->rcap;
    for (size_t k = 0; k < n; k++)
        out[k] = sh->ring[(start + k) % sh->rcap];
    return n;
}

size_t shell_result_count(const shell *sh) { return sh->nres; }

const shell_result *shell_result_at(const shell *sh, size_t i) { return i < sh->nres ? &sh->res[i] : NULL; }

size_t shell_event_count(const shell *sh) { return sh->nev; }

const shell_event *shell_event_at(const shell *sh, size_t i)
{
    if (i >= sh->nev || sh->nev - i > SHELL_EVENT_KEEP)
        return NULL;
    return &sh->ev[i % SHELL_EVENT_KEEP];
}

void shell_set_model(shell *sh, const mount_params *p, const effect_set *eff, long long model_id)
{
    sh->params = *p;
    sh->eff = *eff;
    sh->model_id = model_id;
}

void shell_get_model(const shell *sh, mount_params *p, effect_set *eff, long long *model_id)
{
    if (p)
        *p = sh->params;
    if (eff)
        *eff = sh->eff;
    if (model_id)
        *model_id = sh->model_id;
}

/* ---- the views' writes: requests to the writer ------------------------ */

static ml_status need_writer(const shell *sh, const char *what, ml_err *e)
{
    if (!sh->g)
        return ml_err_set(e, ML_EINVAL, "%s: no store is open", what);
    if (sh->nasked == MAX_ASKED)
        return ml_err_set(e, ML_EINVAL, "%s: %d requests are waiting for the store already", what, MAX_ASKED);
    return ML_OK;
}

/* A view's request was queued: its answer is the view's to hear. */
static ml_status asked(shell *sh, ml_status st, uint64_t token)
{
    if (st == ML_OK)
        sh->asked[sh->nasked++] = token;
    return st;
}

ml_status shell_add_note(shell *sh, long long session, const char *text, ml_err *e)
{
    if (need_writer(sh, "note", e) != ML_OK)
        return e ? e->code : ML_EINVAL;
    if (!text || !*text)
        return ml_err_set(e, ML_EINVAL, "note: the text is empty");
    if (session <= 0 || (recording(sh) && session == sh->session)) {
        if (!recording(sh))
            return ml_err_set(e, ML_EINVAL, "note: no session is being recorded");
        log_event(sh, SWEEP_INFO, 0, text); /* the live session's notes are events too */
        session = sh->session;
    }
    uint64_t token = 0;
    ml_status st = ingest_add_note(sh->g, session, text, &token, e);
    return asked(sh, st, token);
}

ml_status shell_set_operator(shell *sh, long long session, const char *name, ml_err *e)
{
    if (need_writer(sh, "operator", e) != ML_OK)
        return e ? e->code : ML_EINVAL;
    if (!name || !*name)
        return ml_err_set(e, ML_EINVAL, "operator: the name is empty");
    if (session <= 0) {
        if (!recording(sh))
            return ml_err_set(e, ML_EINVAL, "operator: no session is being recorded");
        session = sh->session;
    }
    uint64_t token = 0;
    ml_status st = ingest_set_operator(sh->g, session, name, &token, e);
    return asked(sh, st, token);
}

ml_status shell_add_report(shell *sh, long long session, const char *kind, const char *json, ml_err *e)
{
    if (need_writer(sh, "report", e) != ML_OK)
        return e ? e->code : ML_EINVAL;
    uint64_t token = 0;
    ml_status st = ingest_add_report(sh->g, session, kind, json, &token, e);
    return asked(sh, st, token);
}

ml_status shell_adopt_diagnosis(shell *sh, const diag_report *r, long long session, ml_err *e)
{
    if (need_writer(sh, "adopt", e) != ML_OK)
        return e ? e->code : ML_EINVAL;
    ml_status ok = diagnose_adoptable(r, e); /* none: nothing to adopt; unexplained: refused */
    if (ok != ML_OK)
        return ok;
    if (sh->adopt_token)
        return ml_err_set(e, ML_EINVAL, "an adoption is being stored already");
    mount_params p;
    effect_set eff;
    diagnose_extended_model(r, &p, &eff);
    uint64_t token = 0;
    ml_status st = ingest_adopt_model(sh->g, sh->model_id, &p, &eff, "diagnose", session, &token, e);
    if (asked(sh, st, token) == ML_OK) {
        sh->adopt_token = token;
        sh->adopt_p = p;
        sh->adopt_eff = eff;
    }
    return st;
}

void shell_get_write(const shell *sh, shell_write *out) { *out = sh->write; }
