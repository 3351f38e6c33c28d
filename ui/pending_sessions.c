/* TEMPORARY placeholder until ui/cli_sessions.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int cli_sessions(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'sessions' is not built into this version yet\n");
    return 1;
}
