/*
 * effects.c - the effect catalogue of effects.md, as data.
 */
#include "core/effects.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/params.h"
#include "core/ueff.h"

/* clang-format off */
const effect_desc effects_table[EFF_COUNT] = {
    [EFF_SQUARE_LAW] = {"square_law", 1, {{"kappa", "N/A^2", 3.2, 0.5, 20, 0}}, 1, 0, 1, 0,
                        EFF_SHOWS_ACTUATOR | EFF_SHOWS_TUNING | EFF_SHOWS_PLUNGER,
                        "F_mag = -kappa*(i^2 - i_bias^2), eq. 3.12 unlinearised",
                        "actuator gain proportional to bias; 2nd harmonic of force"},
    [EFF_CORE_SATURATION] = {"core_saturation", 1, {{"i_sat", "A", 0.5, 0.05, 5, 1}}, 1, 1, 1, 0,
                             EFF_SHOWS_ACTUATOR | EFF_SHOWS_TUNING | EFF_SHOWS_PLUNGER,
                             "F_mag = -G_s*i_sat*tanh((i - i_bias)/i_sat)",
                             "gain falls with oscillation amplitude; 3rd harmonic"},
    [EFF_MAGNETIC_STIFFNESS] = {"magnetic_stiffness", 1, {{"k_mag", "N/mm", 1.0, 0.01, 20, 0}}, 1, 0, 0, 0,
                                EFF_SHOWS_ALL,
                                "F_mag gains +k_mag*(i_bias/1 A)^2*x_s, a negative stiffness",
                                "actuator resonance moves down with bias"},
    [EFF_EDDY_LAG] = {"eddy_lag", 1, {{"tau_e", "s", 1e-3, 1e-5, 2e-2, 1}}, 1, 0, 0, 0,
                      EFF_SHOWS_ACTUATOR | EFF_SHOWS_TUNING | EFF_SHOWS_PLUNGER,
                      "tau_e*dF/dt + F = F_mag; F acts on the plunger and in F_T",
                      "actuator phase lag and roll-off with frequency"},
    /* the plunger travels about 1.1 mm per mm of shaker in a stiffness test,
     * so the stop can show there too */
    [EFF_BOTTOM_OUT] = {"bottom_out", 1, {{"x_gap", "mm", 0.5, 0.02, 5, 1}}, 0, 1, 1, 0,
                        EFF_SHOWS_ALL,
                        "end stop 1000 N/mm*max(0, -x_gap - x_s) on the plunger, reaction in F_T",
                        "clipping, harmonics at large plunger travel"},
    [EFF_TURBULENT_TRACK] = {"turbulent_track", 1, {{"R_q", "N*s^2/mm^8", 1e-12, 1e-15, 1e-10, 1}}, 0, 1, 1, 0,
                             EFF_SHOWS_STIFFNESS | EFF_SHOWS_ACTUATOR | EFF_SHOWS_TUNING,
                             "I_i*dq/dt = p1 - p2 - R_i*q - R_q*q*|q|",
                             "stiffness peak and damping change with amplitude"},
    [EFF_RUBBER_VISCOELASTIC] = {"rubber_viscoelastic", 2,
                                 {{"k_m", "N/mm", 20, 0.5, 500, 1}, {"tau_m", "s", 5e-3, 2e-4, 0.2, 1}}, 1, 0, 0, 0, EFF_SHOWS_STIFFNESS | EFF_SHOWS_TUNING,
                                 "Maxwell element beside the rubber: df_m/dt = k_m*dx_e/dt - f_m/tau_m",
                                 "stiffness rises and damping bumps around 1/(2*pi*tau_m)"},
    [EFF_FIXTURE_COMPLIANCE] = {"fixture_compliance", 1, {{"k_f", "N/mm", 5000, 100, 1e6, 1}}, 1, 0, 0, 0,
                                EFF_SHOWS_STIFFNESS | EFF_SHOWS_ACTUATOR | EFF_SHOWS_TUNING,
                                "x_e = x_table - F_T/k_f; the displacement sensor reads x_table",
                                "measured stiffness low where the mount is stiff: K*k_f/(K + k_f)"},
    [EFF_SENSOR_DELAY] = {"sensor_delay", 1, {{"tau_d", "s", 5e-4, 1e-6, 1e-2, 1}}, 1, 0, 0, 0,
                          EFF_SHOWS_STIFFNESS | EFF_SHOWS_ACTUATOR | EFF_SHOWS_TUNING,
                          "F_measured(t) = F_T(t - tau_d)",
                          "phase error growing linearly with frequency, in every test"},
    /* the guide's dry friction on the plunger (tanh width 0.01 mm/s) */
    [EFF_COULOMB_FRICTION] = {"coulomb_friction", 1, {{"F_c", "N", 0.1, 0.005, 2, 1}}, 0, 1, 1, 0,
                              EFF_SHOWS_ALL,
                              "-F_c*tanh(v_s/0.01 mm/s) on the plunger, its reaction (+) in F_T",
                              "actuator gain low at small oscillation amplitude, odd harmonics"},
    /* signed: a warming rubber softens, an ageing one may stiffen */
    [EFF_STIFFNESS_DRIFT] = {"stiffness_drift", 1, {{"rate", "1/s", 1e-3, -1e-2, 1e-2, 0}}, 1, 0, 0, 1,
                             EFF_SHOWS_STIFFNESS | EFF_SHOWS_TUNING,
                             "K_r*(1 + rate*t), t the middle of the step's window on the session clock",
                             "residuals trend with recording order, not frequency"},
    [EFF_INTERFERENCE] = {"interference", 3,
                          {{"amp", "N", 0.1, 1e-3, 10, 1}, {"f_i", "Hz", 50, 1, 500, 0},
                           {"phase", "rad", 0, -M_PI, M_PI, 0}}, 1, 0, 0, 1,
                          EFF_SHOWS_STIFFNESS | EFF_SHOWS_ACTUATOR | EFF_SHOWS_TUNING,
                          "F_measured(t) += amp*sin(2*pi*f_i*t + phase), t the session clock",
                          "a line at one absolute frequency in every step's fit residual"},
};
/* clang-format on */

