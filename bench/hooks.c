/*
 * hooks.c - the benchmarks' drivers below the commands (hooks.h).
 *
 * Each hook does real work through the library's own API, exactly as the
 * console or the recorder would, and only adds the clock around it.  They
 * live here, not in the library, so libmountlab.a ships no benchmark code.
 */
#include "bench/hooks.h"

#include <math.h>
#include <poll.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/anc.h"
#include "db/ingest.h"
#include "drivers/rig_internal.h"

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

size_t bench_decode_buffer(const uint8_t *buf, size_t n, proto_decoder *d)
{
    proto_frame f;
    size_t good = 0;
    proto_decoder_init(d);
    for (size_t i = 0; i < n; i++)
        if (proto_decoder_push(d, buf[i], &f) == PROTO_OK)
            good++;
    return good;
}

ml_status bench_link_stream(const char *port, const link_opts *opts, double seconds, bench_stream *out, ml_err *e)
{
    ml_link *l;
    ml_status st = link_open(&l, port, opts, e);
    if (st != ML_OK)
        return st;
    proto_cmd on = link_cmd_stream(1);
    if ((st = link_command(l, &on, 2.0, NULL, e)) != ML_OK) {
        link_close(l);
        return st;
    }
    static link_sample buf[8192];
    uint64_t n = 0;
    double t0 = link_now(), now = t0;
    while ((now = link_now()) - t0 < seconds) {
        struct pollfd p = {link_fd(l), POLLIN, 0};
        poll(&p, link_fd(l) >= 0, 10);
        ml_err pe = {0};
        int ev = link_poll(l, link_now(), &pe);
        size_t k;
        while ((k = link_read_samples(l, buf, sizeof buf / sizeof *buf)) > 0)
            n += k;
        if ((ev & LINK_EV_STATE) && link_state_of(l) == LINK_LOST) {
            if (e)
                *e = pe;
            link_close(l);
            return pe.code ? pe.code : ML_ELINK;
        }
    }
    link_stats ls;
    link_get_stats(l, &ls);
    memset(out, 0, sizeof *out);
    out->seconds = now - t0;
    out->rate_hz = (double)n / out->seconds;
    out->samples = n;
    out->samples_lost = ls.samples_lost;
    out->dropped = ls.dropped;
    out->crc_errors = ls.crc_errors;
    out->bad_frames = ls.bad_frames;
    out->ring_overflow = ls.ring_overflow;
    link_close(l);
    return ML_OK;
}

ml_status bench_rig_headroom(const rig_opts *o, double sim_s, double *rtf, ml_err *e)
{
    rig *r;
    ml_status st = rig_new_offline(&r, o, e);
    if (st != ML_OK)
        return st;
    const proto_cmd set[] = {
        {.id = PROTO_SET_TEST, .u.test = TEST_ACTUATOR},
        {.id = PROTO_SET_BIAS, .u.value = 1.0},
        {.id = PROTO_SET_OSC, .u.value = 0.4},
        {.id = PROTO_SET_FREQ, .u.value = 40},
    };
    for (size_t k = 0; k < sizeof set / sizeof *set; k++)
        if (rig_offline_apply(r, &set[k]) != PROTO_ST_OK) {
            rig_free(r);
            return ml_err_set(e, ML_EPROTO, "rig headroom: the rig refused its set-point %zu", k);
        }
    double rate = o ? o->rate_hz : rig_opts_default().rate_hz;
    uint64_t n = (uint64_t)(sim_s * rate);
    double t0 = mono();
    rig_offline_run(r, n);
    double wall = mono() - t0;
    rig_free(r);
    *rtf = wall > 0 ? sim_s / wall : 1e9;
    return ML_OK;
}

