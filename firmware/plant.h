/*
 * plant.h - the mount on its rig, for the emulated board's analog front end.
 *
 * The same equations as core/sim.c (physics.md with every effect of
 * effects.md), integrated the same way (classic RK4 on the sample grid, the
 * same substep rule, the excitation's sine advanced by rotation within a
 * step), in single precision so that it runs on a Cortex-M4F's FPU inside
 * the sampling interrupt.  core/sim.c itself cannot run there: it allocates,
 * runs in double (software on this FPU) and warm-starts through GSL's
 * complex LU, which has no target build.  What differs, and only that:
 *   - float instead of double (tests/test_plant.c runs this code and
 *     core/sim.c side by side and bounds the difference);
 *   - no warm start: a new test starts from rest, like the real mount; the
 *     console's settling time absorbs the transient (as on the real rig);
 *   - no continuous-time controller (the firmware runs the uploaded
 *     second-order sections and hands the plant their held output, which is
 *     what core/sim.c does with a discrete controller);
 *   - the sensor_delay history is a fixed ring (PLANT_DELAY_MAX samples).
 * The drive is what the firmware commands: bias, the controller's held
 * output, and an excitation of given amplitude whose phase advances by a
 * fixed increment per sample (an ideal reconstruction of the DAC's sine,
 * which core/sim.c assumes too).
 *
 * Units: N, mm, s, A; acceleration out in m/s^2.  No allocation, no I/O.
 */
#ifndef ML_PLANT_H
#define ML_PLANT_H

#include <stdint.h>

#include "core/effects.h"
#include "core/params.h"

#define PLANT_DELAY_MAX 256 /* sensor_delay ring, samples (tau_d <= 1e-2 s at 24 kHz) */

enum { PLANT_NZ = 9 }; /* p1, p2, q, x_s, v_s, F_eddy, f_maxwell, x_e, v_e */

typedef struct plant_drive {
    int test;       /* mount_test: TEST_STIFFNESS .. TEST_PLUNGER, TEST_TRANSMISSIBILITY */
    float bias_a;   /* coil bias, A */
    float ctrl_a;   /* controller output held over the step, A */
    float osc_a;    /* coil oscillation amplitude, A (actuator, plunger) */
    float amp_mm;   /* shaker amplitude, mm (stiffness, tuning) */
    float force_n;  /* engine-force amplitude, N (transmissibility: the engine mass M_e
                          rides on the mount, driven by F_e = force_n sin(phase)) */
    float phase;    /* excitation phase at the start of the step, rad in [0, 2*pi) */
    float dphase;   /* its advance over the step, rad */
    uint32_t index; /* sample index of the reading this step returns: the session clock
                          (what stiffness_drift and interference read) is index/rate at the
                          step's end, as drivers/rig.c stamps sample i at i/rate */
} plant_drive;

typedef struct plant_sample {
    float current_a, disp_mm, force_n, accel_ms2; /* the four channels (disp: the mass's x_e
                                                     in the transmissibility test) */
    float fe_n;                                   /* the engine force F_e, N (else 0) */
    float x_s;                                    /* plunger travel, mm */
} plant_sample;

typedef struct plant {
    mount_params p; /* float copies are taken at plant_reset */
    effect_set eff;
    float dt;
    float current_limit_a;
    int test, bare, fixture, eddy, maxwell, engine;
    float m;
    int nsub;
    float z[PLANT_NZ];
    float fbuf[PLANT_DELAY_MAX];
    int fcap, fhead, fcount;
    /* float parameters */
    float K_r, B_r, A_r, C1, C2, I_i, R_i, A_s, k_s, b_s, G_s, M_e;
    float e_kappa, e_isat, e_kmag, e_tau_e, e_xgap, e_rq, e_km, e_taum, e_kf, e_taud;
    float e_fc, e_rate, e_iamp, e_iphase;
    float kr;       /* K_r in force: stiffness_drift moves it once a step, N/mm */
    uint64_t i_inc; /* interference: f_i/rate as a fraction of a cycle, 2^64 = one cycle */
} plant;

/* Set up for parameters p, effects eff, step dt (s, 1/rate: in double, so
 * that interference's line keeps its frequency over a long session; the
 * step itself runs in float) and the coil clamp current_limit_a (A, 0:
 * none), at rest in the stiffness test.  Not for the interrupt. */
void plant_init(plant *s, const mount_params *p, const effect_set *eff, double dt, float current_limit_a);

/* Rest (zero state) in test t: which states move depends on the fixture. */
void plant_reset(plant *s, int test);

/* Integrate one sample step under drive d (a change of d->test resets
 * first) and return what the sensors read at the step's end, the sample
 * d->index.  As core/sim.c with clock0_s = (index0 - 1)*dt: stiffness_drift
 * takes K_r*(1 + rate*t) at the step's start, t = (index - 1)*dt;
 * interference adds amp*sin(2*pi*f_i*t + phase) at its end, t = index*dt,
 * the line's phase kept exactly as an integer fraction of a cycle
 * (index*f_i/rate mod 1 in 64-bit fixed point), so float loses nothing
 * however long the session. */
void plant_step(plant *s, const plant_drive *d, plant_sample *out);

/* Substeps per sample in use. */
int plant_substeps(const plant *s);

#endif
