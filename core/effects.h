/*
 * effects.h - the catalogue of physical effects (docs/effects.md).
 *
 * One table, effects_table[], names every effect the nominal model leaves
 * out, with its parameters (names and units exactly as effects.md spells
 * them), defaults, plausible bounds (what the diagnosis fits within and the
 * tests draw from), whether the effect is linear (closed form in the
 * frequency domain) or needs the nonlinear time simulation, and in which
 * tests it shows.  The model (mount.c, sim.c), the virtual rig (--effect),
 * the diagnosis and docs/model.md all read this table; adding an effect is
 * one row here plus its terms in mount.c (if linear) and sim.c.
 *
 * Two effects are not a response to the drive at all: stiffness_drift
 * changes K_r with the session clock, interference adds a fixed-frequency
 * line to the force channel.  Both are `clocked`; interference lives in the
 * samples (the diagnosis finds it in the sine fits' residuals), never in a
 * transfer function.
 *
 * An effect_set says which effects are switched on and with what values; it
 * is a plain value type (copy it freely).
 */
#ifndef ML_EFFECTS_H
#define ML_EFFECTS_H

#include "core/ml_err.h"

typedef enum effect_id {
    EFF_SQUARE_LAW,
    EFF_CORE_SATURATION,
    EFF_MAGNETIC_STIFFNESS,
    EFF_EDDY_LAG,
    EFF_BOTTOM_OUT,
    EFF_TURBULENT_TRACK,
    EFF_RUBBER_VISCOELASTIC,
    EFF_FIXTURE_COMPLIANCE,
    EFF_SENSOR_DELAY,
    EFF_COULOMB_FRICTION,
    EFF_STIFFNESS_DRIFT,
    EFF_INTERFERENCE,
    EFF_COUNT
} effect_id;

#define EFFECT_MAX_PARAMS 4

/* Effects a person writes (core/ueff.h) take the ids after the catalogue's:
 * EFF_COUNT .. EFF_ALL-1, one slot per file registered on an effect_set. */
#define EFF_USER_MAX 4
#define EFF_ALL (EFF_COUNT + EFF_USER_MAX)

/* Which tests an effect can show in (bit per test), see mount_test. */
#define EFF_SHOWS_STIFFNESS (1u << 0)
#define EFF_SHOWS_ACTUATOR (1u << 1)
#define EFF_SHOWS_TUNING (1u << 2)
#define EFF_SHOWS_PLUNGER (1u << 3)
#define EFF_SHOWS_ALL 0xFu

typedef struct effect_param_desc {
    const char *name; /* "tau_e" */
    const char *unit; /* "s" */
    double def;       /* default value when switched on without a value */
    double lo, hi;    /* plausible physical range (fit bounds) */
    int log_scale;    /* 1: fit and draw in log10 (spans decades) */
} effect_param_desc;

typedef struct effect_desc {
    const char *name; /* "eddy_lag", as effects.md spells it */
    int nparams;
    effect_param_desc p[EFFECT_MAX_PARAMS];
    int closed_form;       /* 1: the fundamental has a closed form in mount.c (given the
                              drive amplitude); 0: it needs the time simulation */
    int amp_dependent;     /* 1: the fundamental changes with drive amplitude */
    int harmonics;         /* 1: it makes harmonics (only the time simulation shows them) */
    int clocked;           /* 1: it depends on the session clock (raw CSV t_s), not only on
                              the set-point: stiffness_drift (per step), interference (per sample) */
    unsigned shows;        /* EFF_SHOWS_* bits */
    const char *changes;   /* what it changes, one line */
    const char *signature; /* where it shows, one line */
} effect_desc;

extern const effect_desc effects_table[EFF_COUNT];

struct ueff;

typedef struct effect_set {
    unsigned on;                           /* bit i: effect i switched on (i < EFF_ALL) */
    double v[EFF_ALL][EFFECT_MAX_PARAMS];  /* parameter values, units of the table */
    const struct ueff *user[EFF_USER_MAX]; /* written effects in slots EFF_COUNT+j (borrowed:
                                                  the owner of the ueff keeps it alive) */
} effect_set;

/* No effect switched on; every value at its default. */
effect_set effects_none(void);

/* Index of the catalogue effect named name, or -1. */
int effects_find(const char *name);

/* Index of the effect named name in s: the catalogue's, or a written one
 * registered on s; -1 if neither. */
int effects_find_in(const effect_set *s, const char *name);

/* Whether id names an effect in s (every catalogue id; a user id with a
 * file registered in its slot). */
int effects_exists(const effect_set *s, int id);

/* The description of effect id in s: the catalogue's row, or the one a
 * written effect's file declares (core/ueff.h).  NULL if none is there. */
const effect_desc *effects_desc(const effect_set *s, int id);

/* Register the written effect u on s (switched off, its parameters at
 * their starting values) and return its id in *id.  The same file again
 * returns its slot; another file with the same name is refused
 * (ML_EINVAL), as is a fifth file (EFF_USER_MAX). */
ml_status effects_add_user(effect_set *s, const struct ueff *u, int *id, ml_err *e);

/* The written effect in slot id, or NULL. */
const struct ueff *effects_user(const effect_set *s, int id);

/* Bits of the written effects switched on in s. */
static inline unsigned effects_user_on(const effect_set *s) { return s->on & ~((1u << EFF_COUNT) - 1u); }

/* Index of parameter pname within effect id, or -1. */
int effects_find_param(effect_id id, const char *pname);

static inline int effects_is_on(const effect_set *s, effect_id id) { return (s->on >> id) & 1u; }

/* Switch on id with its defaults (values already set are kept). */
void effects_enable(effect_set *s, effect_id id);

/* Parse one --effect argument, "NAME[:PARAM=VALUE[,PARAM=VALUE]]", into *s
 * (switching NAME on; unnamed parameters keep their defaults).  NAME may be
 * a written effect registered on s.  Unknown effect or parameter, a bad or
 * non-finite number, or a value outside the table's bounds is refused with
 * a message naming it; *s is unchanged then. */
ml_status effects_parse(effect_set *s, const char *spec, ml_err *e);

/* Write s as "name:p=v,p=v;name:..." (the form effects_parse reads, one
 * effect per ';').  Returns the length written (snprintf semantics). */
int effects_format(const effect_set *s, char *buf, int len);

/* Parse effects_format's output back (empty string = none).  Written
 * effects registered on *s stay registered (and may be named in text);
 * every effect is switched off first. */
ml_status effects_parse_list(effect_set *s, const char *text, ml_err *e);

#endif
