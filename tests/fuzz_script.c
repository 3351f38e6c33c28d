/*
 * fuzz_script.c - libFuzzer target for the script parser (core/script.c).
 *
 * Arbitrary bytes as a script and as a console line.  Beyond "no crash, no
 * UB": an accepted script is non-empty, its ops name real lines, every set
 * line's set-points pass the interlocks and every sweep's frequencies are
 * in range (nothing the checker let through could move the rig out of
 * bounds); a refused one has at least one diagnostic, each naming the script
 * and a line that exists, and leaves no program behind.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_errno.h>

#include "core/script.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerInitialize(int *argc, char ***argv);

/* As main() does: GSL reports through return codes, never aborts (found by
 * fuzz_tf: a root finder that did not converge aborted the process). */
int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    gsl_set_error_handler_off();
    return 0;
}

static void check_accepted(const sweep_program *p, int nlines, const sweep_interlock *il)
{
    if (p->nops == 0)
        abort();
    for (size_t i = 0; i < p->nops; i++) {
        const sweep_op *op = &p->ops[i];
        if (op->line < 1 || op->line > nlines)
            abort();
        if (op->kind == SWEEP_OP_SET) {
            const sweep_setpoints *sp = &op->set.sp;
            if (sweep_interlock_check(il, sp->bias_a, sp->osc_a, sp->amp_mm, sp->freq_hz, NULL) != ML_OK)
                abort();
        } else if (op->kind == SWEEP_OP_SWEEP) {
            const sweep_plan *pl = &op->plan;
            if (pl->nfreq < 1 || pl->nfreq > SWEEP_MAX_FREQ)
                abort();
            for (int k = 0; k < pl->nfreq; k++)
                if (!(pl->freq_hz[k] >= il->freq_min_hz && pl->freq_hz[k] <= il->freq_max_hz))
                    abort();
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *text = malloc(size + 1);
    if (!text)
        return 0;
    memcpy(text, data, size);
    text[size] = 0;
    int nlines = 1;
    for (size_t i = 0; i < size && text[i]; i++)
        nlines += text[i] == '\n';

    sweep_interlock il = sweep_interlock_default();
    sweep_settings rest = sweep_settings_default(&il);
    sweep_program p;
    script_diags d = {0};
    ml_err e = {0};
    ml_status st = script_parse(text, "fz", &rest, &il, &p, &d, &e);
    if (st == ML_OK) {
        if (d.n != 0)
            abort();
        check_accepted(&p, nlines, &il);
        (void)sweep_program_duration(&p, &rest);
        (void)script_final_settings(&p, &rest);
        sweep_program_free(&p);
    } else {
        if (d.n == 0 || p.nops != 0 || e.code != st)
            abort();
        for (size_t i = 0; i < d.n; i++)
            if (strncmp(d.d[i].msg, "fz:", 3) != 0 || d.d[i].line < 1 || d.d[i].line > nlines + 1)
                abort();
    }
    script_diags_free(&d);

    if (script_parse_line(text, &rest, &il, &p, &e) == ML_OK) {
        if (p.nops != 1)
            abort();
        sweep_program_free(&p);
    }
    free(text);
    return 0;
}
