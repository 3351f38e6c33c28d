/*
 * cli_help.c - the command table: dispatch, usage, `help`, and the manual.
 *
 * One row per command holds its handler, its synopsis, a one-line summary
 * and its options.  main.c dispatches through it, `mountlab help [COMMAND]`
 * and `mountlab COMMAND --help` print from it, every usage error names the
 * synopsis from it (cli_usage), and `mountlab help --roff` writes the
 * COMMANDS section that man/mountlab.1 carries between its "table" markers;
 * tests/e2e_cli.sh checks that the manual page and docs/cli.md agree with
 * it row for row, so none of the three can drift.
 */
#include "ui/cli.h"

#include <stdio.h>
#include <string.h>

#include "build_version.h"

/* Options are "NAME\tHELP" lines, one per option. */
/* clang-format off */
static const cli_command commands[] = {
    {"run", cli_run, "run [--append SESSION [--force]] SCRIPT [--json] [--quiet] [--check]",
     "execute a console script headless (SCRIPT - is stdin); one run is one session",
     "--json\tprint the per-step results as one JSON object on stdout\n"
     "--quiet\tno progress lines on stderr\n"
     "--check\tcheck the script against the interlocks and stop, moving nothing\n"
     "--append SESSION\tappend the script's runs to stored session SESSION (its rig only)\n"
     "--force\twith --append: append from a rig whose descriptor differs (an event says so)\n"},
    {"probe", cli_probe, "probe [--seconds N] [--json]",
     "connect to the rig, check the protocol version, stream for N seconds (default 3)",
     "--seconds N\thow long to stream, in (0, 3600] s\n"
     "--json\tone JSON object: rig descriptor, protocol, samples, rate, errors\n"},
    {"import", cli_import, "import FILE [--json] [--operator NAME] [--note TEXT]",
     "import a raw CSV (docs/raw-csv.md; .gz or - for stdin) as a new session",
     "--json\tprint {\"session\", \"runs\", \"steps\", \"samples\"}\n"
     "--operator NAME\tthe session's operator (default: the file's metadata, else $USER, else the login name)\n"
     "--note TEXT\tthe session's note (default: the file's \"notes\" metadata)\n"},
    {"export", cli_export, "export SESSION (--csv FILE | --results FILE [--json] | --uff FILE)",
     "write a stored session as raw CSV, its per-step results, or UFF dataset 58 (docs/report.md)",
     "--csv FILE\tthe raw samples as raw CSV (FILE - is stdout; .gz compresses)\n"
     "--results FILE\tone row per step: set-points, measured value and error, model, residual, THD (CSV)\n"
     "--json\twith --results: JSON instead of CSV (also when FILE ends in .json)\n"
     "--uff FILE\tone Universal File Format dataset 58 per run: the measured FRF over frequency\n"},
    {"report", cli_report, "report SESSION [-o FILE]",
     "the session's test report as one self-contained HTML file with inline SVG charts (docs/report.md)",
     "-o FILE\twhere to write (default session-N.html; - is stdout)\n"},
    {"sessions", cli_sessions,
     "sessions [--json] [--operator NAME] [--test TEST] [--search TEXT] [--since DATE] [--until DATE]",
     "list stored sessions, oldest first",
     "--json\tan array of {\"session\", \"started\", \"operator\", \"runs\", \"note\"}\n"
     "--operator NAME\tonly this operator's sessions\n"
     "--test TEST\tonly sessions with a run of this test\n"
     "--search TEXT\tcase-insensitive substring of the note, metadata or any event\n"
     "--since DATE\tstarted at or after DATE (YYYY-MM-DD or YYYY-MM-DDTHH:MM[:SS][Z], UTC)\n"
     "--until DATE\tstarted before DATE\n"},
    {"diagnose", cli_diagnose, "diagnose SESSION [--effect FILE]... [--json] [--adopt]",
     "the discrepancy workflow: where the model misses the data, and which effect explains it",
     "--effect FILE\ta written effect (docs/effects.md) as a candidate beside the catalogue (up to 4)\n"
     "--json\tone JSON object: verdict, effects, refit, gaps, where, candidates\n"
     "--adopt\tstore the explained model as the session's new model version\n"},
    {"design", cli_design, "design SESSION [--budget SECONDS] [--for EFFECT] [--effect FILE]... [--json] [-o SCRIPT]",
     "the next experiment: the steps that would tell what the session's diagnosis left open",
     "--budget SECONDS\trig time at most this (default 60 s)\n"
     "--for EFFECT\tlower this effect's detection limit (default: every catalogue effect)\n"
     "--effect FILE\ta written effect (docs/effects.md) as a hypothesis beside the catalogue (up to 4)\n"
     "--json\tone JSON object: goal, steps, expect, summary\n"
     "-o SCRIPT\twrite the proposal as a script for `mountlab run --append SESSION SCRIPT` (- is stdout)\n"},
    {"identify", cli_identify, "identify SESSION [--what passive|solenoid|all] [--params FILE] [--no-store] [--json]",
     "fit the nominal parameters to a stored session, with 95% intervals",
     "--what SET\twhich parameters to fit: passive, solenoid or all\n"
     "--params FILE\tstart from these parameters instead of the nominal ones\n"
     "--no-store\tdo not store the fitted model version\n"
     "--json\t{\"params\", \"ci95\", \"fixed\", \"gap\"}\n"},
    {"model", cli_model,
     "model TEST (--freq F1,F2,... | --freq-range F1:F2:N[:log|lin]) [--bias A] [--amp X] "
     "[--controller H | --design ZETA:F1:F2[:ORDER]] [--fs HZ[:WARP]] [--effect NAME:P=V]... "
     "[--params FILE] [--json | --csv]",
     "the model's prediction for a rig test (stiffness, actuator, tuning, plunger, passive, transmissibility)",
     "--freq F1,F2,...\tfrequencies in Hz\n"
     "--freq-range F1:F2:N\tN frequencies from F1 to F2 Hz, log (default) or lin spaced\n"
     "--bias A\tcoil bias current (default 1 A)\n"
     "--amp X\texcitation amplitude (mm or A) for amplitude-dependent effects\n"
     "--controller H\tthe controller H(s) for tuning or transmissibility, e.g. \"(s+90)^2/(s*(s+240))\"\n"
     "--design ZETA:F1:F2[:ORDER]\tdesign the controller (eq. 4.28 / 4.32) instead\n"
     "--fs HZ[:WARP]\trun the controller discretised at HZ (Tustin, pre-warped at WARP Hz) as the rig does\n"
     "--effect NAME:P=V\tswitch on a catalogue effect (repeatable; docs/effects.md)\n"
     "--params FILE\tmodel parameters from a file instead of the nominal ones\n"
     "--json\tan array of {\"freq_hz\", \"re\", \"im\", \"mag\", \"phase_deg\"}\n"
     "--csv\tthe same as CSV columns\n"},
    {"rig", cli_rig, "rig [--effect-file FILE]... [--effect NAME:P=V]... [--seed N] [--rate HZ] [--params FILE] [--trace FILE]",
     "serve the virtual rig on a new pseudo-terminal until killed; prints \"port PATH\" first",
     "--effect-file FILE\thide a written effect (docs/effects.md) in the rig (repeatable; then --effect may set it)\n"
     "--effect NAME:P=V\thide a catalogue effect in the rig (repeatable)\n"
     "--seed N\tfix the rig's noise\n"
     "--rate HZ\tthe rig's sample rate (default 10000)\n"
     "--params FILE\tthe rig's true parameters instead of the nominal ones\n"
     "--trace FILE\tone line per command received: \"SET_BIAS 1.5 ok\" (what the rig was told)\n"},
    {"ports", cli_ports, "ports", "list the serial ports present, with their USB descriptions", ""},
    {"simulate", cli_simulate,
     "simulate --csv FILE [--effect-file FILE]... [--effect NAME:P=V]... [--seed N] [--params FILE] [--plan stiffness|actuator|full|transmissibility] [--noise FACTOR] [--force N] [--controller H] [--band F1:F2]",
     "synthetic sweeps from the model with the rig's noise, written as raw CSV",
     "--csv FILE\twhere to write (- is stdout)\n"
     "--effect-file FILE\thide a written effect (docs/effects.md; repeatable; then --effect may set it)\n"
     "--effect NAME:P=V\thide a catalogue effect (repeatable)\n"
     "--seed N\tfix the noise\n"
     "--params FILE\ttrue parameters instead of the nominal ones\n"
     "--plan PLAN\tstiffness, actuator, full (default: 9 runs of 16 steps) or transmissibility\n"
     "--noise FACTOR\tscale every channel's noise (default 1)\n"
     "--force N\ttransmissibility: the engine-force amplitude (default 10 N)\n"
     "--controller H\ttransmissibility: a second run with the current law H(s) = I_s/F_e in A/N\n"
     "--band F1:F2\ttransmissibility: the frequencies, Hz (default 3:60)\n"},
    {"effect", cli_effect, "effect check FILE",
     "check an effect file a person wrote (docs/effects.md) and print what it declares, on one line",
     ""},
    {"bench", cli_bench, "bench [--json] [--quick] [--no-peer] [--only KEY]",
     "run the performance benchmarks beside the scipy peer (docs/performance.md)",
     "--json\tone object of named figures\n"
     "--quick\tshorter runs\n"
     "--no-peer\tskip the scipy peer\n"
     "--only KEY\tonly the figures whose name contains KEY\n"},
    {"help", cli_help, "help [COMMAND]", "print the usage of one command, or of all", ""},
};
/* clang-format on */
#define NCOMMANDS (sizeof commands / sizeof commands[0])

