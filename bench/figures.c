/*
 * figures.c - the measurements of `mountlab bench` (bench.h), one function
 * each, each filling its own figures and nothing else.
 *
 * Every figure times real work on inputs the peer (bench/peer.py) sees too:
 * the frequency grid and signals are written by bench_write_inputs, or are
 * defined by a formula both sides share and say so.  Timing is wall-clock
 * (CLOCK_MONOTONIC) around the work only; a volatile sink keeps the compiler
 * from deleting it.
 */
#include "bench/bench.h"

#include <complex.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <poll.h>

#include "app/shell.h"
#include "core/dataset.h"
#include "core/diagnose.h"
#include "core/nextexp.h"
#include "core/identify.h"
#include "core/synth.h"
#include "core/mount.h"
#include "core/ss.h"
#include "bench/fw_figures.h"
#include "bench/hooks.h"
#include "bench/report_ms.h"
#include "ui/cli.h"
#include "drivers/link.h"
#include "drivers/proto.h"
#include "drivers/rig.h"
#include "core/rng.h"
#include "core/sim.h"
#include "core/sine.h"
#include "core/steady.h"
#include "core/ueff.h"

static volatile double sink;

/* The status of a measurement that could not run (e says why). */
static ml_status failed(const ml_err *e) { return e && e->code != ML_OK ? e->code : ML_EIO; }

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* --- frequency response --------------------------------------------------- */

/* The grid both sides use: N points log-spaced over 0.1-1000 Hz
 * (numpy.logspace(-1, 3, N)). */
static int frf_points(const bench_ctx *c) { return c->quick ? 2000 : 10000; }

static ml_status bench_frf(bench_ctx *c, double *out, ml_err *e)
{
    mount_params p = params_nominal();
    int n = frf_points(c), reps = c->quick ? 50 : 200;
    double *f = malloc(sizeof *f * (size_t)n);
    double complex *k = malloc(sizeof *k * (size_t)n);
    if (!f || !k) {
        free(f);
        free(k);
        ml_err_set(e, ML_ENOMEM, "out of memory");
        return failed(e);
    }
    for (int j = 0; j < n; j++)
        f[j] = pow(10.0, -1.0 + 4.0 * j / (n - 1));
    double t0 = now_s();
    for (int r = 0; r < reps; r++) {
        mount_passive_curve(&p, f, n, k);
        sink = creal(k[n / 2]);
    }
    double dt = now_s() - t0, acc = 0;
    for (int j = 0; j < n; j++)
        acc += creal(k[j]);
    c->check[0] = acc; /* sum of Re K over the grid */
    free(f);
    free(k);
    out[0] = out[1] = dt / ((double)reps * n) * 1e9; /* the same figure for both peers */
    return ML_OK;
}

/* --- nonlinear simulation ------------------------------------------------- */

/* Actuator test at 40 Hz, 0.4 A on 1 A bias, 10 kHz output, with eddy_lag,
 * turbulent_track, square_law and sensor_delay switched on: what the
 * virtual rig runs.  Real-time factor = simulated s per wall s. */
static ml_status bench_sim_nonlinear(bench_ctx *c, double *out, ml_err *e)
{
    sim_config cfg = sim_config_default();
    cfg.drive.test = TEST_ACTUATOR;
    cfg.drive.freq_hz = 40;
    cfg.drive.osc_a = 0.4;
    const char *fx[] = {"eddy_lag:tau_e=0.0015", "turbulent_track:R_q=1e-12", "square_law:kappa=3.2",
                        "sensor_delay:tau_d=0.0005"};
    for (size_t k = 0; k < sizeof fx / sizeof fx[0]; k++)
        if (effects_parse(&cfg.eff, fx[k], e) != ML_OK)
            return failed(e);
    /* equal-work check: from rest, without the delay (a post-process), F_T at
     * t = 0.05 s, which the peer's solve_ivp computes too */
    sim_config chk = cfg;
    chk.eff.on &= ~(1u << EFF_SENSOR_DELAY);
    sim *s;
    if (sim_new(&s, &chk, 1e-4, e) != ML_OK)
        return failed(e);
    sim_sample o;
    for (int k = 0; k < 500; k++)
        sim_step(s, &o);
    c->check[2] = o.force_n;
    sim_free(s);
    if (sim_new(&s, &cfg, 1e-4, e) != ML_OK)
        return failed(e);
    sim_warm_start(s);
    double secs = c->quick ? 2.0 : 10.0, acc = 0;
    long n = lround(secs * 1e4);
    double t0 = now_s();
    for (long k = 0; k < n; k++) {
        sim_step(s, &o);
        acc += o.force_n;
    }
    double dt = now_s() - t0;
    sink = acc;
    sim_free(s);
    out[0] = secs / dt;
    return ML_OK;
}

