/* TEMPORARY placeholder until ui/cli_ports.c lands; delete this file then. */
#include <stdio.h>

#include "ui/cli.h"

int cli_ports(cli_ctx *c, int argc, char **argv)
{
    (void)c;
    (void)argc;
    (void)argv;
    fprintf(stderr, "mountlab: 'ports' is not built into this version yet\n");
    return 1;
}
