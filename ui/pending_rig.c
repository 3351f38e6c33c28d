/* TEMPORARY placeholder until ui/cli_rig.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int cli_rig(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'rig' is not built into this version yet\n");
    return 1;
}
