/* TEMPORARY placeholder until ui/cli_simulate.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int cli_simulate(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'simulate' is not built into this version yet\n");
    return 1;
}