/* --- sine fit ------------------------------------------------------------- */

/* A 1000-sample step at 1 kHz: 23.7 Hz fundamental and four harmonics plus
 * Gaussian noise (seed 1), written to sine.txt for the peer; fit of the
 * fundamental and harmonics 2..5 with offset (11 unknowns). */
#define SINE_N 1000
static double sine_t[SINE_N], sine_y[SINE_N];

static void sine_signal(void)
{
    rng r;
    rng_seed(&r, 1);
    for (int k = 0; k < SINE_N; k++) {
        double t = k * 1e-3, w = 2 * M_PI * 23.7;
        sine_t[k] = t;
        sine_y[k] = 0.3 + 12.5 * sin(w * t + 0.4) + 0.8 * sin(2 * w * t - 1.1) + 0.2 * sin(3 * w * t + 2.0) +
                    0.05 * sin(4 * w * t) + 0.02 * sin(5 * w * t + 0.3) + 0.05 * rng_normal(&r);
    }
}

static ml_status bench_sine(bench_ctx *c, double *out, ml_err *e)
{
    int reps = c->quick ? 2000 : 20000;
    sine_fit f;
    double t0 = now_s(), acc = 0;
    for (int r = 0; r < reps; r++) {
        if (sine_fit_channel(sine_t, sine_y, SINE_N, 23.7, 5, &f, e) != ML_OK)
            return failed(e);
        acc += creal(f.ph[0]);
    }
    double dt = now_s() - t0;
    sink = acc;
    c->check[1] = cabs(f.ph[0]);
    out[0] = dt / reps * 1e6;
    return ML_OK;
}

/* --- linear simulation ------------------------------------------------------ */

/* The 7-state model with the engine mass (inputs F_e, i - i_bias) at a
 * 10 kHz output rate, driven by F_e = 50 sin(2 pi 20 t) N and
 * i - i_bias = 0.3 sin(2 pi 40 t) A held over each step (the peer's
 * lsim(..., interp=False) is the same zero-order hold).  Check: F_T at the
 * last step. */
static double lin_secs(const bench_ctx *c) { return c->quick ? 0.5 : 2.0; }

static ml_status bench_sim_linear(bench_ctx *c, double *out, ml_err *e)
{
    mount_params p = params_nominal();
    ss_model m;
    ss_disc d;
    ss_mount_engine(&p, &m);
    if (ss_c2d_zoh(&m, 1e-4, &d, e) != ML_OK)
        return failed(e);
    size_t n = (size_t)lround(lin_secs(c) * 1e4);
    double *u = malloc(sizeof *u * 2 * n), *y = malloc(sizeof *y * n);
    if (!u || !y) {
        free(u);
        free(y);
        ml_err_set(e, ML_ENOMEM, "out of memory");
        return failed(e);
    }
    for (size_t k = 0; k < n; k++) {
        double t = k * 1e-4;
        u[2 * k] = 50 * sin(2 * M_PI * 20 * t);
        u[2 * k + 1] = 0.3 * sin(2 * M_PI * 40 * t);
    }
    double x[SS_NMAX] = {0};
    double t0 = now_s();
    ss_sim_run(&d, x, u, y, 1, n);
    double dt = now_s() - t0;
    c->check[3] = y[n - 1];
    free(u);
    free(y);
    out[0] = lin_secs(c) / dt;
    return ML_OK;
}

/* --- identification ---------------------------------------------------------- */

/* A passive identification on a 60-step stiffness sweep (eq. 4.23, 2-100 Hz
 * log-spaced, nominal mount, Gaussian noise of 0.3% on each component,
 * seed 3), started 25% off.  The points, the start and the parameters
 * mountlab fitted go to identify.txt so the peer solves the same problem. */
#define ID_N 60
static identify_point id_pts[ID_N];
static mount_params id_start;

static void identify_problem(void)
{
    mount_params p = params_nominal();
    rng r;
    rng_seed(&r, 3);
    for (int k = 0; k < ID_N; k++) {
        double f = 2 * pow(50.0, (double)k / (ID_N - 1));
        double complex h = mount_c_ftxe(&p, 2 * M_PI * f * I);
        double se = 0.003 * cabs(h);
        id_pts[k] = (identify_point){TEST_STIFFNESS, f, h + se * (rng_normal(&r) + I * rng_normal(&r)), se};
    }
    id_start = p;
    id_start.K_r *= 1.25;
    id_start.B_r *= 0.75;
    id_start.C1 *= 1.25;
    id_start.I_i *= 0.8;
    id_start.R_i *= 1.25;
}

