/*
 * cli_effect.c - `effect`: the effect files a person writes (docs/effects.md).
 *
 *     mountlab effect check FILE
 *
 * (The synopsis and options shown to users are the command table's row,
 * ui/cli_help.c.)
 *
 * `check` reads FILE (ui/efile.h: at most UEFF_TEXT_MAX bytes), compiles
 * it (core/ueff.h) and prints one line saying what it declares:
 *
 *     dahl_rubber (dahl_rubber.eff): params k_h N/mm [0.1, 1000] start 10 log,
 *       F_h N [0.01, 10] start 0.5 log; states z N start 0; points rubber
 *
 * (one line; wrapped here), so that a person sees the file as the
 * workflow will read it before testing it against data.  A name the
 * catalogue already uses is refused here as it is by every command that
 * registers the file (effects_add_user).
 *
 * Exit status: 0 the file is an effect; 2 refused (bad arguments, or the
 * file is not a valid effect: the compiler's FILE:LINE:COL message names
 * what was expected); 1 the file could not be read.
 */
#include <stdio.h>
#include <string.h>

#include "core/effects.h"
#include "core/ueff.h"
#include "ui/cli.h"
#include "ui/efile.h"

#define CMD "effect"

/* "params ...; states ...; points ..." into stdout, one line. */
static void print_summary(const ueff *u)
{
    printf("%s (%s): ", ueff_name(u), ueff_file(u));
    int np = ueff_nparams(u), ns = ueff_nstates(u);
    printf(np ? "params " : "no params");
    for (int k = 0; k < np; k++) {
        const ueff_param *p = ueff_param_at(u, k);
        printf("%s%s %s [%.6g, %.6g] start %.6g%s", k ? ", " : "", p->name, p->unit[0] ? p->unit : "-", p->lo,
               p->hi, p->start, p->log_scale ? " log" : "");
    }
    printf(ns ? "; states " : "; no states");
    for (int k = 0; k < ns; k++) {
        const ueff_state *s = ueff_state_at(u, k);
        printf("%s%s %s start %.6g", k ? ", " : "", s->name, s->unit[0] ? s->unit : "-", s->start);
    }
    printf("; points");
    unsigned pts = ueff_points(u);
    const char *sep = " ";
    for (int pt = 0; pt < UEFF_DERIV; pt++)
        if (pts >> pt & 1u) {
            printf("%s%s", sep, ueff_point_name((ueff_point)pt));
            sep = ", ";
        }
    printf("\n");
}

static int effect_check(const char *path)
{
    ml_err e = {0};
    ueff *u = NULL;
    if (efile_load(path, &u, &e) != ML_OK) /* the file's fault, not the command line's: no usage */
        return cli_fail(&e);
    /* the catalogue's names are taken: registering refuses them, so does check */
    effect_set eff = effects_none();
    int id;
    if (effects_add_user(&eff, u, &id, &e) != ML_OK) {
        ueff_free(u);
        return cli_fail(&e);
    }
    print_summary(u);
    ueff_free(u);
    return 0;
}

int cli_effect(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    if (argc < 2)
        return cli_usage(CMD, "which? (check FILE)");
    if (strcmp(argv[1], "check") != 0)
        return cli_usage(CMD, "unknown subcommand '%s' (check FILE)", argv[1]);
    if (argc != 3)
        return cli_usage(CMD, "check takes one FILE");
    return effect_check(argv[2]);
}
