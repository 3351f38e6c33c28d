/*
 * dataset.c - growable in-memory runs, steps and samples (see dataset.h).
 *
 * The workload is append-only: a CSV reader or the store adds ~80k samples
 * per file in order, a few hundred steps, a handful of runs.  Arrays grow by
 * doubling so appending is amortised O(1); every channel of a step grows
 * together so t, current, displacement, force and extras stay the same length.
 */
#include "core/dataset.h"

#include <stdlib.h>
#include <string.h>

ml_status ds_new(dataset **out, ml_err *e)
{
    *out = calloc(1, sizeof(dataset));
    return *out ? ML_OK : ml_err_set(e, ML_ENOMEM, "out of memory for a dataset");
}

static void step_free(ds_step *s)
{
    free(s->t);
    free(s->current_a);
    free(s->disp_mm);
    free(s->force_n);
    for (int k = 0; k < DS_MAX_EXTRA; k++)
        free(s->extra[k]);
}

void ds_free(dataset *d)
{
    if (!d)
        return;
    for (size_t i = 0; i < d->nruns; i++) {
        ds_run *r = &d->runs[i];
        for (size_t j = 0; j < r->nsteps; j++)
            step_free(&r->steps[j]);
        free(r->steps);
    }
    free(d->runs);
    for (int k = 0; k < d->nmeta; k++)
        free(d->meta_val[k]);
    free(d);
}

/* Grow *arr (of elem-sized items, *cap allocated) to hold at least need. */
static int grow(void **arr, size_t *cap, size_t need, size_t elem)
{
    if (need <= *cap)
        return 0;
    size_t ncap = *cap ? *cap : 4;
    while (ncap < need)
        ncap *= 2;
    void *p = realloc(*arr, ncap * elem);
    if (!p)
        return -1;
    memset((char *)p + *cap * elem, 0, (ncap - *cap) * elem);
    *arr = p;
    *cap = ncap;
    return 0;
}

ds_run *ds_add_run(dataset *d, int run_no, mount_test test)
{
    if (!d || grow((void **)&d->runs, &d->cap, d->nruns + 1, sizeof(ds_run)) != 0)
        return NULL;
    ds_run *r = &d->runs[d->nruns++];
    memset(r, 0, sizeof *r);
    r->run_no = run_no;
    r->test = test;
    return r;
}

ds_step *ds_add_step(ds_run *r, int step_no, double freq_hz, double bias_a, double osc_a, double disp_amp_mm)
{
    if (!r || grow((void **)&r->steps, &r->cap, r->nsteps + 1, sizeof(ds_step)) != 0)
        return NULL;
    ds_step *s = &r->steps[r->nsteps++];
    memset(s, 0, sizeof *s);
    s->step_no = step_no;
    s->freq_hz = freq_hz;
    s->bias_a = bias_a;
    s->osc_a = osc_a;
    s->disp_amp_mm = disp_amp_mm;
    return s;
}

/* Reallocate every channel of s to ncap samples; on failure s keeps its old,
 * still consistent arrays (each realloc either moved a channel or left it). */
static ml_status step_reserve(const dataset *d, ds_step *s, size_t ncap)
{
    double **ch[4 + DS_MAX_EXTRA] = {&s->t, &s->current_a, &s->disp_mm, &s->force_n};
    int nch = 4;
    for (int k = 0; k < d->nextra && k < DS_MAX_EXTRA; k++)
        ch[nch++] = &s->extra[k];
    for (int c = 0; c < nch; c++) {
        double *p = realloc(*ch[c], ncap * sizeof(double));
        if (!p)
            return ML_ENOMEM;
        *ch[c] = p;
    }
    s->cap = ncap;
    return ML_OK;
}

ml_status ds_add_sample(const dataset *d, ds_step *s, double t, double current_a, double disp_mm, double force_n,
                        const double *extra)
{
    if (!d || !s || (d->nextra > 0 && !extra))
        return ML_EINVAL;
    /* An extra channel declared after this step's first samples has no
     * array: refuse rather than invent values for the earlier samples. */
    for (int k = 0; k < d->nextra && k < DS_MAX_EXTRA; k++)
        if (s->cap > 0 && !s->extra[k])
            return ML_EINVAL;
    if (s->n == s->cap) {
        size_t ncap = s->cap ? s->cap * 2 : 256;
        if (step_reserve(d, s, ncap) != ML_OK)
            return ML_ENOMEM;
    }
    size_t i = s->n++;
    s->t[i] = t;
    s->current_a[i] = current_a;
    s->disp_mm[i] = disp_mm;
    s->force_n[i] = force_n;
    for (int k = 0; k < d->nextra && k < DS_MAX_EXTRA; k++)
        s->extra[k][i] = extra[k];
    return ML_OK;
}

ml_status ds_set_meta(dataset *d, const char *key, const char *val)
{
    if (!d || !key || !val || strlen(key) >= DS_NAME_LEN)
        return ML_EINVAL;
    char *copy = strdup(val);
    if (!copy)
        return ML_ENOMEM;
    for (int k = 0; k < d->nmeta; k++) {
        if (strcmp(d->meta_key[k], key) == 0) {
            free(d->meta_val[k]);
            d->meta_val[k] = copy;
            return ML_OK;
        }
    }
    if (d->nmeta >= DS_MAX_META) {
        free(copy);
        return ML_ERANGE;
    }
    strcpy(d->meta_key[d->nmeta], key);
    d->meta_val[d->nmeta++] = copy;
    return ML_OK;
}

const char *ds_get_meta(const dataset *d, const char *key)
{
    if (!d || !key)
        return NULL;
    for (int k = 0; k < d->nmeta; k++)
        if (strcmp(d->meta_key[k], key) == 0)
            return d->meta_val[k];
    return NULL;
}

size_t ds_count_steps(const dataset *d)
{
    size_t n = 0;
    for (size_t i = 0; d && i < d->nruns; i++)
        n += d->runs[i].nsteps;
    return n;
}

size_t ds_count_samples(const dataset *d)
{
    size_t n = 0;
    for (size_t i = 0; d && i < d->nruns; i++)
        for (size_t j = 0; j < d->runs[i].nsteps; j++)
            n += d->runs[i].steps[j].n;
    return n;
}
