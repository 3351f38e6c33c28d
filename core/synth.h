/*
 * synth.h - synthetic sessions: sweeps simulated with hidden effects, plus noise.
 *
 * The diagnosis is tested on data in which an effect is hidden; this module
 * makes such data the way the rig would record it: for each step of a sweep
 * plan, the time simulation (sim.h: every effect of effects.md, warm-started
 * at the linearised steady state, then settled past the nonlinear
 * transient) sampled at 1 kHz over a steady-state window of max(0.4 s, 6
 * cycles), with independent Gaussian noise on each channel (rng.h).  The
 * defaults are exactly those of the example data of tests/data
 * (tests/data/README.md): noise 0.05 N, 2e-4 mm, 1e-3 A; the plan is 9
 * runs of 16 log-spaced frequencies from 5 to 80 Hz, stiffness at 0.05, 0.25
 * and 0.5 mm with 1 A bias, actuator at biases 0.5, 1.0 and 1.5 A times
 * oscillation amplitudes 0.2 and 0.4 A.
 *
 * The simulation runs at 10 kHz internally and is decimated to the sample
 * rate, so integration error stays far below the noise (about 1e-5 of the
 * signal against a noise-limited precision of ~5e-5).  Deterministic: the same
 * model, plan and seed give the same samples on every machine.
 *
 * Usage:
 *     synth_plan plan = synth_plan_default();
 *     effect_set eff = effects_none();  effects_parse(&eff, "eddy_lag:tau_e=0.0015", &e);
 *     mount_params p = params_nominal();
 *     dataset *d;
 *     if (synth_session(&p, &eff, &plan, NULL, 42, &d, &e) != ML_OK) ...
 *     ... ds_free(d);
 *
 * Units: N, mm, s, A, Hz.
 */
#ifndef ML_SYNTH_H
#define ML_SYNTH_H

#include <stdint.h>

#include "core/dataset.h"
#include "core/effects.h"
#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"
#include "core/sim.h"

#define SYNTH_MAX_RUNS 16

typedef struct synth_run {
    mount_test test;  /* TEST_STIFFNESS, TEST_ACTUATOR or TEST_TRANSMISSIBILITY */
    double bias_a;    /* coil bias, A */
    double osc_a;     /* coil oscillation amplitude (actuator), A */
    double disp_mm;   /* shaker amplitude (stiffness), mm */
    double force_n;   /* engine-force amplitude (transmissibility), N */
    sim_ctrl_sos law; /* transmissibility: a current law I_s/F_e run at the simulation's
                          10 kHz (A/N; nsec 0 = none), as the virtual rig runs it */
} synth_run;

typedef struct synth_plan {
    int nruns;
    synth_run runs[SYNTH_MAX_RUNS];
    int npoints;             /* frequencies per run, log-spaced */
    double f_lo, f_hi;       /* Hz (transmissibility runs: tr_f_lo..tr_f_hi) */
    double tr_f_lo, tr_f_hi; /* the transmissibility runs' band, Hz (3..60: the engine
                                mass's resonance, ~7.7 Hz at 100 kg, inside it) */
    double sample_rate_hz;   /* 1000 */
    double window_s;         /* minimum window, s (0.4); at least window_cycles cycles */
    double window_cycles;    /* 6 */
} synth_plan;

typedef struct synth_noise {
    double force_n, disp_mm, current_a; /* Gaussian standard deviations */
} synth_noise;

/* The example data's plan ("full"). */
synth_plan synth_plan_default(void);

/* "full", "stiffness" (its 3 stiffness runs) or "actuator" (its 6 actuator
 * runs), or "transmissibility" (extension: one run at 1 A bias, 10 N of
 * engine force, no current law); ML_EINVAL naming the choices otherwise.
 * A plan with a transmissibility run records the engine force as the extra
 * channel "fe_n" (0 in the other runs). */
ml_status synth_plan_named(const char *name, synth_plan *out, ml_err *e);

/* The example data's noise. */
synth_noise synth_noise_default(void);

/* Simulate plan on model (p, eff) with noise (NULL: synth_noise_default)
 * drawn from seed; *out is a new dataset (ds_free it) with runs numbered
 * from 1, steps from 1, time rising through the file and metadata
 * "source=mountlab simulate", "seed", "effects".  Refuses what sim_new
 * refuses (an unstable magnetic_stiffness, say). */
ml_status synth_session(const mount_params *p, const effect_set *eff, const synth_plan *plan,
                        const synth_noise *noise, uint64_t seed, dataset **out, ml_err *e);

#endif
