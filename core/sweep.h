/*
 * sweep.h - the sweep engine: a pure state machine that runs a test program
 * on the rig, and the interlocks every set-point must pass.
 *
 * The engine decides; it does no I/O and has no clock of its own.  The shell
 * (app/shell) feeds it events - samples with their rig time, command acks and
 * NAKs, ticks with the host's monotonic time, operator commands - and after
 * every call drains the actions it queued: rig commands to send (each with a
 * sequence number the shell acks back), "run begins", "step recorded" with
 * the step's window, events to record, notes.  Tests drive it with synthetic
 * events alone, no rig and no terminal.
 *
 * A program is a list of ops (what a script line means, core/script builds
 * it): set a set-point or a setting, sweep, wait, note, stream, zero.  A
 * sweep op expands into runs, one per combination of its axes (bias outer,
 * then oscillation amplitude, then shaker amplitude), each run a list of
 * frequency steps.  A step: send the set-points, wait for every ack, take
 * the first sample after as t_ref, discard the settle time, then record a
 * window of max(dwell_s, dwell_cycles / f) seconds of samples (rig clock).
 *
 * Two clocks, never mixed: windows are measured on the samples' own time
 * (the rig's), waits, ack timeouts and stall detection on the host time the
 * shell passes with ticks and acks.
 *
 * Safety, in two layers:
 *  - interlocks (sweep_interlock, checked before anything moves, by the
 *    script checker, the console's command line and the rig): the
 *    oscillating current below the bias, bias plus oscillation below the
 *    current that closes the solenoid's air gap, the coil's continuous
 *    rating, the shaker's stroke, the frequency range (physics.md, thesis
 *    §3.4);
 *  - abort limits (sweep_limit, checked on every sample while a program
 *    runs): force, displacement or current beyond a threshold triggers a
 *    graded action - warn (an event), hold (excitation off until resumed),
 *    stop (the program ends, excitation off, exit 1) or zero (stop and the
 *    coil to zero current) - each recorded as an event.
 *
 * Usage (the shell's loop, abridged):
 *     sweep *sw = sweep_new(&cfg, &e);
 *     sweep_start(sw, prog, now);
 *     for (;;) {
 *         // ... poll; for each sample: in = sweep_on_sample(sw, &s);
 *         //     if (in) append s to the step buffer
 *         // for each ack: sweep_on_ack(sw, seq, ok, now);  and every turn sweep_on_tick(sw, now)
 *         sweep_action a;
 *         while (sweep_next_action(sw, &a)) handle(&a);
 *         if (sweep_finished(sw)) break;
 *     }
 *     ml_status st = sweep_status(sw, &e);  // ML_OK, ML_ELIMIT, ML_ECANCEL, ...
 *
 * Units: A, mm, N, Hz, s.
 */
#ifndef ML_SWEEP_H
#define ML_SWEEP_H

#include <stddef.h>
#include <stdint.h>

#include "core/ml_err.h"
#include "core/mount.h"

/* ---- interlocks: the one table of hard limits ------------------------- */

/* The rig's hard limits.  sweep_interlock_default() is the one source of
 * truth the script checker, the console and the rig (drivers/rig) share. */
typedef struct sweep_interlock {
    double coil_rating_a; /* continuous rating: peak |i| at most this, A (2.6: AWG 21,
                               3.0 ohm, 20 W; physics.md) */
    double gap_close_a;   /* bias + oscillation must stay BELOW this, A: the current
                               that closes the air gap (thesis §3.4; 2.0, see below) */
    double shaker_max_mm; /* shaker displacement amplitude at most this, mm */
    double freq_min_hz;   /* excitation frequency range, Hz (0 = no excitation is */
    double freq_max_hz;   /*  always allowed) */
    double exciter_max_n; /* engine-force amplitude at most this, N (the transmissibility
                               test's exciter; extension, the project's value) */
} sweep_interlock;

/* The table's values, as constants for code that needs them at compile
 * time (the virtual rig's firmware tables); the coil's rating is
 * MOUNT_COIL_RATING_A (core/mount.h), a property of the mount. */
#define SWEEP_IL_GAP_A 2.0
#define SWEEP_IL_SHAKER_MM 2.0
#define SWEEP_IL_FREQ_MIN_HZ 0.1
#define SWEEP_IL_FREQ_MAX_HZ 250.0
#define SWEEP_IL_EXCITER_N 200.0

