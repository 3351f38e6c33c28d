/*
 * main.c - mountlab's dispatcher: global options, then one command.
 *
 *     mountlab [--db PATH] [--port PORT] [COMMAND ARGS...]
 *
 * With no command the console opens.  The commands and their contracts are
 * ../shared/spec/cli.md; each lives in ui/cli_<name>.c.
 */
#include <stdio.h>
#include <string.h>

#include <gsl/gsl_errno.h>

#include "ui/cli.h"

typedef struct command {
    const char *name;
    int (*fn)(cli_ctx *, int, char **);
    const char *summary;
} command;

static const command commands[] = {
    {"run", cli_run, "run SCRIPT: execute a console script headless (- = stdin)"},
    {"probe", cli_probe, "probe [--seconds N] [--json]: check the rig's protocol and stream"},
    {"import", cli_import, "import FILE [--json]: import a raw CSV as a new session"},
    {"export", cli_export, "export SESSION --csv FILE | --results FILE [--json] | --uff FILE: raw CSV, per-step "
                           "results (CSV/JSON), or UFF dataset 58"},
    {"report", cli_report, "report SESSION [-o FILE]: the session's test report as one HTML file"},
    {"sessions", cli_sessions, "sessions [--json]: list stored sessions"},
    {"diagnose", cli_diagnose, "diagnose SESSION [--json] [--adopt]: find and name what the model misses"},
    {"identify", cli_identify, "identify SESSION [--what passive|solenoid] [--json]: fit parameters"},
    {"model", cli_model, "model TEST --freq F1,F2,... [options]: model prediction"},
    {"rig", cli_rig, "rig [--effect NAME:P=V] [--seed N]: serve the virtual rig on a pty"},
    {"ports", cli_ports, "ports: list serial ports with USB descriptions"},
    {"simulate", cli_simulate, "simulate --csv FILE [--effect ...] [--seed N] [--plan SPEC]: synthetic sweeps as raw CSV"},
    {"bench", cli_bench, "bench [--json] [--quick]: performance benchmarks"},
};
#define NCOMMANDS (sizeof commands / sizeof commands[0])

static void usage(FILE *f)
{
    fprintf(f, "usage: mountlab [--db PATH] [--port PORT] [COMMAND ARGS...]\n"
               "With no command, opens the console: --ascii (plain ASCII plots), --mono (no colour),\n"
               "--exec \"LINE; LINE\" (script lines to run at start), --bench-seconds N (run N s, report CPU).\n"
               "\ncommands:\n");
    for (size_t i = 0; i < NCOMMANDS; i++)
        fprintf(f, "  %s\n", commands[i].summary);
    fprintf(f, "\n--port: a serial device, a pseudo-terminal path, or 'sim' (default).\n"
               "--db: the session store (default $XDG_DATA_HOME/mountlab/sessions.db).\n"
               "Exit status: 0 done, 1 failed at run time, 2 refused.\n");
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
            usage(stdout);
            return 0;
        } else {
            break;
        }
    }
    if (i >= argc || argv[i][0] == '-')
        return console_main(&ctx, argc - i, argv + i);
    for (size_t k = 0; k < NCOMMANDS; k++)
        if (strcmp(argv[i], commands[k].name) == 0)
            return commands[k].fn(&ctx, argc - i, argv + i);
    fprintf(stderr, "mountlab: unknown command '%s'\n", argv[i]);
    usage(stderr);
    return 2;
}