effect_set effects_none(void)
{
    effect_set s;
    memset(&s, 0, sizeof s);
    for (int i = 0; i < EFF_COUNT; i++)
        for (int k = 0; k < effects_table[i].nparams; k++)
            s.v[i][k] = effects_table[i].p[k].def;
    return s;
}

int effects_find(const char *name)
{
    for (int i = 0; i < EFF_COUNT; i++)
        if (strcmp(effects_table[i].name, name) == 0)
            return i;
    return -1;
}

int effects_find_param(effect_id id, const char *pname)
{
    for (int k = 0; k < effects_table[id].nparams; k++)
        if (strcmp(effects_table[id].p[k].name, pname) == 0)
            return k;
    return -1;
}

int effects_exists(const effect_set *s, int id)
{
    if (id >= 0 && id < EFF_COUNT)
        return 1;
    return id >= EFF_COUNT && id < EFF_ALL && s->user[id - EFF_COUNT] != NULL;
}

const struct ueff *effects_user(const effect_set *s, int id)
{
    return id >= EFF_COUNT && id < EFF_ALL ? s->user[id - EFF_COUNT] : NULL;
}

const effect_desc *effects_desc(const effect_set *s, int id)
{
    if (id >= 0 && id < EFF_COUNT)
        return &effects_table[id];
    const ueff *u = effects_user(s, id);
    return u ? ueff_desc(u) : NULL;
}

int effects_find_in(const effect_set *s, const char *name)
{
    int id = effects_find(name);
    if (id >= 0)
        return id;
    for (int j = 0; j < EFF_USER_MAX; j++)
        if (s->user[j] && !strcmp(ueff_name(s->user[j]), name))
            return EFF_COUNT + j;
    return -1;
}

ml_status effects_add_user(effect_set *s, const ueff *u, int *id, ml_err *e)
{
    int free_slot = -1;
    for (int j = 0; j < EFF_USER_MAX; j++) {
        if (s->user[j] == u) {
            *id = EFF_COUNT + j;
            return ML_OK;
        }
        if (s->user[j] && !strcmp(ueff_name(s->user[j]), ueff_name(u)))
            return ml_err_set(e, ML_EINVAL, "%s: an effect named '%s' is already in the model (from %s)",
                              ueff_file(u), ueff_name(u), ueff_file(s->user[j]));
        if (!s->user[j] && free_slot < 0)
            free_slot = j;
    }
    if (effects_find(ueff_name(u)) >= 0)
        return ml_err_set(e, ML_EINVAL, "%s: '%s' is an effect of the catalogue", ueff_file(u), ueff_name(u));
    if (free_slot < 0)
        return ml_err_set(e, ML_EINVAL, "%s: at most %d written effects in one model", ueff_file(u), EFF_USER_MAX);
    s->user[free_slot] = u;
    *id = EFF_COUNT + free_slot;
    s->on &= ~(1u << *id);
    for (int k = 0; k < ueff_nparams(u); k++)
        s->v[*id][k] = ueff_param_at(u, k)->start;
    return ML_OK;
}