/* The console's own options (no command). */
static const char console_options[] =
    "--ascii\tplain ASCII plots\n"
    "--mono\tno colour\n"
    "--operator NAME\tthe operator recorded with the session (default $USER, else the login name)\n"
    "--exec \"LINE; LINE\"\tconsole command lines to run at start\n"
    "--bench-seconds N\trun N seconds, then report CPU use and latency and quit\n";

static const char global_options[] =
    "--db PATH\tthe session store (default $XDG_DATA_HOME/mountlab/sessions.db)\n"
    "--port PORT\tthe rig: a serial device, a pseudo-terminal path, or sim (default)\n"
    "--version\tprint the version and exit\n"
    "--help\tprint this usage and exit\n";

const cli_command *cli_command_find(const char *name)
{
    for (size_t i = 0; i < NCOMMANDS; i++)
        if (strcmp(commands[i].name, name) == 0)
            return &commands[i];
    return NULL;
}

const cli_command *cli_command_at(size_t i) { return i < NCOMMANDS ? &commands[i] : NULL; }

const char *cli_version(void) { return ML_VERSION_STRING; }

/* Each "NAME\tHELP" line as "  NAME  HELP", names padded to one column. */
static void print_options(FILE *f, const char *opts)
{
    size_t w = 0;
    for (const char *l = opts; *l;) {
        const char *tab = strchr(l, '\t'), *nl = strchr(l, '\n');
        if (tab && tab < nl && (size_t)(tab - l) > w)
            w = (size_t)(tab - l);
        l = nl + 1;
    }
    for (const char *l = opts; *l;) {
        const char *tab = strchr(l, '\t'), *nl = strchr(l, '\n');
        fprintf(f, "  %-*.*s  %.*s\n", (int)w, (int)(tab - l), l, (int)(nl - tab - 1), tab + 1);
        l = nl + 1;
    }
}

