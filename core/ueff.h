/*
 * ueff.h - effects a person writes: the effect file, compiled to a flat program.
 *
 * The catalogue (effects.h) names what the project's authors foresaw.  When
 * the diagnosis says `unexplained`, the person who reads the residual and
 * thinks of a mechanism writes it down in an effect file (docs/effects.md,
 * "Effects a person writes"), and the workflow tests it like any effect of
 * the catalogue: the model, the time simulation, the predictor and the
 * diagnosis all run it, with no C to edit and nothing to rebuild.
 *
 * A file, one declaration a line ('#' starts a comment):
 *
 *     effect dahl_rubber                       # its name, not a catalogue name
 *     param k_h N/mm range 1 1000 start 10 log # unit, physical range, start; log: fit in log10
 *     param F_h N    range 0.01 5 start 0.2 log
 *     state z N start 0                        # an extra state, its unit and value at rest
 *     d z/dt = k_h*(v_e - abs(v_e)*z/F_h)      # its differential equation
 *     rubber += z                              # a term added at a point of the equations
 *
 * Points (what a term adds to; physics.md's equations, units N, mm, s, A):
 *     rubber       the rubber's force, so F_T (N)
 *     coupling     replaces the rigid link between shaker table and the
 *                  mount's top by this force (N), a function of x_t - x_e:
 *                  x_e becomes the state of a massless top (as with
 *                  fixture_compliance); one per model
 *     plunger      the force on the plunger, its reaction in F_T (N)
 *     track        the pressure drop along the inertia track (N/mm^2)
 *     chamber      a flow into the pumping chamber (mm^3/s)
 *     force, displacement, current
 *                  what that sensor channel reads (N, mm, A)
 * `let NAME = EXPR` names a subexpression for the lines after it.
 *
 * Expressions: numbers, + - * / ^ (right-associative), unary -, ( ), and
 * abs sign sqrt exp log sin cos tan tanh atan sinh cosh (one argument),
 * min max pow atan2 (two).  Names: the signals x_e v_e x_t v_t x_s v_s q
 * p1 p2 i i_bias t F_T, the nominal parameters by their params.h names,
 * and the file's own parameters, states and lets.  F_T (what the load cell
 * sees after every term) may be used only in state equations and sensor
 * lines.
 *
 * A compiled effect is immutable and may be shared between threads; an
 * effect_set refers to it by pointer (the owner keeps it alive while any
 * set uses it).  Evaluation is a stack machine over one flat array of
 * doubles (ueff_env), a few nanoseconds an operation.
 *
 * Errors: ueff_compile refuses a file with a message "FILE:LINE:COL:
 * expected X" (ML_EPARSE), an unknown name (ML_ENOTFOUND), a range that
 * excludes its start (ML_ERANGE); at run time a division by zero or a
 * non-finite value is reported with the term that made it (ueff_eval).
 */
#ifndef ML_UEFF_H
#define ML_UEFF_H

#include <stddef.h>

#include "core/ml_err.h"

#define UEFF_MAX_PARAMS 4 /* = EFFECT_MAX_PARAMS */
#define UEFF_MAX_STATES 4
#define UEFF_MAX_TERMS 16
#define UEFF_NAME 32
#define UEFF_TEXT_MAX 16384 /* bytes of a file */

/* Points a term adds to. */
typedef enum ueff_point {
    UEFF_RUBBER,
    UEFF_COUPLING,
    UEFF_PLUNGER,
    UEFF_TRACK,
    UEFF_CHAMBER,
    UEFF_FORCE,
    UEFF_DISPLACEMENT,
    UEFF_CURRENT,
    UEFF_DERIV, /* a state's d/dt (the term's `state` says which) */
    UEFF_LET,   /* a named subexpression */
    UEFF_NPOINTS
} ueff_point;

/* Signals: the first slots of the environment, filled by the simulation. */
typedef enum ueff_signal {
    UEFF_X_E,
    UEFF_V_E,
    UEFF_X_T,
    UEFF_V_T,
    UEFF_X_S,
    UEFF_V_S,
    UEFF_Q,
    UEFF_P1,
    UEFF_P2,
    UEFF_I,
    UEFF_I_BIAS,
    UEFF_T,
    UEFF_F_T,
    UEFF_NSIGNALS
} ueff_signal;

/* Environment layout: signals, then the nominal parameters (params_table
 * order), then the file's parameters, states and lets. */
#define UEFF_ENV_PARAMS UEFF_NSIGNALS

typedef struct ueff_param {
    char name[UEFF_NAME], unit[UEFF_NAME];
    double lo, hi, start;
    int log_scale;
} ueff_param;

typedef struct ueff_state {
    char name[UEFF_NAME], unit[UEFF_NAME];
    double start;
} ueff_state;

typedef struct ueff ueff;

/* Compile the effect file text (len bytes) read from `file` (the name used
 * in messages).  *out is NULL on error. */
ml_status ueff_compile(ueff **out, const char *file, const char *text, size_t len, ml_err *e);
void ueff_free(ueff *u);

const char *ueff_name(const ueff *u);
const char *ueff_file(const ueff *u); /* as given to ueff_compile */
const char *ueff_text(const ueff *u); /* the source, NUL-terminated (what --adopt stores) */
int ueff_nparams(const ueff *u);
const ueff_param *ueff_param_at(const ueff *u, int k);
int ueff_nstates(const ueff *u);
const ueff_state *ueff_state_at(const ueff *u, int k);
/* Bit per ueff_point the file adds a term at. */
unsigned ueff_points(const ueff *u);
/* Whether any term of point pt (or a let it reads) reads signal s. */
int ueff_reads(const ueff *u, ueff_point pt, ueff_signal s);
/* The number of doubles ueff_eval's env must hold. */
int ueff_env_size(const ueff *u);
/* Slots of the file's parameter k and state k in env. */
int ueff_param_slot(const ueff *u, int k);
int ueff_state_slot(const ueff *u, int k);

/* Evaluate every term of point pt (lets first, as they are needed) on env
 * and return their sum in *out (for UEFF_DERIV: out[k] for state k).
 * Returns ML_OK, or ML_ENUMERIC with *bad_line set to the file line of the
 * term whose value is not finite or that divided by zero (*out then 0). */
ml_status ueff_eval(const ueff *u, ueff_point pt, double *env, double *out, int *bad_line);

/* The effect as the catalogue describes its rows (effects.h): name,
 * parameters with unit, range and start (as `def`), closed_form 0,
 * harmonics 1, shows in every test. */
struct effect_desc;
const struct effect_desc *ueff_desc(const ueff *u);

/* The point's name in a file ("rubber"), and back (-1 if none). */
const char *ueff_point_name(ueff_point pt);
int ueff_point_find(const char *name);
const char *ueff_signal_name(ueff_signal s);

/* Instructions the program of point pt runs (its terms and every let), for
 * the benchmark's cost figure. */
int ueff_program_length(const ueff *u, ueff_point pt);

#endif