static ml_status bench_identify(bench_ctx *c, double *out, ml_err *e)
{
    int reps = c->quick ? 5 : 20;
    identify_result res;
    double t0 = now_s();
    for (int k = 0; k < reps; k++)
        if (identify_fit(id_pts, ID_N, IDENTIFY_PASSIVE, &id_start, &res, e) != ML_OK)
            return failed(e);
    double dt = now_s() - t0;
    c->check[4] = res.p.K_r;
    out[0] = dt / reps * 1e3;
    return ML_OK;
}

/* --- the link ---------------------------------------------------------------- */

/* Decoder throughput: a 4 MB buffer of SAMPLES frames (32 samples of 4
 * channels each), decoded byte by byte by bench_decode_buffer. */
static ml_status bench_decoder(bench_ctx *c, double *out, ml_err *e)
{
    size_t cap = c->quick ? (1u << 20) : (4u << 20), len = 0;
    uint8_t *buf = malloc(cap);
    if (!buf) {
        ml_err_set(e, ML_ENOMEM, "out of memory");
        return failed(e);
    }
    proto_frame f;
    memset(&f, 0, sizeof f);
    f.id = PROTO_SAMPLES;
    f.u.samples.count = PROTO_MAX_BATCH;
    f.u.samples.nchannels = PROTO_CHANNELS;
    size_t frames = 0;
    for (uint16_t seq = 0;; seq++) {
        f.seq = seq;
        f.u.samples.first_index = (uint32_t)frames * PROTO_MAX_BATCH;
        for (int k = 0; k < PROTO_MAX_BATCH; k++)
            for (int ch = 0; ch < PROTO_CHANNELS; ch++)
                f.u.samples.v[k][ch] = (int16_t)((k * 977 + ch * 131 + seq) & 0x7fff);
        size_t n;
        if (len + PROTO_MAX_WIRE > cap || proto_encode(&f, buf + len, cap - len, &n) != PROTO_OK)
            break;
        len += n;
        frames++;
    }
    proto_decoder d;
    double t0 = now_s();
    size_t good = bench_decode_buffer(buf, len, &d);
    double dt = now_s() - t0;
    free(buf);
    if (good != frames) {
        ml_err_set(e, ML_EPROTO, "decoder accepted %zu of %zu frames", good, frames);
        return failed(e);
    }
    out[0] = len / dt / 1e6;
    return ML_OK;
}

/* Sustained samples per second from the built-in virtual rig over its
 * pseudo-terminal at its fastest advertised rate, with zero loss (any
 * drop, CRC error or gap fails the figure). */
static ml_status bench_link(bench_ctx *c, double *out, ml_err *e)
{
    link_opts o = link_opts_default();
    o.rate_hz = 50000;
    bench_stream st;
    if (bench_link_stream("sim", &o, c->quick ? 0.5 : 3.0, &st, e) != ML_OK)
        return failed(e);
    if (st.crc_errors || st.dropped || st.samples_lost || st.ring_overflow)
        return ml_err_set(e, ML_EPROTO, "loss at 50 kHz: %llu CRC errors, %llu dropped, %llu samples lost",
                          (unsigned long long)st.crc_errors, (unsigned long long)st.dropped,
                          (unsigned long long)st.samples_lost);
    out[0] = st.rate_hz;
    return ML_OK;
}

/* The rig's real-time headroom: simulated seconds per wall second of its
 * whole per-sample work (simulation, noise, ADC, framing) at 10 kHz. */
/* Issue 24: the adaptive cancellation's time to -30 dB on the virtual rig
 * (rig time, not wall time: a property of the algorithm and the plant). */
static ml_status bench_anc(bench_ctx *c, double *out, ml_err *e)
{
    (void)c;
    rig_opts o = rig_opts_default();
    mount_params p = params_nominal();
    effect_set none = effects_none();
    double complex s = I * 2 * M_PI * 20;
    mount_drive d0 = {.bias_a = 1}, d1 = {.bias_a = 1, .h = 1};
    double complex path = mount_response(&p, &none, TEST_TRANSMISSIBILITY, s, &d1) -
                          mount_response(&p, &none, TEST_TRANSMISSIBILITY, s, &d0);
    return bench_anc_converge(&o, 0.2, path, &out[0], e);
}

static ml_status bench_rig(bench_ctx *c, double *out, ml_err *e)
{
    rig_opts o = rig_opts_default();
    return bench_rig_headroom(&o, c->quick ? 1.0 : 5.0, &out[0], e);
}

/* --- diagnosis ------------------------------------------------------------------ */