void cli_help_command(FILE *f, const cli_command *c)
{
    fprintf(f, "usage: mountlab [--db PATH] [--port PORT] %s\n%s.\n", c->synopsis, c->summary);
    if (*c->options) {
        fputs("\noptions:\n", f);
        print_options(f, c->options);
    }
    fputs("\nExit status: 0 done, 1 failed at run time, 2 refused (see mountlab(1)).\n", f);
}

void cli_help_all(FILE *f)
{
    fputs("usage: mountlab [--db PATH] [--port PORT] [COMMAND ARGS...]\n"
          "With no command, opens the console on the rig.\n\ncommands:\n",
          f);
    for (size_t i = 0; i < NCOMMANDS; i++)
        fprintf(f, "  %-9s %s\n", commands[i].name, commands[i].summary);
    fputs("\nglobal options:\n", f);
    print_options(f, global_options);
    fputs("\nconsole options (no command):\n", f);
    print_options(f, console_options);
    fputs("\n'mountlab help COMMAND' or 'mountlab COMMAND --help' prints one command's usage.\n"
          "Exit status: 0 done, 1 failed at run time, 2 refused.\n",
          f);
}

/* roff text: backslashes doubled, a leading dot or quote protected. */
static void roff_text(FILE *f, const char *s, size_t n)
{
    if (n && (*s == '.' || *s == '\''))
        fputs("\\&", f);
    for (size_t i = 0; i < n; i++) {
        if (s[i] == '\\')
            fputs("\\e", f);
        else if (s[i] == '-')
            fputs("\\-", f);
        else
            fputc(s[i], f);
    }
}

static void roff_options(FILE *f, const char *opts)
{
    for (const char *l = opts; *l;) {
        const char *tab = strchr(l, '\t'), *nl = strchr(l, '\n');
        fputs(".TP\n.B ", f);
        roff_text(f, l, (size_t)(tab - l));
        fputc('\n', f);
        roff_text(f, tab + 1, (size_t)(nl - tab - 1));
        fputc('\n', f);
        l = nl + 1;
    }
}

void cli_help_roff(FILE *f)
{
    for (size_t i = 0; i < NCOMMANDS; i++) {
        const cli_command *c = &commands[i];
        fputs(".SS ", f);
        roff_text(f, c->name, strlen(c->name));
        fputs("\n.B mountlab\n", f);
        roff_text(f, c->synopsis, strlen(c->synopsis));
        fputs("\n.PP\n", f);
        roff_text(f, c->summary, strlen(c->summary));
        fputs(".\n", f);
        if (*c->options) {
            fputs(".RS\n", f);
            roff_options(f, c->options);
            fputs(".RE\n", f);
        }
    }
}

int cli_help(cli_ctx *ctx, int argc, char **argv)
{
    (void)ctx;
    if (argc == 1) {
        cli_help_all(stdout);
        return 0;
    }
    if (argc == 2 && strcmp(argv[1], "--roff") == 0) {
        cli_help_roff(stdout);
        return 0;
    }
    if (argc == 2 && strcmp(argv[1], "--list") == 0) {
        for (size_t i = 0; i < NCOMMANDS; i++)
            printf("%s\t%s\n", commands[i].name, commands[i].synopsis);
        return 0;
    }
    if (argc != 2)
        return cli_usage("help", "one COMMAND at most");
    const cli_command *c = cli_command_find(argv[1]);
    if (!c) {
        fprintf(stderr, "mountlab help: unknown command '%s'\n", argv[1]);
        cli_help_all(stderr);
        return 2;
    }
    cli_help_command(stdout, c);
    return 0;
}
