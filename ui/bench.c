/*
 * bench.c - the figures of `mountlab bench`, one function each.
 *
 * Every figure times real work on inputs the peer (bench/peer.py) sees too:
 * the frequency grid and signals are written by bench_write_inputs, or are
 * defined by a formula both sides share and say so.  Timing is wall-clock
 * (CLOCK_MONOTONIC) around the work only; a volatile sink keeps the compiler
 * from deleting it.
 */
#include "ui/bench.h"

#include <complex.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/mount.h"
#include "core/rng.h"
#include "core/sim.h"
#include "core/sine.h"

static volatile double sink;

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

static double bench_frf(bench_ctx *c, ml_err *e)
{
    mount_params p = params_nominal();
    int n = frf_points(c), reps = c->quick ? 50 : 200;
    double *f = malloc(sizeof *f * (size_t)n);
    double complex *k = malloc(sizeof *k * (size_t)n);
    if (!f || !k) {
        free(f);
        free(k);
        ml_err_set(e, ML_ENOMEM, "out of memory");
        return NAN;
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
    return dt / ((double)reps * n) * 1e9;
}

/* --- nonlinear simulation ------------------------------------------------- */

/* Actuator test at 40 Hz, 0.4 A on 1 A bias, 10 kHz output, with eddy_lag,
 * turbulent_track, square_law and sensor_delay switched on: what the
 * virtual rig runs.  Real-time factor = simulated s per wall s. */
static double bench_sim_nonlinear(bench_ctx *c, ml_err *e)
{
    sim_config cfg = sim_config_default();
    cfg.drive.test = TEST_ACTUATOR;
    cfg.drive.freq_hz = 40;
    cfg.drive.osc_a = 0.4;
    const char *fx[] = {"eddy_lag:tau_e=0.0015", "turbulent_track:R_q=1e-12", "square_law:kappa=3.2",
                        "sensor_delay:tau_d=0.0005"};
    for (size_t k = 0; k < sizeof fx / sizeof fx[0]; k++)
        if (effects_parse(&cfg.eff, fx[k], e) != ML_OK)
            return NAN;
    /* equal-work check: from rest, without the delay (a post-process), F_T at
     * t = 0.05 s, which the peer's solve_ivp computes too */
    sim_config chk = cfg;
    chk.eff.on &= ~(1u << EFF_SENSOR_DELAY);
    sim *s = sim_new(&chk, 1e-4, e);
    if (!s)
        return NAN;
    sim_sample o;
    for (int k = 0; k < 500; k++)
        sim_step(s, &o);
    c->check[2] = o.force_n;
    sim_free(s);
    s = sim_new(&cfg, 1e-4, e);
    if (!s)
        return NAN;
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
    return secs / dt;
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

static double bench_sine(bench_ctx *c, ml_err *e)
{
    int reps = c->quick ? 2000 : 20000;
    sine_fit f;
    double t0 = now_s(), acc = 0;
    for (int r = 0; r < reps; r++) {
        if (sine_fit_channel(sine_t, sine_y, SINE_N, 23.7, 5, &f, e) != ML_OK)
            return NAN;
        acc += creal(f.ph[0]);
    }
    double dt = now_s() - t0;
    sink = acc;
    c->check[1] = cabs(f.ph[0]);
    return dt / reps * 1e6;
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
    return ML_OK;
}

const double bench_check_tol[16] = {
    1e-9, /* 0: sum of Re K(eq. 2.13) over the grid */
    1e-6, /* 1: fitted fundamental amplitude */
    1e-4, /* 2: nonlinear F_T at 0.05 s from rest (RK4 at 1e-4 s vs RK45 rtol 1e-8) */
    1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6,
};

const bench_desc bench_table[] = {
    {"frf_ns_per_point", "ns/point", 0, "dynamic stiffness eq. 2.13 per point (peer: numpy vectorised)",
     bench_frf},
    {"frf_freqresp_ns_per_point", "ns/point", 0, "the same (peer: scipy.signal.freqresp)", bench_frf},
    {"sim_nonlinear_rtf", "x real time", 1, "nonlinear simulation, 4 effects on, 10 kHz output",
     bench_sim_nonlinear},
    {"sine_fit_us", "us", 0, "5-harmonic sine fit of a 1000-sample step", bench_sine},
};
const int bench_count = sizeof bench_table / sizeof bench_table[0];
