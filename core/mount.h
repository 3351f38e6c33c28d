/*
 * mount.h - the active hydraulic mount in the frequency domain.
 *
 * The closed-form transfer functions of the thesis, evaluated directly in
 * their rational forms at a complex frequency s (rad/s): never expanded into
 * polynomials, which in these units loses every digit (physics.md, numerical
 * traps).  Units: N, mm, s, A.  Signs and states as physics.md pins them:
 * positive x_e expands the pumping chamber, positive x_s compresses it, the
 * coil pulls the plunger towards negative x_s, F_T is the dynamic force on the
 * chassis (load cell).
 *
 * Two levels:
 *  - mount_psi(), mount_passive(), mount_c_ftxe() ...: the thesis's equations
 *    with the nominal structure, one function per equation number;
 *  - mount_response(): what a rig test measures at one frequency, with the
 *    closed-form effects of an effect_set folded in (effects.h); the
 *    diagnosis, the console's model curves and `mountlab model` all call it.
 *
 * All functions are pure and thread-safe; none allocates.
 */
#ifndef ML_MOUNT_H
#define ML_MOUNT_H

#include <complex.h>

/* C11's CMPLX; clang 14 (the fuzz build) lacks it. */
#ifndef CMPLX
#define CMPLX(x, y) __builtin_complex((double)(x), (double)(y))
#endif

#include "core/effects.h"
#include "core/params.h"

typedef enum mount_test {
    TEST_STIFFNESS,        /* F_T/X_e, shaker driven, coil at bias (eq. 4.23), N/mm */
    TEST_ACTUATOR,         /* F_T/I, shaker blocked, coil oscillating (eq. 4.24), N/A */
    TEST_TUNING,           /* F_T/X_e with i = bias + H(s)*x_e (eq. 4.18), N/mm */
    TEST_PLUNGER,          /* bare-plunger acceleration per ampere (eq. 3.19), (m/s^2)/A */
    TEST_PASSIVE,          /* the passive mount of eq. 2.13, N/mm (model only) */
    TEST_TRANSMISSIBILITY, /* F_T/F_e with an engine mass (eqs. 4.29-4.32), 1; a rig test
                              too (extension: physics.md) */
    TEST_COUNT
} mount_test;

#define TEST_RIG_COUNT \
    4 /* the first four are the thesis's rig tests (physics.md); the
                            rig also runs TEST_TRANSMISSIBILITY: use mount_test_on_rig() */

/* 1 when a rig can run test t (stiffness, actuator, tuning, plunger and,
 * as an extension, transmissibility), else 0: the one definition the
 * script, the protocol's test bits, the raw CSV and the analysis read. */
int mount_test_on_rig(mount_test t);

/* The coil's continuous rating: |bias| + oscillation never above it (AWG 21,
 * 3.0 ohm, 20 W continuous: physics.md), A.  The one definition: the sweep's
 * interlock table, the virtual rig's firmware limit and the controller
 * design's current check all read it. */
#define MOUNT_COIL_RATING_A 2.6

/* "stiffness", "actuator", ... */
const char *mount_test_name(mount_test t);
/* Index of the test named name, or -1.  rig_only: accept only rig tests
 * (mount_test_on_rig). */
int mount_test_parse(const char *name, int rig_only);
/* Unit of the test's transfer function: "N/mm", "N/A", "(m/s^2)/A", "1". */
const char *mount_test_unit(mount_test t);

/* --- the thesis's equations, nominal structure ------------------------- */

/* Psi(s) of eq. 4.8, mm^-5*N*... : P1 = Psi*(A_s*X_s - A_r*X_e). */
double complex mount_psi(const mount_params *p, double complex s);
/* Eq. 2.13: passive dynamic stiffness F_T/X_e, N/mm. */
double complex mount_passive(const mount_params *p, double complex s);
/* Eq. 2.13 over a frequency grid: out[k] = K(j*2*pi*f_hz[k]), N/mm.  Real
 * arithmetic on the j*omega axis (no general complex division): the hot loop
 * behind the console's model curves and `mountlab bench`'s frf figure.
 * Agrees with mount_passive to rounding. */
void mount_passive_curve(const mount_params *p, const double *f_hz, int n, double complex *out);
/* Eq. 4.23: F_T/X_e of the active mount at zero current, N/mm. */
double complex mount_c_ftxe(const mount_params *p, double complex s);
/* Eq. 4.24: F_T/I_s with x_e = 0, N/A. */
double complex mount_c_ftis(const mount_params *p, double complex s);
/* Eq. 4.25: the pressure force P1*A_r per ampere, N/A. */
double complex mount_p1_force(const mount_params *p, double complex s);
/* Eq. 4.14: plunger travel per engine displacement (1) and per ampere (mm/A). */
double complex mount_xs_xe(const mount_params *p, double complex s);
double complex mount_xs_is(const mount_params *p, double complex s);
/* Eq. 4.18: active dynamic stiffness with the current law h = I_s/X_e (A/mm). */
double complex mount_tuning(const mount_params *p, double complex s, double complex h);
/* Eq. 3.19 with the bare mass m_s_bare: plunger acceleration per ampere, (m/s^2)/A. */
double complex mount_plunger(const mount_params *p, double complex s);
/* Eq. 4.17, derived from physics.md's equations (the solenoid force does not act
 * on the engine): F_e = Z_x*X_e + Z_i*I_s.  N/mm and N/A. */
double complex mount_fe_xe(const mount_params *p, double complex s);
double complex mount_fe_is(const mount_params *p, double complex s);
/* Eqs. 4.29-4.32: transmissibility F_T/F_e with the current law w = I_s/F_e
 * (A/N; 0 for the passive mount). */
double complex mount_transmissibility(const mount_params *p, double complex s, double complex w);

/* --- design formulas (eqs. 4.28, 4.32) -------------------------------- */

/* The current law I_s/X_e (A/mm) that makes the active stiffness zeta_k times
 * the passive one (eq. 4.26) at s. */
double complex mount_design_stiffness(const mount_params *p, double complex s, double zeta_k);
/* The current law I_s/F_e (A/N) that scales the transmissibility by zeta_tr at s. */
double complex mount_design_transmissibility(const mount_params *p, double complex s, double zeta_tr);

/* --- what a test measures, with effects ------------------------------ */

typedef struct mount_drive {
    double bias_a;    /* coil bias current, A */
    double amp;       /* drive amplitude for amplitude-dependent effects: mm for
                            stiffness/tuning, A for actuator/plunger, N for
                            transmissibility; 0 = small-signal limit */
    double complex h; /* controller value at s: I_s/X_e (A/mm) for tuning,
                            I_s/F_e (A/N) for transmissibility; else ignored */
    double t_s;       /* the session clock (raw CSV t_s) for stiffness_drift, s; 0 = its start */
} mount_drive;

/* The fundamental's transfer function that test t measures at s = j*omega,
 * with every closed-form effect of eff switched on (effects without a closed
 * form, closed_form == 0 in effects_table, are ignored here: use sim.h).
 * stiffness_drift makes K_r*(1 + rate*d->t_s); interference is a line on the
 * force channel, not a response to the drive, and changes nothing here.
 * Unit: mount_test_unit(t). */
double complex mount_response(const mount_params *p, const effect_set *eff, mount_test t, double complex s,
                              const mount_drive *d);

/* Describing-function gain of core_saturation: the fundamental of
 * i_sat*tanh(a*sin(th)/i_sat) divided by a*sin(th); 1 as a -> 0. */
double mount_tanh_df(double a, double i_sat);

#endif