/* A whole diagnosis over the full catalogue of a 144-step session (the
 * shared data's plan: 3 stiffness runs, 6 actuator runs, 16 frequencies
 * each, 1 kHz, noise as the data README), synthesised with eddy_lag hidden
 * (tau_e = 1.5 ms, seed 11).  The session is made once; each repetition is
 * prepare + run.  The verdict goes to check 6 (1 when it names eddy_lag). */
static dataset *diag_ds;

static ml_status bench_diagnose(bench_ctx *c, double *out, ml_err *e)
{
    mount_params p = params_nominal();
    effect_set none = effects_none();
    if (!diag_ds) {
        effect_set hidden = effects_none();
        if (effects_parse(&hidden, "eddy_lag:tau_e=0.0015", e) != ML_OK)
            return failed(e);
        synth_plan plan = synth_plan_default();
        if (synth_session(&p, &hidden, &plan, NULL, 11, &diag_ds, e) != ML_OK)
            return failed(e);
    }
    static diag_report rep;
    double t0 = now_s();
    if (diagnose_session(diag_ds, &p, &none, &rep, e) != ML_OK)
        return failed(e);
    double dt = now_s() - t0;
    c->check[6] = rep.verdict == DIAG_EFFECT && rep.neffects >= 1 && rep.effects[0].id == EFF_EDDY_LAG;
    out[0] = dt;
    return ML_OK;
}

/* --- written effects and the time-domain predictor ---------------------------- */

/* The hardening rubber of the independent simulator's outside_cubic_rubber,
 * as examples/effects/cubic_rubber.eff writes it (the peer writes the same
 * term into its equations). */
static const char cubic_text[] =
    "effect cubic_rubber\nparam k3 N/mm^3 range 0.01 1000 start 1 log\nrubber += k3*x_e^3\n";
static ueff *bench_cubic;

static ml_status cubic_set(effect_set *eff, double k3, int on, ml_err *e)
{
    if (!bench_cubic && ueff_compile(&bench_cubic, "cubic_rubber.eff", cubic_text, strlen(cubic_text), e) != ML_OK)
        return failed(e);
    *eff = effects_none();
    int id;
    if (effects_add_user(eff, bench_cubic, &id, e) != ML_OK)
        return failed(e);
    eff->v[id][0] = k3;
    if (on)
        effects_enable(eff, (effect_id)id);
    return ML_OK;
}

/* The steps both sides predict: stiffness at 0.25 mm, 1 A bias, k3 = 6. */
static const double steady_f[] = {5, 10, 20, 40};
static int steady_n(const bench_ctx *c) { return c->quick ? 2 : 4; }

/* Milliseconds per step for the time-domain predictor (core/steady) from a
 * cold start: the periodic steady state by shooting on core/sim and its
 * analysis; check 7: |F_T/X| at 10 Hz (N/mm), the peer's from solve_ivp
 * integrated from rest until settled. */
static ml_status bench_steady(bench_ctx *c, double *out, ml_err *e)
{
    mount_params p = params_nominal();
    effect_set eff;
    if (cubic_set(&eff, 6, 1, e) != ML_OK)
        return failed(e);
    double t0 = now_s();
    for (int k = 0; k < steady_n(c); k++) {
        predict_point pt = {TEST_STIFFNESS, steady_f[k], 1.0, 0.25, 0, 0, 0, 0, 0, 0};
        static predict_warm w;
        memset(&w, 0, sizeof w);
        double complex h[PREDICT_NHARM];
        if (steady_point_response(&p, &eff, &pt, &w, h, e) != ML_OK)
            return failed(e);
        if (k == 1)
            c->check[7] = cabs(h[0]);
    }
    out[0] = (now_s() - t0) / steady_n(c) * 1e3;
    return ML_OK;
}

/* The interpreter's cost: one evaluation of a written rubber term and a
 * state's equation (the Dahl element of outside_dahl_rubber), ns. */
static ml_status bench_ueff(bench_ctx *c, double *out, ml_err *e)
{
    static const char dahl[] = "effect dahl_rubber\nparam k_h N/mm range 0.1 1000 start 30 log\n"
                               "param F_h N range 0.01 10 start 0.3 log\nstate z N start 0\n"
                               "d z/dt = k_h*(v_e - abs(v_e)*z/F_h)\nrubber += z\n";
    ueff *u;
    if (ueff_compile(&u, "dahl_rubber.eff", dahl, strlen(dahl), e) != ML_OK)
        return failed(e);
    double *env = calloc((size_t)ueff_env_size(u), sizeof(double));
    if (!env) {
        ueff_free(u);
        return ml_err_set(e, ML_ENOMEM, "out of memory");
    }
    env[ueff_param_slot(u, 0)] = 30;
    env[ueff_param_slot(u, 1)] = 0.3;
    long n = c->quick ? 200000 : 2000000;
    double acc = 0, t0 = now_s();
    for (long k = 0; k < n; k++) {
        double r, dz;
        env[UEFF_V_E] = 1e-3 * (double)(k % 1000) - 0.5;
        env[ueff_state_slot(u, 0)] = 1e-4 * (double)(k % 3000);
        ueff_eval(u, UEFF_RUBBER, env, &r, NULL);
        ueff_eval(u, UEFF_DERIV, env, &dz, NULL);
        acc += r + dz;
    }
    out[0] = (now_s() - t0) / (double)n * 1e9;
    sink = acc;
    free(env);
    ueff_free(u);
    return ML_OK;
}

