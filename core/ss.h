/*
 * ss.h - the mount in state space: frequency response, exact discretisation
 * and a fast linear simulation loop.
 *
 * Two models, both written from physics.md's equations (NOT from the printed
 * matrices of eqs. 4.19-4.22, whose input matrix is garbled and whose
 * eq. 4.2 applies the solenoid force to the engine; docs/model.md):
 *
 *  - ss_mount_engine: the 7-state model with the engine mass M_e,
 *        states  x_e, v_e, p1, p2, x_s, v_s, q       (mm, mm/s, N/mm^2, N/mm^2, mm, mm/s, mm^3/s)
 *        inputs  F_e (N), i - i_bias (A)
 *        outputs F_T (N), then the seven states in the order above;
 *  - ss_mount_imposed: the rig's form, x_e imposed by the shaker,
 *        states  p1, p2, x_s, v_s, q
 *        inputs  x_e (mm), dx_e/dt (mm/s), i - i_bias (A)
 *        outputs F_T (N), then the five states, then the plunger
 *                acceleration (m/s^2).
 *    The shaker's velocity is an input of its own because F_T and the
 *    chamber's flow depend on it directly (B_r*dx_e/dt, A_r*dx_e/dt): the
 *    stiffness F_T/X_e has the improper term B_r*s.  Drive it with
 *    u = (X, s X, I) in the frequency domain (ss_mount_input) and with the
 *    sampled x_e(t), dx_e/dt(t) in time.
 *
 * Scaling.  In the project's units the states span nine decades (the raw
 * state matrix has a 1-norm ~3e9 and a condition number ~1e22: physics.md,
 * numerical traps).  The constructors therefore return a model in BALANCED
 * internal coordinates: physical state = tx[k] * internal state, with tx a
 * power of two per state (gsl_linalg_balance_matrix, so the similarity is
 * exact in floating point) and the state outputs of C already multiplied
 * back, so every output is physical.  State vectors handed to ss_sim_run are
 * internal; ss_state_phys converts.
 *
 * Both models share the conserved fluid volume C1 p1 + C2 p2 + A_r x_e -
 * A_s x_s: A has an eigenvalue at 0 (exactly, with the engine; forced by
 * the input in the imposed form).  Nothing here inverts A: frequency
 * responses solve (sI - A) x = B u at s != 0, the discretisation
 * exponentiates.
 *
 * What the benchmarks time (bench/figures.c, against numpy/scipy):
 *   - the dynamic stiffness over N points: `frf_ns_per_point` times the
 *     closed form, mount_passive_curve() (mount.h); ss_mount_sweep(p,
 *     TEST_STIFFNESS, freqs, N, NULL, out, &e) is the state-space route (one
 *     complex 5x5 solve per point);
 *   - the linear simulation over N steps: ss_c2d_zoh() once, then
 *     ss_sim_run(&d, x, u, y, 1, N) with u holding N*nin inputs (target
 *     ~25 ns per step for the 7-state model on one core; measured ~13 ns on
 *     the shared EPYC, built as the Makefile builds core/).
 *
 * All functions are pure; none allocates except ss_c2d_zoh (GSL matrices,
 * freed before it returns).  Units: N, mm, s, A as params.h.
 */
#ifndef ML_SS_H
#define ML_SS_H

#include <complex.h>
#include <stddef.h>

#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"

#define SS_NMAX 8   /* states */
#define SS_INMAX 3  /* inputs */
#define SS_OUTMAX 9 /* outputs */

enum { SS_E_XE, SS_E_VE, SS_E_P1, SS_E_P2, SS_E_XS, SS_E_VS, SS_E_Q, SS_E_N }; /* engine-model states */
enum { SS_E_IN_FE, SS_E_IN_I };                                                /* engine-model inputs */
enum { SS_M_P1, SS_M_P2, SS_M_XS, SS_M_VS, SS_M_Q, SS_M_N };                   /* imposed-model states */
enum { SS_M_IN_XE, SS_M_IN_VE, SS_M_IN_I };                                    /* imposed-model inputs */
#define SS_OUT_FT 0                 /* output 0 of both models: F_T, N */
#define SS_M_OUT_ACCEL (1 + SS_M_N) /* imposed model: plunger acceleration, m/s^2 */

