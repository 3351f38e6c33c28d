/*
 * main.c - mountlab's dispatcher: global options, then one command.
 *
 *     mountlab [--db PATH] [--port PORT] [COMMAND ARGS...]
 *
 * With no command the console opens.  The commands live in one table
 * (ui/cli_help.c) and each in its own ui/cli_<name>.c; docs/cli.md and
 * mountlab(1) are their contract.
 */
#include <stdio.h>
#include <string.h>

#include <gsl/gsl_errno.h>

#include "ui/cli.h"

/* "COMMAND ... --help": any --help or -h after the command asks for usage
 * (no command takes them as a value). */
static int wants_help(int argc, char **argv)
{
    for (int i = 1; i < argc; i++)
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0)
            return 1;
    return 0;
}

int main(int argc, char **argv)
{
    /* GSL's default handler aborts on any error; the project's code checks
     * GSL's return codes and reports through ml_err instead. */
    gsl_set_error_handler_off();
    cli_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    ctx.port = "sim";
    int i = 1;
    for (; i < argc; i++) {
        if (strcmp(argv[i], "--db") == 0 || strcmp(argv[i], "--port") == 0) {
            if (i + 1 >= argc) {
                fprintf(stderr, "mountlab: %s needs a value\n", argv[i]);
                return 2;
            }
            if (argv[i][2] == 'd')
                ctx.db_path = argv[i + 1];
            else
                ctx.port = argv[i + 1];
            i++;
        } else if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            cli_help_all(stdout);
            return 0;
        } else if (strcmp(argv[i], "--version") == 0 || strcmp(argv[i], "-V") == 0) {
            printf("mountlab %s\n", cli_version());
            return 0;
        } else {
            break;
        }
    }
    if (i >= argc || argv[i][0] == '-')
        return console_main(&ctx, argc - i, argv + i);
    const cli_command *c = cli_command_find(argv[i]);
    if (!c) {
        fprintf(stderr, "mountlab: unknown command '%s'\n", argv[i]);
        cli_help_all(stderr);
        return 2;
    }
    if (wants_help(argc - i, argv + i)) {
        cli_help_command(stdout, c);
        return 0;
    }
    return c->fn(&ctx, argc - i, argv + i);
}