/* A whole diagnosis of the 144-step synthetic session (synth_plan_default;
 * with --quick its 48 stiffness steps) with cubic_rubber hidden (k3 = 6,
 * seed 12) and its file a candidate beside the catalogue, twice: on the
 * threads `mountlab diagnose` takes (cli_threads: MOUNTLAB_THREADS, else
 * the processors online), out[0], and on one, out[1] (the whole work of
 * it; the answers are the same byte for byte, test_threads_identical).
 * check 8: 1 when both verdicts name it. */
static dataset *diag_file_ds;

static ml_status bench_diagnose_file(bench_ctx *c, double *out, ml_err *e)
{
    mount_params p = params_nominal();
    effect_set hidden, model;
    int threads = 1;
    if (cubic_set(&hidden, 6, 1, e) != ML_OK || cubic_set(&model, 1, 0, e) != ML_OK ||
        cli_threads(0, &threads, e) != ML_OK)
        return failed(e);
    if (!diag_file_ds) {
        /* --quick (the test suite's smoke run, under the sanitizers too): the
         * three stiffness runs only, so the rows after this one keep their time */
        synth_plan plan = synth_plan_default();
        if (c->quick && synth_plan_named("stiffness", &plan, e) != ML_OK)
            return failed(e);
        if (synth_session(&p, &hidden, &plan, NULL, 12, &diag_file_ds, e) != ML_OK)
            return failed(e);
    }
    static diag_report rep;
    int named = 1;
    for (int k = 0; k < 2; k++) {
        diag_data *dd = NULL;
        double t0 = now_s();
        if (diagnose_prepare(diag_file_ds, &dd, e) != ML_OK)
            return failed(e);
        diagnose_set_threads(dd, k == 0 ? threads : 1);
        ml_status st = diagnose_run(dd, &p, &model, NULL, &rep, e);
        diagnose_free(dd);
        if (st != ML_OK)
            return failed(e);
        out[k] = now_s() - t0;
        named &= rep.verdict == DIAG_EFFECT && rep.neffects >= 1 && rep.effects[0].id >= EFF_COUNT;
    }
    c->check[8] = named;
    return ML_OK;
}

/* --- the next experiment --------------------------------------------------------- */

/* A proposal for the 144-step synthetic session with nothing hidden (seed
 * 13; verdict none, so the proposal lowers every catalogue effect's
 * detection limit: the goal with the most model evaluations), budget 60 s;
 * the diagnosis is made once, outside the timing (design re-derives it the
 * same way: `diagnose_s` times it).  check 9: 1 when the proposal is
 * within its budget and lowers at least one limit. */
static dataset *design_ds;
static diag_data *design_dd;
static diag_report design_rep;

static ml_status bench_design(bench_ctx *c, double *out, ml_err *e)
{
    mount_params p = params_nominal();
    effect_set none = effects_none();
    if (!design_ds) {
        synth_plan plan = synth_plan_default();
        if (c->quick && synth_plan_named("stiffness", &plan, e) != ML_OK)
            return failed(e);
        if (synth_session(&p, &none, &plan, NULL, 13, &design_ds, e) != ML_OK ||
            diagnose_prepare(design_ds, &design_dd, e) != ML_OK ||
            diagnose_run(design_dd, &p, &none, NULL, &design_rep, e) != ML_OK)
            return failed(e);
    }
    static nx_plan plan;
    double t0 = now_s();
    if (nextexp_design(design_dd, &design_rep, NULL, &plan, e) != ML_OK)
        return failed(e);
    out[0] = now_s() - t0;
    int lowered = 0;
    for (int i = 0; i < plan.nlim; i++)
        lowered |= plan.lim[i].shown_after &&
                   (!plan.lim[i].shown_before || (plan.lim[i].below ? plan.lim[i].after > plan.lim[i].before
                                                                    : plan.lim[i].after < plan.lim[i].before));
    c->check[9] = plan.goal == NX_DETECT && plan.seconds <= plan.budget_s + 1e-9 && lowered;
    return ML_OK;
}