/* The table: coil 2.6 A, gap 2.0 A, shaker 2 mm, 0.1..250 Hz.  physics.md
 * names no gap-closing current; 2.0 A sits above the largest the thesis and
 * the example data drive (1.5 A bias + 0.4 A = 1.9 A) and below the rating. */
sweep_interlock sweep_interlock_default(void);

/* Check one drive state before it is applied.  dyn_a is the amplitude of the
 * oscillating part of the coil current, A: the oscillation amplitude for
 * actuator/plunger tests, |H(j w)| * amp_mm for tuning, 0 for stiffness.
 * Refused with ML_EINTERLOCK and a sentence naming the rule and the numbers:
 *   bias < 0 or osc < 0 or amp < 0;
 *   dyn_a > 0 and dyn_a >= bias ("oscillation 0.6 A is not below the bias 0.5 A");
 *   bias + dyn_a >= gap_close_a; bias + dyn_a > coil_rating_a;
 *   amp_mm > shaker_max_mm; freq_hz != 0 outside [freq_min_hz, freq_max_hz]. */
ml_status sweep_interlock_check(const sweep_interlock *il, double bias_a, double dyn_a, double amp_mm,
                                double freq_hz, ml_err *e);

/* The same, and the engine-force amplitude force_n (N) within the
 * exciter's rating (extension, the transmissibility test). */
ml_status sweep_interlock_check_force(const sweep_interlock *il, double bias_a, double dyn_a, double amp_mm,
                                      double force_n, double freq_hz, ml_err *e);

/* ---- abort limits ---------------------------------------------------- */

typedef enum sweep_channel { SWEEP_CH_FORCE, SWEEP_CH_DISP, SWEEP_CH_CURRENT, SWEEP_CH_COUNT } sweep_channel;

/* Graded, in rising severity. */
typedef enum sweep_limit_action {
    SWEEP_LIM_WARN, /* record an event, carry on */
    SWEEP_LIM_HOLD, /* excitation off, program held until sweep_resume */
    SWEEP_LIM_STOP, /* program stopped, excitation off, status ML_ELIMIT */
    SWEEP_LIM_ZERO, /* as stop, and the coil to zero current */
    SWEEP_LIM_ACTION_COUNT
} sweep_limit_action;

typedef struct sweep_limit {
    sweep_channel ch;
    double max_abs; /* trips when |sample| > max_abs (N, mm or A) */
    sweep_limit_action action;
} sweep_limit;

#define SWEEP_MAX_LIMITS 8

/* "force", "disp", "current" / "warn", "hold", "stop", "zero"; parse: index or -1. */
const char *sweep_channel_name(sweep_channel c);
const char *sweep_channel_unit(sweep_channel c);
int sweep_channel_parse(const char *s);
const char *sweep_limit_action_name(sweep_limit_action a);
int sweep_limit_action_parse(const char *s);

/* ---- set-points, settings, plans, programs ---------------------------- */

#define SWEEP_MAX_FREQ 256
#define SWEEP_MAX_AXIS 16
#define SWEEP_CTRL_LEN 640 /* a designed 6/6 H(s) at 17 digits is about 300 characters */
#define SWEEP_TEXT_LEN 200

/* What the rig is asked to do now.  freq_hz 0 = no excitation. */
typedef struct sweep_setpoints {
    mount_test test;                 /* TEST_STIFFNESS .. TEST_PLUNGER */
    double bias_a;                   /* coil bias, A */
    double osc_a;                    /* coil oscillation amplitude, A */
    double amp_mm;                   /* shaker displacement amplitude, mm */
    double force_n;                  /* engine-force amplitude F_e, N (transmissibility) */
    double freq_hz;                  /* excitation frequency, Hz */
    char controller[SWEEP_CTRL_LEN]; /* the current law: H(s) = I_s/X_e in A/mm for tuning,
                                        I_s/F_e in A/N for transmissibility; "" = none */
    double adapt_tau_s;              /* adaptive cancellation at freq_hz (core/anc.h): its time
                               constant, s; 0 = off (extension) */
    double adapt_skew_deg;           /* its secondary path estimate turned by this, degrees (0: the
                               model's; a test of robustness) */
} sweep_setpoints;

/* Everything a program's `set` lines can change. */
typedef struct sweep_settings {
    sweep_setpoints sp;
    double settle_s;     /* discarded after every set-point change, s (default 0.5) */
    double dwell_s;      /* window at least this long, s (default 0.4) */
    double dwell_cycles; /* and at least this many cycles (default 6) */
    int nlimits;
    sweep_limit limits[SWEEP_MAX_LIMITS]; /* default: current > coil rating -> zero */
} sweep_settings;

