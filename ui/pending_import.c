/* TEMPORARY placeholder until ui/cli_import.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int cli_import(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'import' is not built into this version yet\n");
    return 1;
}
