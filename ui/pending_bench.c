/* TEMPORARY placeholder until ui/cli_bench.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int cli_bench(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'bench' is not built into this version yet\n");
    return 1;
}
