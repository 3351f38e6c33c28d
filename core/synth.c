/*
 * synth.c - synthetic sessions from the time simulation, with sensor noise.
 *
 * One simulation per step, warm-started at the step's linearised steady
 * state: a step of a real sweep starts after the rig's settling time, and
 * the file holds only the steady-state window (raw-csv.md), so nothing of
 * the previous step should leak in.  With a nonlinear effect on, the warm
 * start is only close, and SETTLE_S of simulated time passes first (e^-22
 * of the slowest mode, the track's at 45 1/s, whose start error is itself a
 * fraction of the signal).
 */
#include "core/synth.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/rng.h"
#include "core/sim.h"

#define SIM_RATE 10000.0 /* internal output rate, Hz */
#define SETTLE_S 0.5
#define SETTLE_ENGINE_S 8.0 /* the engine mass's mode decays in ~1 s (Q ~ 20 at 100 kg) */

synth_plan synth_plan_default(void)
{
    synth_plan p;
    memset(&p, 0, sizeof p);
    static const double amps[3] = {0.05, 0.25, 0.5}, bias[3] = {0.5, 1.0, 1.5}, osc[2] = {0.2, 0.4};
    for (int i = 0; i < 3; i++)
        p.runs[p.nruns++] = (synth_run){TEST_STIFFNESS, 1.0, 0, amps[i]};
    for (int b = 0; b < 3; b++)
        for (int o = 0; o < 2; o++)
            p.runs[p.nruns++] = (synth_run){TEST_ACTUATOR, bias[b], osc[o], 0};
    p.npoints = 16;
    p.f_lo = 5;
    p.f_hi = 80;
    p.sample_rate_hz = 1000;
    p.window_s = 0.4;
    p.window_cycles = 6;
    p.tr_f_lo = 3;
    p.tr_f_hi = 60;
    return p;
}

ml_status synth_plan_named(const char *name, synth_plan *out, ml_err *e)
{
    synth_plan full = synth_plan_default();
    int want;
    if (strcmp(name, "full") == 0)
        want = -1;
    else if (strcmp(name, "stiffness") == 0)
        want = TEST_STIFFNESS;
    else if (strcmp(name, "actuator") == 0)
        want = TEST_ACTUATOR;
    else if (strcmp(name, "transmissibility") == 0)
        want = TEST_TRANSMISSIBILITY;
    else
        return ml_err_set(e, ML_EINVAL, "plan '%s': expected full, stiffness, actuator or transmissibility", name);
    *out = full;
    if (want == TEST_TRANSMISSIBILITY) {
        out->nruns = 1;
        out->runs[0] = (synth_run){.test = TEST_TRANSMISSIBILITY, .bias_a = 1.0, .force_n = 10};
        return ML_OK;
    }
    if (want < 0)
        return ML_OK;
    out->nruns = 0;
    for (int i = 0; i < full.nruns; i++)
        if ((int)full.runs[i].test == want)
            out->runs[out->nruns++] = full.runs[i];
    return ML_OK;
}

synth_noise synth_noise_default(void) { return (synth_noise){0.05, 2e-4, 1e-3}; }

static int any_nonlinear(const effect_set *eff)
{
    for (int i = 0; i < EFF_ALL; i++) {
        const effect_desc *d = effects_desc(eff, i);
        if (d && effects_is_on(eff, (effect_id)i) && (d->harmonics || !d->closed_form))
            return 1;
    }
    return 0;
}

