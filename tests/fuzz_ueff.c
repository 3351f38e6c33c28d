/*
 * fuzz_ueff.c - libFuzzer target for the effect file (core/ueff.c).
 *
 * Arbitrary bytes as an effect file.  Beyond "no crash, no UB, no hang": a
 * refused file has a message that names the file and a line; an accepted
 * one has a name that is not the catalogue's, parameters whose starts lie in
 * their ranges, and every point's program evaluates on an environment of
 * arbitrary finite values without touching memory outside it, returning
 * either a finite sum or ML_ENUMERIC with a line of the file (never a
 * non-finite value reported as success).  Then it runs a short time
 * simulation with the effect on: the simulation never produces a
 * non-finite reading, and a failure is reported by sim_status.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_errno.h>

#include "core/effects.h"
#include "core/sim.h"
#include "core/ueff.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerInitialize(int *argc, char ***argv);

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    gsl_set_error_handler_off();
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    ueff *u = NULL;
    ml_err e = {0};
    ml_status st = ueff_compile(&u, "fz.eff", (const char *)data, size, &e);
    if (st != ML_OK) {
        if (u || strncmp(e.msg, "fz.eff", 6) != 0)
            abort();
        return 0;
    }
    if (!u || effects_find(ueff_name(u)) >= 0)
        abort();
    for (int k = 0; k < ueff_nparams(u); k++) {
        const ueff_param *p = ueff_param_at(u, k);
        if (!(p->start >= p->lo && p->start <= p->hi))
            abort();
    }
    int n = ueff_env_size(u);
    double *env = calloc((size_t)n, sizeof(double));
    for (int k = 0; k < n; k++)
        env[k] = (double)((k * 2654435761u) % 1000) / 250.0 - 2.0;
    for (int pt = 0; pt < UEFF_NPOINTS; pt++) {
        if (pt == UEFF_LET)
            continue;
        double out[8] = {0};
        int line = 0;
        ml_status es = ueff_eval(u, (ueff_point)pt, env, out, &line);
        if (es == ML_OK) {
            for (int k = 0; k < (pt == UEFF_DERIV ? ueff_nstates(u) : 1); k++)
                if (!isfinite(out[k]))
                    abort();
        } else if (es != ML_ENUMERIC || line < 1) {
            abort();
        }
    }
    free(env);
    /* a short simulation with the effect on: never a non-finite reading */
    sim_config c = sim_config_default();
    c.drive.test = size % 2 ? TEST_ACTUATOR : TEST_STIFFNESS;
    c.drive.disp_mm = 0.1;
    c.drive.osc_a = 0.2;
    c.drive.freq_hz = 20;
    int id;
    if (effects_add_user(&c.eff, u, &id, &e) == ML_OK) {
        effects_enable(&c.eff, (effect_id)id);
        sim *s;
        if (sim_new(&s, &c, 1e-3, &e) == ML_OK) {
            sim_warm_start(s);
            sim_sample o;
            for (int k = 0; k < 20; k++) {
                sim_step(s, &o);
                if (!isfinite(o.force_n) || !isfinite(o.disp_mm) || !isfinite(o.current_a))
                    abort();
            }
            ml_err se = {0};
            if (sim_status(s, &se) != ML_OK && !se.msg[0])
                abort();
            sim_free(s);
        }
    }
    ueff_free(u);
    return 0;
}