/* --- the store ---------------------------------------------------------------- */

/* Samples per second recorded durably through the live writer (db/ingest:
 * its own thread, BLOB chunks, a commit at least every 250 ms) into a new
 * real SQLite file, and the worst arrival-to-durable latency of the same
 * recording, ms. */
static ml_status bench_store(bench_ctx *c, double *out, ml_err *e)
{
    char path[4200], side[4300];
    snprintf(path, sizeof path, "%s/store-bench.db", c->dir);
    remove(path);
    double rate = NAN, lat = NAN;
    ml_status s = bench_ingest(path, c->quick ? 1000000 : 10000000, &rate, &lat, e);
    remove(path);
    snprintf(side, sizeof side, "%s-wal", path);
    remove(side);
    snprintf(side, sizeof side, "%s-shm", path);
    remove(side);
    if (s != ML_OK)
        return s;
    out[0] = rate;
    out[1] = lat * 1e3;
    return ML_OK;
}

/* --- the console ---------------------------------------------------------------- */

/* CPU used by the real console, in a real terminal (tmux), streaming from
 * the virtual rig at 10 kS/s with the scope and Bode views live during a
 * sweep, over a few seconds: CPU seconds / wall seconds, in percent of one
 * core; and the worst sample-to-screen delay of the same run, ms (the
 * console measures it: from the turn that read samples off the link to the
 * end of the redraw that shows them).  Both from the console's own
 * `--bench-seconds` report. */
/* `tmux -L sock VERB`, quiet; its exit status (0: done, has-session: the
 * server is up). */
static int tmux_on(const char *sock, const char *verb)
{
    char cmd[200];
    snprintf(cmd, sizeof cmd, "tmux -L %s %s >/dev/null 2>&1", sock, verb);
    return system(cmd);
}

static ml_status bench_console(bench_ctx *c, double *out, ml_err *e)
{
    if (system("command -v tmux >/dev/null 2>&1") != 0) {
        ml_err_set(e, ML_ENOTFOUND, "tmux is not installed (make bench installs it)");
        return failed(e);
    }
    if (!c->mountlab)
        return ml_err_set(e, ML_ENOTFOUND, "cannot find the mountlab program (set MOUNTLAB_BIN)");
    double secs = c->quick ? 1.0 : 8;
    char rep[4200], cmd[13000];
    snprintf(rep, sizeof rep, "%s/console-bench.txt", c->dir);
    remove(rep);
    /* a tmux server of its own per repetition: a server told to quit by the
     * last repetition may still hold a shared socket name as the next one
     * connects ("server exited unexpectedly") */
    static int rep_no;
    char sock[64];
    snprintf(sock, sizeof sock, "mountlab-bench-%d-%d", (int)getpid(), ++rep_no);
    snprintf(cmd, sizeof cmd,
             "tmux -L %s new-session -d -x 120 -y 40 "
             "\"'%s' --db '%s/console-%d.db' --exec 'sweep stiffness 5 80 40 log' --bench-seconds %g 2>'%s'\"",
             sock, c->mountlab, c->dir, rep_no, secs, rep);
    if (system(cmd) != 0) {
        ml_err_set(e, ML_EIO, "could not start the console under tmux");
        return failed(e);
    }
    double t0 = now_s(), cpu = NAN, wall = NAN, lmax = NAN;
    while (now_s() - t0 < secs + 20) {
        struct timespec ts = {0, 200000000};
        nanosleep(&ts, NULL);
        int gone = tmux_on(sock, "has-session") != 0; /* the console quit: what it wrote is all there is */
        FILE *f = fopen(rep, "r");
        if (!f) {
            if (gone)
                break;
            continue;
        }
        char line[512];
        unsigned long frames;
        size_t samples;
        double lmean = NAN;
        while (fgets(line, sizeof line, f))
            if (sscanf(line,
                       "console-bench: seconds %lf frames %lu samples %zu cpu_s %lf latency_ms_mean %lf "
                       "latency_ms_max %lf",
                       &wall, &frames, &samples, &cpu, &lmean, &lmax) >= 4)
                break;
        fclose(f);
        if (isfinite(cpu) || gone)
            break;
    }
    if (tmux_on(sock, "kill-server") != 0) { /* already gone: the console quit by itself */
    }
    /* the next repetition starts once this console is gone (its CPU is not
     * the next one's) */
    for (int k = 0; k < 50 && tmux_on(sock, "has-session") == 0; k++) {
        struct timespec ts = {0, 100000000};
        nanosleep(&ts, NULL);
    }
    if (!isfinite(cpu) || !(wall > 0)) {
        /* say what the console wrote instead (its error, a sanitizer's
         * report): the folder is gone when the benchmark ends */
        char said[200] = "nothing";
        FILE *f = fopen(rep, "r");
        if (f) {
            size_t n = fread(said, 1, sizeof said - 1, f);
            said[n] = 0;
            for (char *p = said; *p; p++)
                if (*p == '\n' || *p == '\r' || *p == '\t')
                    *p = ' ';
            if (!n)
                snprintf(said, sizeof said, "nothing");
            fclose(f);
        }
        ml_err_set(e, ML_ETIMEOUT, "the console did not report (waited %.0f s); it wrote: %s", now_s() - t0, said);
        return failed(e);
    }
    out[0] = 100.0 * cpu / wall;
    out[1] = lmax; /* NAN if the console reported none: that figure fails alone */
    return ML_OK;
}

