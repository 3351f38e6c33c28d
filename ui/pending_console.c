/* TEMPORARY placeholder until ui/cli_console.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int console_main(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'console' is not built into this version yet\n");
    return 1;
}
