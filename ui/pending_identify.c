/* TEMPORARY placeholder until ui/cli_identify.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int cli_identify(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'identify' is not built into this version yet\n");
    return 1;
}