/* --- the loop ------------------------------------------------------------------ */

/* The shell's longest loop iteration, ms, while a stiffness sweep records
 * from the virtual rig at 10 kS/s into a real store and a note is added
 * every 20th turn (the console's `n`, through shell_add_note): each turn
 * is the console's, one shell_poll with a 1 ms wait plus the note, so a
 * turn that waited on a commit would show here.  The target is < 20 ms
 * (issue 13). */
static ml_status bench_loop(bench_ctx *c, double *out, ml_err *e)
{
    char path[4200], side[4300];
    snprintf(path, sizeof path, "%s/loop-bench.db", c->dir);
    remove(path);
    shell_opts o = shell_opts_default();
    o.port = "sim";
    o.db_path = path;
    o.operator_name = "bench";
    shell *sh = shell_new(&o, e);
    if (!sh)
        return failed(e);
    ml_status s = shell_command(sh, "set amp 0.5", e);
    for (int i = 0; s == ML_OK && i < 200 && shell_busy(sh); i++)
        shell_poll(sh, 20, NULL, 0, NULL);
    if (s == ML_OK)
        s = shell_command(sh, c->quick ? "sweep stiffness 20 40 2 log" : "sweep stiffness 10 80 8 log", e);
    double worst = 0;
    long turns = 0;
    while (s == ML_OK && shell_busy(sh)) {
        double t0 = now_s();
        shell_poll(sh, 1, NULL, 0, NULL);
        if (++turns % 20 == 0) {
            char note[64];
            snprintf(note, sizeof note, "bench note %ld", turns / 20);
            s = shell_add_note(sh, 0, note, e);
        }
        double dt = now_s() - t0;
        if (dt > worst)
            worst = dt;
    }
    if (s == ML_OK)
        s = shell_program_status(sh, e);
    shell_free(sh);
    remove(path);
    snprintf(side, sizeof side, "%s-wal", path);
    remove(side);
    snprintf(side, sizeof side, "%s-shm", path);
    remove(side);
    if (s != ML_OK)
        return failed(e);
    out[0] = worst * 1e3;
    return ML_OK;
}

/* --- inputs ----------------------------------------------------------------- */

ml_status bench_write_inputs(bench_ctx *c, ml_err *e)
{
    char path[4096];
    sine_signal();
    snprintf(path, sizeof path, "%s/sine.txt", c->dir);
    FILE *f = fopen(path, "w");
    if (!f)
        return ml_err_set(e, ML_EIO, "write %s: %s", path, strerror(errno));
    for (int k = 0; k < SINE_N; k++)
        fprintf(f, "%.17g %.17g\n", sine_t[k], sine_y[k]);
    if (fclose(f) != 0)
        return ml_err_set(e, ML_EIO, "write %s: %s", path, strerror(errno));

    /* identification: the points, the start and the parameters mountlab fits */
    identify_problem();
    identify_result res;
    if (identify_fit(id_pts, ID_N, IDENTIFY_PASSIVE, &id_start, &res, e) != ML_OK)
        return ml_err_prefix(e, "bench identification: ");
    snprintf(path, sizeof path, "%s/identify.txt", c->dir);
    f = fopen(path, "w");
    if (!f)
        return ml_err_set(e, ML_EIO, "write %s: %s", path, strerror(errno));
    fprintf(f, "fit");
    for (int i = 0; i < PARAM_COUNT; i++)
        if (res.role[i] == IDENTIFY_FITTED)
            fprintf(f, " %s", params_table[i].name);
    fprintf(f, "\nstart");
    for (int i = 0; i < PARAM_COUNT; i++)
        fprintf(f, " %s=%.17g", params_table[i].name, params_get(&id_start, i));
    fprintf(f, "\n");
    for (int k = 0; k < ID_N; k++)
        fprintf(f, "%.17g %.17g %.17g %.17g\n", id_pts[k].freq_hz, creal(id_pts[k].h), cimag(id_pts[k].h),
                id_pts[k].se);
    if (fclose(f) != 0)
        return ml_err_set(e, ML_EIO, "write %s: %s", path, strerror(errno));
    return ML_OK;
}

