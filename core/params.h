/*
 * params.h - the mount's physical parameters: one table, one source of truth.
 *
 * Every symbol of docs/physics.md lives in struct mount_params, in
 * the project's units (N, mm, s, A; mass in N*s^2/mm, so 1 kg = 1e-3;
 * pressure N/mm^2; flow mm^3/s; compliance mm^5/N).  The descriptor table
 * params_table[] gives each field its name (exactly as physics.md spells it),
 * unit, nominal value, plausible bounds for fitting and its provenance; the
 * model, the virtual rig, the fitters, the CLI (--params FILE) and the docs
 * all read that table and nothing else.
 */
#ifndef ML_PARAMS_H
#define ML_PARAMS_H

#include <stddef.h>

#include "core/ml_err.h"

typedef struct mount_params {
    double K_r;      /* rubber stiffness, N/mm */
    double B_r;      /* rubber damping, N*s/mm */
    double A_r;      /* effective pumping area of the rubber, mm^2 */
    double C1;       /* pumping-chamber compliance, mm^5/N */
    double C2;       /* compensation-chamber compliance, mm^5/N */
    double I_i;      /* inertia-track fluid inertia, N*s^2/mm^5 */
    double R_i;      /* inertia-track resistance, N*s/mm^5 */
    double A_s;      /* plunger pumping area, mm^2 */
    double m_s;      /* plunger mass in the mount, N*s^2/mm (0.261 kg) */
    double m_s_bare; /* bare solenoid plunger mass (ch. 3 scale), N*s^2/mm (0.2 kg) */
    double k_s;      /* plunger spring/seal stiffness, N/mm */
    double b_s;      /* plunger damping, N*s/mm */
    double G_s;      /* linearised solenoid gain at 1 A bias, N/A */
    double M_e;      /* engine share on this mount, N*s^2/mm (transmissibility only) */
} mount_params;

enum { PARAM_COUNT = 14 };

typedef struct param_desc {
    const char *name;   /* as physics.md spells it: "K_r", "C1" */
    size_t offset;      /* offsetof(mount_params, field) */
    const char *unit;   /* "N/mm" */
    double nominal;     /* physics.md's value, in project units */
    double lo, hi;      /* plausible physical bounds for fitting */
    const char *source; /* provenance: "Table 2-1" */
    const char *what;   /* one-line meaning */
} param_desc;

extern const param_desc params_table[PARAM_COUNT];

/* The nominal parameter set of physics.md (M_e = 100 kg). */
mount_params params_nominal(void);

/* Index of the parameter named name in params_table, or -1. */
int params_find(const char *name);

/* Read/write field i (an index into params_table) of p. */
double params_get(const mount_params *p, int i);
void params_set(mount_params *p, int i, double v);

/* Parse "name = value" lines (one per line, '#' comments, blank lines
 * allowed) into *p, on top of what *p holds.  Unknown names, bad or
 * non-finite numbers and values outside [lo, hi] are refused with
 * ML_EPARSE / ML_ENOTFOUND / ML_ERANGE and a message naming the line
 * ("line 3: unknown parameter 'Kr'").  *p is unchanged on failure.
 * `what` names the source in messages (a file name). */
ml_status params_parse(mount_params *p, const char *text, const char *what, ml_err *e);

/* Check every field is finite and within its bounds; names the first that
 * is not. */
ml_status params_check(const mount_params *p, ml_err *e);

/* Parse a finite double occupying all of s (leading/trailing blanks allowed).
 * Returns 0 on success, -1 otherwise.  The project's one number parser:
 * strtod with the end pointer and isfinite checked. */
int params_parse_double(const char *s, double *out);

#endif