void effects_enable(effect_set *s, effect_id id) { s->on |= 1u << id; }

ml_status effects_parse(effect_set *s, const char *spec, ml_err *e)
{
    char buf[256];
    if (strlen(spec) >= sizeof buf)
        return ml_err_set(e, ML_EINVAL, "effect '%.40s...': too long", spec);
    strcpy(buf, spec);
    char *colon = strchr(buf, ':');
    if (colon)
        *colon = 0;
    int id = effects_find_in(s, buf);
    if (id < 0) {
        char names[600] = "";
        for (int i = 0; i < EFF_ALL; i++) {
            if (!effects_exists(s, i))
                continue;
            strcat(names, i ? ", " : "");
            strcat(names, effects_desc(s, i)->name);
        }
        return ml_err_set(e, ML_ENOTFOUND, "unknown effect '%s' (known: %s)", buf, names);
    }
    effect_set t = *s;
    const effect_desc *d = effects_desc(s, id);
    if (colon && colon[1]) {
        char *save = NULL;
        for (char *kv = strtok_r(colon + 1, ",", &save); kv; kv = strtok_r(NULL, ",", &save)) {
            char *eq = strchr(kv, '=');
            if (!eq)
                return ml_err_set(e, ML_EPARSE, "effect %s: '%s' is not PARAM=VALUE", d->name, kv);
            *eq = 0;
            int k = -1;
            for (int j = 0; j < d->nparams; j++)
                if (!strcmp(d->p[j].name, kv))
                    k = j;
            if (k < 0)
                return ml_err_set(e, ML_ENOTFOUND, "effect %s has no parameter '%s'", d->name, kv);
            double v;
            if (params_parse_double(eq + 1, &v) != 0)
                return ml_err_set(e, ML_EPARSE, "effect %s: %s='%s' is not a finite number", d->name, kv, eq + 1);
            if (v < d->p[k].lo || v > d->p[k].hi)
                return ml_err_set(e, ML_ERANGE, "effect %s: %s=%g is outside its range [%g, %g] %s", d->name, kv,
                                  v, d->p[k].lo, d->p[k].hi, d->p[k].unit);
            t.v[id][k] = v;
        }
    }
    effects_enable(&t, (effect_id)id);
    *s = t;
    return ML_OK;
}

int effects_format(const effect_set *s, char *buf, int len)
{
    int n = 0;
    if (len > 0)
        buf[0] = 0;
    for (int i = 0; i < EFF_ALL; i++) {
        if (!effects_is_on(s, (effect_id)i) || !effects_exists(s, i))
            continue;
        const effect_desc *d = effects_desc(s, i);
        int w =
            snprintf(buf + (n < len ? n : len), n < len ? (size_t)(len - n) : 0, "%s%s:", n ? ";" : "", d->name);
        n += w;
        for (int k = 0; k < d->nparams; k++) {
            w = snprintf(buf + (n < len ? n : len), n < len ? (size_t)(len - n) : 0, "%s%s=%.17g", k ? "," : "",
                         d->p[k].name, s->v[i][k]);
            n += w;
        }
    }
    return n;
}

ml_status effects_parse_list(effect_set *s, const char *text, ml_err *e)
{
    effect_set t = effects_none();
    for (int j = 0; j < EFF_USER_MAX; j++)
        if (s->user[j]) {
            int id;
            effects_add_user(&t, s->user[j], &id, NULL);
        }
    char buf[1024];
    if (strlen(text) >= sizeof buf)
        return ml_err_set(e, ML_EINVAL, "effect list too long");
    strcpy(buf, text);
    char *save = NULL;
    for (char *one = strtok_r(buf, ";", &save); one; one = strtok_r(NULL, ";", &save)) {
        ml_status st = effects_parse(&t, one, e);
        if (st != ML_OK)
            return st;
    }
    *s = t;
    return ML_OK;
}