const double bench_check_tol[BENCH_NCHECK] = {
    1e-9, /* 0: sum of Re K(eq. 2.13) over the grid */
    1e-6, /* 1: fitted fundamental amplitude */
    1e-4, /* 2: nonlinear F_T at 0.05 s from rest (RK4 at 1e-4 s vs RK45 rtol 1e-8) */
    1e-6, /* 3: linear F_T at the last step (both exact ZOH) */
    1e-4, /* 4: fitted K_r (trust-region LM both; stopping rules differ) */ 1e-6,
    1e-6, 2e-4, /* 7: |F_T/X| of a written cubic rubber at 10 Hz (shooting vs solve_ivp settled from rest) */
    1e-6, 1e-6,
    1e-6, 1e-6,
    1e-6, 1e-6,
    1e-6, 1e-6,
};

const bench_desc bench_table[] = {
    {{{"frf_ns_per_point", "ns/point", 0, "dynamic stiffness eq. 2.13 per point (peer: numpy vectorised)"},
      {"frf_freqresp_ns_per_point", "ns/point", 0, "the same (peer: scipy.signal.freqresp)"}},
     2,
     bench_frf},
    {{{"sim_nonlinear_rtf", "x real time", 1, "nonlinear simulation, 4 effects on, 10 kHz output"}},
     1,
     bench_sim_nonlinear},
    {{{"sim_linear_rtf", "x real time", 1, "linear 7-state simulation, exact ZOH, 10 kHz output"}},
     1,
     bench_sim_linear},
    {{{"sine_fit_us", "us", 0, "5-harmonic sine fit of a 1000-sample step"}}, 1, bench_sine},
    {{{"identify_ms", "ms", 0, "passive identification, 60-step stiffness sweep"}}, 1, bench_identify},
    {{{"decoder_mb_s", "MB/s", 1, "protocol decoder, SAMPLES frames byte by byte"}}, 1, bench_decoder},
    {{{"link_samples_per_s", "samples/s", 1, "virtual rig over a pty at 50 kHz, zero loss"}}, 1, bench_link},
    {{{"rig_headroom_rtf", "x real time", 1, "the rig's per-sample work at 10 kHz"}}, 1, bench_rig},
    {{{"anc_converge_s", "s", 0, "adaptive cancellation to -30 dB at 20 Hz, virtual rig, tau 0.2 s (rig time)"}},
     1,
     bench_anc},
    {{{"diagnose_s", "s", 0, "whole diagnosis, 144-step session, full catalogue"}}, 1, bench_diagnose},
    {{{"diagnose_file_s", "s", 0, "whole diagnosis, 144-step session, catalogue and one written effect"},
      {"diagnose_file_1t_s", "s", 0, "the same on one thread"}},
     2,
     bench_diagnose_file},
    {{{"design_s", "s", 0, "the next experiment for a 144-step session, verdict none, every catalogue effect"}},
     1,
     bench_design},
    {{{"steady_step_ms", "ms", 0, "time-domain predictor, one step's periodic steady state (peer: solve_ivp)"}},
     1,
     bench_steady},
    {{{"ueff_eval_ns", "ns", 0, "a written rubber term and state equation, interpreted"}}, 1, bench_ueff},
    {{{"report_ms", "ms", 0, "HTML report, 144-step session with its diagnosis"}}, 1, bench_report},
    {{{"fw_cycles_per_sample_est", "cycles", 0,
       "firmware's sampling interrupt without the plant, estimated: QEMU icount x an assumed CPI 1.5"},
      {"fw_samples_per_s", "samples/s", 1, "emulated firmware over its pty, zero loss"}},
     2,
     bench_fw_speed},
    {{{"fw_flash_kib", "KiB", 0, "real board's firmware image: flash"}, {"fw_ram_kib", "KiB", 0, "static RAM"}},
     2,
     bench_fw_size},
    {{{"store_samples_per_s", "samples/s", 1, "durable recording through the writer thread"},
      {"store_latency_ms", "ms", 0, "worst arrival-to-durable delay while recording"}},
     2,
     bench_store},
    {{{"console_cpu_pct", "% of a core", 0, "the console streaming 10 kS/s, scope and Bode live"},
      {"console_latency_ms", "ms", 0, "worst sample-to-screen delay in that run"}},
     2,
     bench_console},
    {{{"loop_max_ms", "ms", 0, "the shell's longest loop turn, 10 kS/s recording, notes added"}}, 1, bench_loop},
};
const int bench_count = sizeof bench_table / sizeof bench_table[0];
