/* TEMPORARY placeholder until ui/cli_model.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int cli_model(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'model' is not built into this version yet\n");
    return 1;
}
