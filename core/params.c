/*
 * params.c - the parameter table of physics.md and its text form.
 */
#include "core/params.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define KG 1e-3 /* 1 kg in N*s^2/mm */
#define P(f) offsetof(mount_params, f)

/* clang-format off */
const param_desc params_table[PARAM_COUNT] = {
    {"K_r", P(K_r), "N/mm", 180, 20, 2000, "Table 2-1", "rubber stiffness"},
    {"B_r", P(B_r), "N*s/mm", 0.19, 1e-3, 5, "Table 2-1", "rubber damping"},
    {"A_r", P(A_r), "mm^2", 3650, 500, 2e4, "Table 2-1", "effective pumping area"},
    {"C1", P(C1), "mm^5/N", 2.39e5, 1e4, 5e6, "Table 2-1", "pumping-chamber compliance"},
    {"C2", P(C2), "mm^5/N", 2.03e7, 1e6, 5e8, "Table 2-1", "compensation-chamber compliance"},
    {"I_i", P(I_i), "N*s^2/mm^5", 3.2e-10, 1e-11, 1e-8, "Table 2-1", "inertia-track fluid inertia"},
    {"R_i", P(R_i), "N*s/mm^5", 2.9e-8, 1e-10, 1e-6, "Table 2-1", "inertia-track resistance"},
    {"A_s", P(A_s), "mm^2", 2897, 100, 1e4, "Table 4-1", "plunger pumping area"},
    {"m_s", P(m_s), "N*s^2/mm", 0.261 * KG, 0.01 * KG, 2 * KG, "Table 4-1 (0.261 kg, in the mount)",
     "plunger mass"},
    {"m_s_bare", P(m_s_bare), "N*s^2/mm", 0.2 * KG, 0.01 * KG, 2 * KG,
     "ch. 3 scale, eq. 3.20 (0.2 kg, bare solenoid)", "bare plunger mass (plunger test)"},
    {"k_s", P(k_s), "N/mm", 5.9, 0.1, 100, "Table 4-1, ch. 3 dead weights", "plunger spring stiffness"},
    {"b_s", P(b_s), "N*s/mm", 0.03, 1e-4, 1, "Table 4-1 (= 30 N*s/m, eq. 3.21)", "plunger damping"},
    {"G_s", P(G_s), "N/A", 6.4, 0.1, 100, "eq. 3.21, identified at 1 A bias", "solenoid gain"},
    {"M_e", P(M_e), "N*s^2/mm", 100 * KG, 1 * KG, 1000 * KG, "a setting (100 kg)",
     "engine share on this mount"},
};
/* clang-format on */

mount_params params_nominal(void)
{
    mount_params p;
    for (int i = 0; i < PARAM_COUNT; i++)
        params_set(&p, i, params_table[i].nominal);
    return p;
}

int params_find(const char *name)
{
    for (int i = 0; i < PARAM_COUNT; i++)
        if (strcmp(params_table[i].name, name) == 0)
            return i;
    return -1;
}

double params_get(const mount_params *p, int i)
{
    double v;
    memcpy(&v, (const char *)p + params_table[i].offset, sizeof v);
    return v;
}

void params_set(mount_params *p, int i, double v) { memcpy((char *)p + params_table[i].offset, &v, sizeof v); }

int params_parse_double(const char *s, double *out)
{
    while (isspace((unsigned char)*s))
        s++;
    if (!*s)
        return -1;
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (end == s || errno == ERANGE || !isfinite(v))
        return -1;
    while (isspace((unsigned char)*end))
        end++;
    if (*end)
        return -1;
    *out = v;
    return 0;
}

ml_status params_check(const mount_params *p, ml_err *e)
{
    for (int i = 0; i < PARAM_COUNT; i++) {
        double v = params_get(p, i);
        const param_desc *d = &params_table[i];
        if (!isfinite(v) || v < d->lo || v > d->hi)
            return ml_err_set(e, ML_ERANGE, "parameter %s = %g %s is outside its physical range [%g, %g]", d->name,
                              v, d->unit, d->lo, d->hi);
    }
    return ML_OK;
}

ml_status params_parse(mount_params *p, const char *text, const char *what, ml_err *e)
{
    mount_params q = *p;
    int line = 0;
    const char *s = text;
    while (*s) {
        line++;
        const char *eol = strchr(s, '\n');
        size_t n = eol ? (size_t)(eol - s) : strlen(s);
        char buf[256];
        if (n >= sizeof buf)
            return ml_err_set(e, ML_EPARSE, "%s:%d: line too long", what, line);
        memcpy(buf, s, n);
        buf[n] = 0;
        s += n + (eol ? 1 : 0);
        char *hash = strchr(buf, '#');
        if (hash)
            *hash = 0;
        char *k = buf;
        while (isspace((unsigned char)*k))
            k++;
        if (!*k)
            continue;
        char *eq = strchr(k, '=');
        if (!eq)
            return ml_err_set(e, ML_EPARSE, "%s:%d: expected 'name = value'", what, line);
        *eq = 0;
        char *ke = eq;
        while (ke > k && isspace((unsigned char)ke[-1]))
            *--ke = 0;
        int i = params_find(k);
        if (i < 0)
            return ml_err_set(e, ML_ENOTFOUND, "%s:%d: unknown parameter '%s'", what, line, k);
        double v;
        if (params_parse_double(eq + 1, &v) != 0)
            return ml_err_set(e, ML_EPARSE, "%s:%d: %s: '%s' is not a finite number", what, line, k, eq + 1);
        const param_desc *d = &params_table[i];
        if (v < d->lo || v > d->hi)
            return ml_err_set(e, ML_ERANGE, "%s:%d: %s = %g is outside its physical range [%g, %g] %s", what, line,
                              k, v, d->lo, d->hi, d->unit);
        params_set(&q, i, v);
    }
    *p = q;
    return ML_OK;
}
