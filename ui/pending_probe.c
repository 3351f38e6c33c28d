/* TEMPORARY placeholder until ui/cli_probe.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int cli_probe(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'probe' is not built into this version yet\n");
    return 1;
}