/* At rest: stiffness test, everything 0, no controller; default timing and
 * the default current limit from il. */
sweep_settings sweep_settings_default(const sweep_interlock *il);

/* Add or replace (same channel and action) an abort limit; ML_ERANGE when full
 * or max_abs is not positive. */
ml_status sweep_settings_add_limit(sweep_settings *s, sweep_limit l, ml_err *e);

/* Seconds of samples a step at freq_hz records: max(dwell_s, dwell_cycles/f). */
double sweep_window_s(const sweep_settings *s, double freq_hz);

/* A stepped-sine sweep.  An empty axis (n == 0) means "the present
 * set-point": the settings' value when the op runs. */
typedef struct sweep_plan {
    mount_test test;
    int nfreq;
    double freq_hz[SWEEP_MAX_FREQ]; /* in the order stepped */
    int nbias, nosc, namp, nforce;
    double bias_a[SWEEP_MAX_AXIS];  /* outer axis */
    double osc_a[SWEEP_MAX_AXIS];   /* middle axis (actuator, plunger) */
    double amp_mm[SWEEP_MAX_AXIS];  /* inner axis (stiffness, tuning) */
    double force_n[SWEEP_MAX_AXIS]; /* inner axis (transmissibility), N */
} sweep_plan;

/* Fill f[0..n) from..to, log (geometric) or linear spacing, end points
 * exact.  n == 1 gives from.  ML_ERANGE for n outside 1..SWEEP_MAX_FREQ,
 * log with a non-positive end. */
ml_status sweep_freq_spacing(double from, double to, int n, int log_spacing, double *f, ml_err *e);

/* Runs a plan makes: max(nbias,1) * max(nosc,1) * max(n_inner,1), the inner
 * axis being the forces for transmissibility, the amplitudes otherwise. */
int sweep_plan_runs(const sweep_plan *p);

typedef enum sweep_op_kind {
    SWEEP_OP_SET,    /* settings = op.set (the whole settings after the line) */
    SWEEP_OP_SWEEP,  /* run op.plan */
    SWEEP_OP_WAIT,   /* op.seconds of host time, set-points held */
    SWEEP_OP_NOTE,   /* record op.text */
    SWEEP_OP_STREAM, /* after the settle time, record op.seconds of samples at the
                           present set-points: one run of one step (analysed when
                           freq_hz > 0) */
    SWEEP_OP_TARE,   /* the rig zeroes its force and displacement offsets */
    SWEEP_OP_SAFE,   /* excitation off, coil to zero current (the script's `safe`) */
    SWEEP_OP_KIND_COUNT
} sweep_op_kind;

typedef struct sweep_op {
    sweep_op_kind kind;
    int line;                  /* 1-based source line, for messages */
    sweep_settings set;        /* SET: the settings from this line on */
    sweep_plan plan;           /* SWEEP */
    double seconds;            /* WAIT, STREAM */
    char text[SWEEP_TEXT_LEN]; /* NOTE */
} sweep_op;

/* A program: owned ops (sweep_program_free releases them). */
typedef struct sweep_program {
    size_t nops, cap;
    sweep_op *ops;
    char name[64];   /* the script's name, for messages */
    int rest_at_end; /* 1: when it ends, excitation off, coil to zero, stream
                                   off (a script); 0: leave the set-points (a console line) */
} sweep_program;

/* Append a copy of op; ML_ENOMEM on failure. */
ml_status sweep_program_add(sweep_program *p, const sweep_op *op, ml_err *e);
void sweep_program_free(sweep_program *p);
/* Steps (recorded windows) the program will take. */
int sweep_program_steps(const sweep_program *p);
/* Seconds the program is expected to take from the start (acks not counted). */
double sweep_program_duration(const sweep_program *p, const sweep_settings *start);

/* ---- the engine ------------------------------------------------------- */

/* Rig commands the engine asks for. */
typedef enum sweep_cmd_kind {
    SWEEP_CMD_TEST,       /* value = (double)mount_test */
    SWEEP_CMD_BIAS,       /* A */
    SWEEP_CMD_OSC,        /* A */
    SWEEP_CMD_AMP,        /* mm */
    SWEEP_CMD_FREQ,       /* Hz (0: excitation off) */
    SWEEP_CMD_CONTROLLER, /* text = H(s), "" removes it */
    SWEEP_CMD_STREAM,     /* value 1 on, 0 off */
    SWEEP_CMD_TARE,       /* zero the force and displacement offsets */
    SWEEP_CMD_SAFE,       /* drive off now: bias, oscillation, shaker to 0 */
    SWEEP_CMD_FORCE,      /* N: engine-force amplitude (transmissibility) */
    SWEEP_CMD_ADAPT,      /* value = tau s (0: off), aux[0] = the frequency Hz, aux[1] = skew deg */
    SWEEP_CMD_KIND_COUNT
} sweep_cmd_kind;