/* One step: simulate and append samples to st from file time *t0 on. */
static ml_status synth_step(const sim_config *base, const synth_plan *plan, const synth_run *run, double f,
                            const synth_noise *nz, rng *r, dataset *d, ds_step *st, double *t0, ml_err *e)
{
    sim_config c = *base;
    c.drive.test = run->test;
    c.drive.bias_a = run->bias_a;
    c.drive.osc_a = run->test == TEST_ACTUATOR ? run->osc_a : 0;
    c.drive.disp_mm = run->test == TEST_STIFFNESS ? run->disp_mm : 0;
    c.drive.force_n = run->test == TEST_TRANSMISSIBILITY ? run->force_n : 0;
    c.drive.freq_hz = f;
    if (run->test == TEST_TRANSMISSIBILITY) {
        c.sos = run->law;
        c.current_limit_a = MOUNT_COIL_RATING_A; /* the rig's clamp */
    }
    int decim = (int)lround(SIM_RATE / plan->sample_rate_hz);
    double win = fmax(plan->window_s, plan->window_cycles / f);
    long nwin = (long)ceil(win * plan->sample_rate_hz);
    long nsettle = any_nonlinear(&c.eff) ? (long)ceil(SETTLE_S * SIM_RATE) : 0;
    if (run->test == TEST_TRANSMISSIBILITY && (any_nonlinear(&c.eff) || c.sos.nsec > 0))
        nsettle = (long)ceil(SETTLE_ENGINE_S * SIM_RATE); /* the warm start is only close */
    /* the file's clock: sample n of the window is at *t0 + n/rate (the
     * settling time is not written, raw-csv.md, so it precedes *t0) */
    c.clock0_s = *t0 - (double)(nsettle + decim) / SIM_RATE;
    sim *s;
    if (sim_new(&s, &c, 1.0 / SIM_RATE, e) != ML_OK)
        return ml_err_prefix(e, "simulate %s at %g Hz: ", mount_test_name(run->test), f);
    sim_warm_start(s);
    sim_sample o;
    for (long k = 0; k < nsettle; k++)
        sim_step(s, &o);
    ml_status rc = ML_OK;
    for (long n = 0; n < nwin && rc == ML_OK; n++) {
        for (int k = 0; k < decim; k++)
            sim_step(s, &o);
        double t = *t0 + n / plan->sample_rate_hz;
        if (!d->nextra) { /* the calls' order is the compiler's; kept as it was so old seeds give old samples */
            rc = ds_add_sample(d, st, t, o.current_a + nz->current_a * rng_normal(r),
                               o.disp_mm + nz->disp_mm * rng_normal(r), o.force_n + nz->force_n * rng_normal(r),
                               NULL);
            continue;
        }
        double ci = o.current_a + nz->current_a * rng_normal(r), xi = o.disp_mm + nz->disp_mm * rng_normal(r);
        double fi = o.force_n + nz->force_n * rng_normal(r), fe = o.fe_n + nz->force_n * rng_normal(r);
        rc = ds_add_sample(d, st, t, ci, xi, fi, &fe);
    }
    *t0 += nwin / plan->sample_rate_hz;
    if (rc == ML_OK && sim_status(s, e) != ML_OK) {
        sim_free(s);
        return ml_err_prefix(e, "simulate %s at %g Hz: ", mount_test_name(run->test), f);
    }
    sim_free(s);
    return rc == ML_OK ? ML_OK : ml_err_set(e, rc, "simulate: out of memory for samples");
}

ml_status synth_session(const mount_params *p, const effect_set *eff, const synth_plan *plan,
                        const synth_noise *noise, uint64_t seed, dataset **out, ml_err *e)
{
    *out = NULL;
    if (plan->nruns < 1 || plan->nruns > SYNTH_MAX_RUNS || plan->npoints < 1 || !(plan->f_lo > 0) ||
        !(plan->f_hi >= plan->f_lo) || !(plan->sample_rate_hz > 0) || plan->sample_rate_hz > SIM_RATE)
        return ml_err_set(e, ML_EINVAL, "simulate: bad plan (%d runs, %d points, %g..%g Hz)", plan->nruns,
                          plan->npoints, plan->f_lo, plan->f_hi);
    synth_noise nz = noise ? *noise : synth_noise_default();
    sim_config c = sim_config_default();
    c.p = *p;
    c.eff = *eff;
    dataset *d;
    if (ds_new(&d, e) != ML_OK)
        return ml_err_prefix(e, "simulate: ");
    d->sample_rate_hz = plan->sample_rate_hz;
    char buf[1024];
    ds_set_meta(d, "source", "mountlab simulate");
    snprintf(buf, sizeof buf, "%llu", (unsigned long long)seed);
    ds_set_meta(d, "seed", buf);
    effects_format(eff, buf, sizeof buf);
    ds_set_meta(d, "effects", buf[0] ? buf : "none");
    for (int i = 0; i < plan->nruns; i++)
        if (plan->runs[i].test == TEST_TRANSMISSIBILITY && d->nextra == 0) {
            d->nextra = 1;
            snprintf(d->extra_name[0], DS_NAME_LEN, "fe_n");
        }
    rng r;
    rng_seed(&r, seed);
    double t0 = 0;
    ml_status rc = ML_OK;
    for (int i = 0; i < plan->nruns && rc == ML_OK; i++) {
        const synth_run *run = &plan->runs[i];
        ds_run *dr = ds_add_run(d, i + 1, run->test);
        if (!dr) {
            rc = ml_err_set(e, ML_ENOMEM, "simulate: out of memory");
            break;
        }
        int tr = run->test == TEST_TRANSMISSIBILITY;
        double lo = tr ? plan->tr_f_lo : plan->f_lo, hi = tr ? plan->tr_f_hi : plan->f_hi;
        for (int k = 0; k < plan->npoints && rc == ML_OK; k++) {
            double f = plan->npoints == 1 ? lo : lo * pow(hi / lo, (double)k / (plan->npoints - 1));
            f = round(f * 1e6) / 1e6; /* a set-point as an operator would write it */
            ds_step *st = ds_add_step(dr, k + 1, f, run->bias_a, run->test == TEST_ACTUATOR ? run->osc_a : 0,
                                      run->test == TEST_STIFFNESS ? run->disp_mm : 0);
            if (!st) {
                rc = ml_err_set(e, ML_ENOMEM, "simulate: out of memory");
                break;
            }
            st->force_amp_n = tr ? run->force_n : 0;
            rc = synth_step(&c, plan, run, f, &nz, &r, d, st, &t0, e);
        }
    }
    if (rc != ML_OK) {
        ds_free(d);
        return rc;
    }
    *out = d;
    return ML_OK;
}