ml_status bench_anc_converge(const rig_opts *o, double tau_s, double complex s, double *t_s, ml_err *e)
{
    rig *r;
    ml_status st = rig_new_offline(&r, o, e);
    if (st != ML_OK)
        return st;
    const proto_cmd set[] = {
        {.id = PROTO_SET_TEST, .u.test = TEST_TRANSMISSIBILITY},
        {.id = PROTO_SET_BIAS, .u.value = 1.0},
        {.id = PROTO_SET_FORCE, .u.value = 10},
        {.id = PROTO_SET_FREQ, .u.value = 20},
    };
    for (size_t k = 0; k < sizeof set / sizeof *set; k++)
        if (rig_offline_apply(r, &set[k]) != PROTO_ST_OK) {
            rig_free(r);
            return ml_err_set(e, ML_EPROTO, "anc convergence: the rig refused its set-point %zu", k);
        }
    double rate = o ? o->rate_hz : rig_opts_default().rate_hz;
    rig_offline_run(r, (uint64_t)(4 * rate));
    proto_cmd on = {.id = PROTO_SET_ANC, .u.anc = {1, tau_s, creal(s), cimag(s)}};
    proto_status rs = rig_offline_apply(r, &on);
    if (rs != PROTO_ST_OK) {
        rig_free(r);
        return ml_err_set(e, ML_EPROTO, "anc convergence: the rig refused SET_ANC (status %d, path %g%+gj N/A)",
                          (int)rs, creal(s), cimag(s));
    }
    *t_s = NAN;
    uint64_t chunk = (uint64_t)(rate / 1000); /* 1 ms */
    for (uint64_t k = 0; k * chunk < (uint64_t)(10 * rate); k++) {
        rig_offline_run(r, chunk);
        proto_anc_status a;
        rig_offline_anc(r, &a);
        if (a.state == ANC_CONVERGED) {
            *t_s = (double)((k + 1) * chunk) / rate;
            break;
        }
        if (a.state == ANC_DIVERGED)
            break;
    }
    rig_free(r);
    return ML_OK;
}

ml_status bench_ingest(const char *path, size_t nsamples, double *rate, double *max_latency_s, ml_err *e)
{
    enum { BLOCK = 1000, PER_STEP = 100000 };
    ingest *g;
    ml_status s = ingest_start(&g, path, NULL, e);
    if (s != ML_OK)
        return s;
    static double t[BLOCK], i_a[BLOCK], x[BLOCK], f[BLOCK];
    for (int k = 0; k < BLOCK; k++) { /* values that need float64, as CSV imports do */
        double ph = 2 * M_PI * 37.0 * k / BLOCK;
        i_a[k] = 1.0 + 0.2 * sin(ph) + 1e-9 * k;
        x[k] = 0.05 * sin(ph + 0.1);
        f[k] = 9.3 * sin(ph + 0.3) + 0.01;
    }
    store_session_spec sp = {.operator_ = "bench", .note = "ingest_bench", .sample_rate_hz = 1e6};
    int64_t sid;
    double t0 = mono();
    s = ingest_begin_session(g, &sp, &sid, e);
    if (s == ML_OK)
        s = ingest_begin_run(g, 1, TEST_STIFFNESS, "bench", e);
    size_t done = 0;
    for (int step = 1; s == ML_OK && done < nsamples; step++) {
        s = ingest_begin_step(g, step, step, 1, 0, 0.05, 0, e);
        for (size_t in = 0; s == ML_OK && in < PER_STEP && done < nsamples; in += BLOCK) {
            size_t n = nsamples - done < BLOCK ? nsamples - done : BLOCK;
            for (size_t k = 0; k < n; k++)
                t[k] = (double)(done + k) * 1e-6;
            s = ingest_samples(g, t, i_a, x, f, NULL, n, e);
            done += n;
        }
        if (s == ML_OK)
            s = ingest_end_step(g, NULL, e);
    }
    if (s == ML_OK)
        s = ingest_end_session(g, e);
    double t1 = mono();
    ingest_stats st;
    ingest_get_stats(g, &st);
    ml_status s2 = ingest_stop(g, s == ML_OK ? e : NULL);
    if (s == ML_OK)
        s = s2;
    if (s == ML_OK) {
        *rate = (double)done / (t1 - t0);
        *max_latency_s = st.max_latency_s;
    }
    return s;
}