const char *sweep_cmd_name(sweep_cmd_kind k);

typedef enum sweep_action_kind {
    SWEEP_ACT_SEND,      /* send cmd to the rig, then sweep_on_ack(seq) */
    SWEEP_ACT_RUN_BEGIN, /* a run begins: run_no, sp (the run's set-points) */
    SWEEP_ACT_STEP,      /* a step's window is complete: run_no, step_no, sp, t0..t1;
                              the samples were those sweep_on_sample flagged in-window */
    SWEEP_ACT_RUN_END,   /* run_no ended */
    SWEEP_ACT_EVENT,     /* something to record: level, text (limit trips, holds, stops) */
    SWEEP_ACT_NOTE,      /* an operator's note: text */
    SWEEP_ACT_FINISHED,  /* the program ended; sweep_status says how */
    SWEEP_ACT_KIND_COUNT
} sweep_action_kind;

typedef enum sweep_level { SWEEP_INFO, SWEEP_WARN, SWEEP_ALARM } sweep_level;
const char *sweep_level_name(sweep_level l);

/* What an EVENT is about, for the record (the text is for people). */
typedef enum sweep_event_kind {
    SWEEP_EV_INFO, /* holds, resumes, retakes, a program that failed */
    SWEEP_EV_LIMIT /* an abort limit of the program tripped (warn, hold or stop) */
} sweep_event_kind;

typedef struct sweep_cmd {
    sweep_cmd_kind kind;
    double value;
    double aux[3]; /* ADAPT: the frequency it adapts at (Hz), the skew (deg) and
                                  the test it runs in ((double)mount_test) */
    char text[SWEEP_CTRL_LEN];
} sweep_cmd;

typedef struct sweep_action {
    sweep_action_kind kind;
    int line;                  /* the program line that caused it (0: none) */
    sweep_cmd cmd;             /* SEND */
    uint32_t seq;              /* SEND: pass back to sweep_on_ack */
    int run_no, step_no;       /* RUN_BEGIN, STEP, RUN_END; numbered from 1 */
    sweep_setpoints sp;        /* RUN_BEGIN, STEP */
    double t0, t1;             /* STEP: window, rig time, s (t1 exclusive) */
    sweep_level level;         /* EVENT */
    sweep_event_kind event;    /* EVENT */
    char text[SWEEP_TEXT_LEN]; /* EVENT, NOTE */
} sweep_action;

typedef enum sweep_state {
    SWEEP_IDLE,      /* no program */
    SWEEP_CONFIG,    /* commands sent, waiting for their acks */
    SWEEP_SETTLE,    /* set-points in effect, discarding the transient */
    SWEEP_RECORD,    /* recording a step's window */
    SWEEP_WAITING,   /* a wait op */
    SWEEP_HELD,      /* held by the operator or a limit */
    SWEEP_FINISHING, /* rig being returned to rest, waiting for acks */
    SWEEP_DONE,      /* finished; sweep_status tells how */
    SWEEP_STATE_COUNT
} sweep_state;

const char *sweep_state_name(sweep_state s);

typedef struct sweep_config {
    sweep_interlock interlock;
    sweep_settings start; /* the settings when the program starts */
    double ack_timeout_s; /* host seconds an ack may take (default 2) */
    double stall_s;       /* host seconds without a sample while stepping (default 3) */
} sweep_config;

/* Defaults: the interlock table, settings at rest, 2 s, 3 s. */
sweep_config sweep_config_default(void);

typedef struct sweep sweep;

typedef struct sweep_sample {
    double t;         /* rig time, s */
    double current_a; /* A */
    double disp_mm;   /* mm */
    double force_n;   /* N */
    double fe_n;      /* engine force F_e, N (the rig's F_e channel; NAN without one) */
} sweep_sample;

/* Progress for the screen and stderr. */
typedef struct sweep_progress {
    sweep_state state;
    int line;            /* program line being executed (0: none) */
    size_t op, nops;     /* op index, count */
    int run_no, step_no; /* last begun, from 1 (0: none yet) */
    int steps_done, steps_total;
    double step_freq_hz; /* the step being taken */
    double fraction;     /* 0..1 of the expected duration */
    double remaining_s;  /* expected seconds left (settle + windows + waits) */
    sweep_settings now;  /* settings in effect */
} sweep_progress;

