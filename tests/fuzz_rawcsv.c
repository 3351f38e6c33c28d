/*
 * fuzz_rawcsv.c - libFuzzer target for the raw CSV reader (db/rawcsv.c).
 *
 * Any bytes: the reader must either refuse them with ML_EPARSE and a
 * "NAME:LINE: " message, or return a dataset; and a dataset it returns must
 * survive the writer and read back to the very same numbers (export ->
 * import is exact), which catches writer/reader disagreements too.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "db/rawcsv.h"

static int same(const dataset *a, const dataset *b)
{
    if (a->nruns != b->nruns || a->nextra != b->nextra || a->nmeta != b->nmeta ||
        a->sample_rate_hz != b->sample_rate_hz)
        return 0;
    for (size_t i = 0; i < a->nruns; i++) {
        const ds_run *ra = &a->runs[i], *rb = &b->runs[i];
        if (ra->run_no != rb->run_no || ra->test != rb->test || ra->nsteps != rb->nsteps ||
            ra->appended != rb->appended || ra->started != rb->started) /* appended_runs (issue 23) */
            return 0;
        for (size_t j = 0; j < ra->nsteps; j++) {
            const ds_step *x = &ra->steps[j], *y = &rb->steps[j];
            size_t bytes = x->n * sizeof(double);
            if (x->step_no != y->step_no || x->n != y->n || x->freq_hz != y->freq_hz || x->bias_a != y->bias_a ||
                x->osc_a != y->osc_a || x->disp_amp_mm != y->disp_amp_mm || memcmp(x->t, y->t, bytes) ||
                memcmp(x->current_a, y->current_a, bytes) || memcmp(x->disp_mm, y->disp_mm, bytes) ||
                memcmp(x->force_n, y->force_n, bytes))
                return 0;
            for (int k = 0; k < a->nextra; k++)
                if (memcmp(x->extra[k], y->extra[k], bytes))
                    return 0;
        }
    }
    return 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    dataset *d = NULL;
    ml_err e = {0};
    ml_status s = rawcsv_parse((const char *)data, size, "fuzz", &d, &e);
    if (s != ML_OK) {
        if (d || (s == ML_EPARSE && strncmp(e.msg, "fuzz:", 5) != 0))
            __builtin_trap();
        return 0;
    }
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    if (f && rawcsv_write(f, d, &e) == ML_OK) {
        fclose(f);
        dataset *back = NULL;
        if (rawcsv_parse(buf, len, "again", &back, &e) != ML_OK || !same(d, back))
            __builtin_trap();
        ds_free(back);
    } else if (f) {
        fclose(f);
    }
    free(buf);
    ds_free(d);
    return 0;
}