/* x' = A x + B u, y = C x + D u, in balanced internal state coordinates. */
typedef struct ss_model {
    int n, nin, nout;
    double a[SS_NMAX][SS_NMAX];
    double b[SS_NMAX][SS_INMAX];
    double c[SS_OUTMAX][SS_NMAX];
    double d[SS_OUTMAX][SS_INMAX];
    double tx[SS_NMAX]; /* physical state k = tx[k] * internal state k */
} ss_model;

/* The 7-state model with the engine mass p->M_e (inputs F_e, i). */
void ss_mount_engine(const mount_params *p, ss_model *m);
/* The imposed-displacement model (inputs x_e, dx_e/dt, i). */
void ss_mount_imposed(const mount_params *p, ss_model *m);

/* Balance A of a model given in physical coordinates (tx all 1) in place:
 * exact power-of-two similarity, B, C and tx updated.  The constructors
 * call it; exposed for tests and for models built by hand. */
void ss_balance(ss_model *m);

/* y = C (sI - A)^{-1} B u + D u at complex s (rad/s), u: nin input phasors,
 * y: nout output phasors.  Gaussian elimination with partial pivoting on the
 * balanced matrix.  ML_ENUMERIC if sI - A is singular (s an eigenvalue, e.g.
 * s = 0). */
ml_status ss_freqresp(const ss_model *m, double complex s, const double complex *u, double complex *y, ml_err *e);

/* The input phasor a rig test applies at s, for the imposed model (TEST_STIFFNESS:
 * (1, s, 0); TEST_ACTUATOR: (0, 0, 1); TEST_TUNING: (1, s, h) with h = I_s/X_e
 * in A/mm) or the engine model (TEST_TRANSMISSIBILITY: (1, h) with h = I_s/F_e
 * in A/N).  Returns -1 for a test neither model serves (plunger, passive). */
int ss_mount_input(mount_test t, double complex s, double complex h, double complex *u);

/* The test's transfer function (mount_test_unit) at n frequencies (Hz),
 * through the state-space model: the state-space counterpart of
 * mount_response with no effects.  h: controller values per frequency
 * (tuning: A/mm, transmissibility: A/N) or NULL for none. */
ml_status ss_mount_sweep(const mount_params *p, mount_test t, const double *freq_hz, size_t n,
                         const double complex *h, double complex *out, ml_err *e);

/* Zero-order-hold discretisation at step dt (s): x[k+1] = Ad x[k] + Bd u[k],
 * y[k] = C x[k] + D u[k], exact for inputs constant over each step.
 * [Ad Bd; 0 I] = expm([A B; 0 0] dt), the augmented matrix balanced again
 * (input columns scaled to A's norm) before GSL's scaling-and-squaring
 * exponential gsl_linalg_exponential_ss in double precision; balanced, it
 * keeps all but a few digits (tests/test_ss.c checks it against an rk8pd
 * integration to 1e-10). */
typedef struct ss_disc {
    int n, nin, nout;
    double dt;
    double ad[SS_NMAX][SS_NMAX]; /* zero-padded to SS_NMAX for a fixed-size inner loop */
    double bd[SS_NMAX][SS_INMAX];
    double c[SS_OUTMAX][SS_NMAX];
    double d[SS_OUTMAX][SS_INMAX];
    double tx[SS_NMAX];
} ss_disc;

ml_status ss_c2d_zoh(const ss_model *m, double dt, ss_disc *out, ml_err *e);

/* Run nsteps steps from internal state x (n values, updated in place):
 * u holds nsteps rows of nin inputs (row-major), y receives nsteps rows of
 * the first nout_used outputs (1 = F_T only).  No allocation, no branches
 * on data: the benchmark's linear loop. */
void ss_sim_run(const ss_disc *d, double *x, const double *u, double *y, int nout_used, size_t nsteps);

/* Physical value of internal state k. */
static inline double ss_state_phys(const ss_disc *d, const double *x, int k) { return d->tx[k] * x[k]; }

#endif
