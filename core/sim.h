/*
 * sim.h - the nonlinear time simulation of the mount on a rig.
 *
 * Integrates the equations of physics.md with every effect of effects.md that
 * the effect_set switches on, driven the way a rig test drives the mount
 * (shaker displacement, coil current, or an engine force), and samples what
 * the rig's sensors would read.  Deterministic: noise and quantisation are
 * the virtual rig's business (drivers/rig.c), not the model's.
 *
 * Integration is classic RK4 on a fixed output grid dt, with as many equal
 * substeps per output step as the configuration's fastest mode needs for
 * stability (bottom_out's end stop and fixture_compliance make it stiff;
 * physics.md, numerical traps).  Drive set-points may change between steps:
 * the excitation phase is continuous across a frequency change, as on a rig.
 *
 * Usage:
 *     sim_config c = sim_config_default();      // nominal mount, no effects
 *     c.drive.test = TEST_ACTUATOR; c.drive.osc_a = 0.4; c.drive.freq_hz = 40;
 *     sim *s;
 *     if (sim_new(&s, &c, 1e-4, &err) != ML_OK) return err.code;
 *     sim_warm_start(s);                       // begin at the linear steady state
 *     sim_sample out;
 *     for (int k = 0; k < n; k++) sim_step(s, &out);
 *     sim_free(s);
 *
 * Written effects (core/ueff.h) switched on in the effect_set add their
 * terms at their points of the equations and their states to the state
 * vector; the RK4 substeps follow their fastest rate, estimated from the
 * Jacobian as the simulation goes (and a step that blows up is retried
 * finer).  A written term that is not finite stops the simulation's
 * readings (sim_status says which file, line and time).  A written
 * `coupling` makes the top massless in the stiffness, actuator and tuning
 * tests; there is no table in the transmissibility and plunger tests, so
 * it does nothing there.
 *
 * The clocked effects (effects.h) read the session clock, clock0_s + the
 * simulated time: stiffness_drift sets K_r*(1 + rate*t) once per output
 * step (it moves by parts per million in one), interference adds its line to
 * the force channel at each output instant.
 *
 * Units: N, mm, s, A; acceleration in m/s^2 (as the rig's channel).
 */
#ifndef ML_SIM_H
#define ML_SIM_H

#include "core/effects.h"
#include "core/ml_err.h"
#include "core/mount.h"
#include "core/params.h"

#define SIM_CTRL_MAX 6 /* controller order, continuous or 2*sections discrete */
#define SIM_SOS_MAX 3  /* second-order sections of a discrete controller */

typedef struct sim_drive {
    mount_test test; /* TEST_STIFFNESS, _ACTUATOR, _TUNING, _PLUNGER or _TRANSMISSIBILITY */
    double bias_a;   /* coil bias current i_bias, A */
    double osc_a;    /* coil oscillation amplitude I (actuator, plunger), A */
    double disp_mm;  /* shaker displacement amplitude X (stiffness, tuning), mm */
    double force_n;  /* engine force amplitude (transmissibility), N */
    double freq_hz;  /* excitation frequency, Hz (0: no excitation) */
} sim_drive;

/* A continuous controller i - i_bias = H(s) * x_measured, H proper, as a
 * state-space realisation (any; tf.h builds one from an operator's H(s)). */
typedef struct sim_ctrl_ss {
    int n; /* states, 0..SIM_CTRL_MAX (0 and d=0: none) */
    double a[SIM_CTRL_MAX][SIM_CTRL_MAX], b[SIM_CTRL_MAX], c[SIM_CTRL_MAX], d; /* A/mm */
} sim_ctrl_ss;

/* A discrete controller run once per output step (as the rig's firmware
 * does): biquads in direct form II transposed, input x_measured (mm; in the
 * transmissibility test the engine force F_e, N), output i - i_bias (A),
 * held for the step (zero-order hold). */
typedef struct sim_ctrl_sos {
    int nsec;                                    /* 0..SIM_SOS_MAX */
    double gain;                                 /* overall gain, A/mm (A/N on F_e) */
    double b[SIM_SOS_MAX][3], a[SIM_SOS_MAX][3]; /* a[k][0] == 1 */
} sim_ctrl_sos;