/* A new idle engine; cfg copied.  NULL + ML_ENOMEM. */
sweep *sweep_new(const sweep_config *cfg, ml_err *e);
void sweep_free(sweep *sw);

/* Start a program (copied; the caller keeps prog) at host time now_s.  The
 * engine first switches the stream on.  ML_EINVAL if a program is running
 * (sweep_finished() false) or prog is empty.  The program is trusted: check
 * it with core/script (interlocks) before. */
ml_status sweep_start(sweep *sw, const sweep_program *prog, double now_s, ml_err *e);

/* A sample from the rig.  Returns SWEEP_IN_WINDOW when the sample belongs
 * to the window of the step being recorded (the shell keeps it for the
 * step), SWEEP_IN_FIRST for the first sample of a window (discard anything
 * kept before: a held step restarts), else 0.  Checks the abort limits on
 * every sample while a program runs. */
#define SWEEP_IN_WINDOW 1
#define SWEEP_IN_FIRST 2
int sweep_on_sample(sweep *sw, const sweep_sample *s);

/* The rig acknowledged (ok = 1) or refused (ok = 0: the program stops with
 * ML_EPROTO, coil zeroed) command seq, at host time now_s.  t_effect is the
 * rig time of the first sample taken with the command in effect (NAN when
 * unknown: then the first sample after the last ack counts); the settle time
 * runs from the latest t_effect of a step's commands. */
void sweep_on_ack(sweep *sw, uint32_t seq, int ok, double t_effect, double now_s);

/* Time passes (host monotonic clock, s): waits end, ack timeouts
 * (ML_ETIMEOUT) and stalls (no sample for stall_s while stepping: ML_ELINK)
 * stop the program, and so does a step (settle and window, measured on the
 * rig's sample times) not complete within sweep_step_bound_s of host time
 * since it began settling (ML_ETIMEOUT): samples that keep coming with time
 * stamps that hardly advance cannot hold a window open for ever. */
void sweep_on_tick(sweep *sw, double now_s);

/* The host seconds a step may take: 2 x (settle_s + window_s) + stall_s
 * (twice the rig-time it needs, plus the stall allowance for a loaded
 * machine).  A retake or a resume starts the bound afresh. */
double sweep_step_bound_s(double settle_s, double window_s, double stall_s);

/* Operator commands.  stop: the program ends (ML_ECANCEL), excitation off,
 * the coil kept at its bias; hold: excitation off, the step in progress
 * restarts on resume; fail: the shell saw the link die or the store fail
 * (status and msg kept; the rig is still asked to go to rest). */
void sweep_stop(sweep *sw, double now_s);
void sweep_hold(sweep *sw, double now_s);
void sweep_resume(sweep *sw, double now_s);
void sweep_fail(sweep *sw, ml_status st, const char *msg, double now_s);

/* The samples of the step being taken are not to be trusted (the rig
 * skipped samples, the link lost some): the step goes back to its settle
 * and records a fresh window (the next in-window sample is SWEEP_IN_FIRST),
 * with an event naming why.  At most SWEEP_MAX_RETAKES per step; after that
 * the window is kept as it is (and the event says so).  No effect outside
 * a step. */
#define SWEEP_MAX_RETAKES 3
void sweep_retake_step(sweep *sw, const char *why, double now_s);

/* The rig lost its state (a reconnect: its HELLO puts it in its safe
 * state): the next program tells it every set-point again. */
void sweep_rig_reset(sweep *sw);

/* Number the runs begun from now on after last (runs continue from one
 * program to the next, from 1 at sweep_new): a session continued from the
 * store (app/shell's appended runs, after its last run), or 0 for a fresh
 * session.  ML_EINVAL while a program runs or for last < 0. */
ml_status sweep_set_run_no(sweep *sw, int last, ml_err *e);

/* Pop the oldest queued action into *out; 1 if there was one.  Drain after
 * every call above. */
int sweep_next_action(sweep *sw, sweep_action *out);

sweep_state sweep_get_state(const sweep *sw);
/* 1 once a started program has ended (DONE), or when none was started. */
int sweep_finished(const sweep *sw);
/* How the program ended: ML_OK, or the failure with its message in *e. */
ml_status sweep_status(const sweep *sw, ml_err *e);
void sweep_get_progress(const sweep *sw, sweep_progress *out);

#endif