typedef struct sim_config {
    mount_params p;
    effect_set eff;
    sim_drive drive;
    sim_ctrl_ss ctrl;       /* used when drive.test == TEST_TUNING and sos.nsec == 0 */
    sim_ctrl_sos sos;       /* used when drive.test == TEST_TUNING (on x_e) or
                             TEST_TRANSMISSIBILITY (on F_e) and nsec > 0 */
    double current_limit_a; /* clamp on the coil current, A (0: none) */
    double clock0_s;        /* the session clock (raw CSV t_s, the rig's sample index / rate) at
                             sim time 0, s: what stiffness_drift and interference read */
} sim_config;

/* What the sensors read at one instant. */
typedef struct sim_sample {
    double t;         /* s since sim_new */
    double current_a; /* coil current i, A */
    double disp_mm;   /* displacement sensor (x_table; x_e when an engine mass), mm */
    double force_n;   /* load cell: F_T, delayed by sensor_delay, N */
    double accel_ms2; /* plunger acceleration, m/s^2 */
    double fe_n;      /* the engine force F_e driving the mass (transmissibility; else 0), N */
    double x_s;       /* plunger travel (not a rig channel), mm */
    double q;         /* inertia-track flow (not a rig channel), mm^3/s */
} sim_sample;

typedef struct sim sim;

/* Nominal mount, no effects, stiffness test at 1 A bias, nothing moving. */
sim_config sim_config_default(void);

/* A new simulation *out with output step dt (s) from a zero state at t = 0
 * (c is copied).  Refuses a non-positive dt or an unknown test (ML_EINVAL), a
 * controller larger than the limits (ML_EINVAL) or a magnetic_stiffness that
 * leaves the plunger unstable (ML_ERANGE); *out is then NULL.  sim_free
 * releases it (NULL is fine). */
ml_status sim_new(sim **out, const sim_config *c, double dt, ml_err *e);
void sim_free(sim *s);

/* Set the state to the periodic steady state of the model linearised at the
 * bias point (exact for the linear model, a close start otherwise), so that
 * the transient is negligible from the first step. */
void sim_warm_start(sim *s);

/* Change the drive; takes effect from the next step, the excitation phase
 * continuing without a jump.  d->test is ignored: which states move is fixed
 * at sim_new, so changing the test means a new sim. */
void sim_set_drive(sim *s, const sim_drive *d);
const sim_drive *sim_get_drive(const sim *s);

/* Replace the discrete controller (the rig's uploaded coefficients); its
 * internal state is reset.  nsec == 0 removes it. */
void sim_set_sos(sim *s, const sim_ctrl_sos *sos);

/* Advance one output step and return the sensors' reading at the new time. */
void sim_step(sim *s, sim_sample *out);

/* ML_OK, or the first failure since sim_new with its message: a written
 * effect's term that was not finite ("FILE:LINE: the rubber term of effect
 * E is not finite ... at t = ... s (stiffness test, 20 Hz)"), or states
 * that blew up.  From the first failure on, sim_step's readings are 0 (never
 * a non-finite number). */
ml_status sim_status(const sim *s, ml_err *e);

/* The state vector, for the periodic steady-state search (core/predict):
 * sim_state_len() doubles, of which the sim_active_states() indices move;
 * sim_state_scale(r) is the typical size of state r (units of the state). */
int sim_state_len(void);
void sim_get_state(const sim *s, double *z);
/* Replace the state and the excitation phase (rad); the clock runs on. */
void sim_set_state(sim *s, const double *z, double phase);
int sim_active_states(const sim *s, int *idx);
double sim_state_scale(int r);

/* Fix the substeps per output step at n (0: back to the planned ones and
 * the written terms' estimate), so that runs from different states take
 * the same steps: the steady-state search's finite differences need it.
 * A step that blows up is still retried finer. */
void sim_freeze_substeps(sim *s, int n);
/* The most substeps an output step took since the last call. */
int sim_max_substeps(sim *s);
/* An extra coil-current excursion u_a (A), held from the next step on (zero-
 * order hold, added to whatever the drive and the controller ask, before the
 * clamp): how a rig-side adaptive controller (core/anc.h) drives the coil.
 * 0 removes it. */
void sim_set_current_offset(sim *s, double u_a);

/* Substeps per output step in use (for benchmarks and tests). */
int sim_substeps(const sim *s);

/* Current excitation phase, rad in [0, 2*pi): the scope triggers on it. */
double sim_phase(const sim *s);

#endif
