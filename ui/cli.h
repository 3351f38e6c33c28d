/*
 * cli.h - the headless commands (docs/cli.md is their contract).
 *
 * main.c parses the global options (--db PATH, --port PORT) and dispatches to
 * one cli_* function per command; each lives in its own ui/cli_<name>.c,
 * parses its own arguments, prints results on stdout and messages on stderr,
 * and returns the process exit status (0 done, 1 failed at run time,
 * 2 refused: cli.md).  Nothing here draws; the console is console_main().
 */
#ifndef ML_CLI_H
#define ML_CLI_H

#include <stdio.h>

#include "core/diagnose.h"
#include "core/json.h"
#include "core/ml_err.h"

typedef struct cli_ctx {
    const char *db_path; /* --db, or NULL for the default (cli_db_path) */
    const char *port;    /* --port, default "sim" */
    char db_buf[4096];
} cli_ctx;

/* Each takes argv[0] = the command name; returns the exit status. */
int cli_model(cli_ctx *c, int argc, char **argv);
int cli_run(cli_ctx *c, int argc, char **argv);
int cli_probe(cli_ctx *c, int argc, char **argv);
int cli_import(cli_ctx *c, int argc, char **argv);
int cli_export(cli_ctx *c, int argc, char **argv);
int cli_sessions(cli_ctx *c, int argc, char **argv);
int cli_diagnose(cli_ctx *c, int argc, char **argv);
int cli_design(cli_ctx *c, int argc, char **argv);
int cli_identify(cli_ctx *c, int argc, char **argv);
int cli_rig(cli_ctx *c, int argc, char **argv);
int cli_ports(cli_ctx *c, int argc, char **argv);
int cli_bench(cli_ctx *c, int argc, char **argv);
/* Extension: synthetic sweeps from the model with noise, written as raw CSV. */
int cli_simulate(cli_ctx *c, int argc, char **argv);
/* Extension (issue 21): `effect check FILE`, an effect file a person wrote. */
int cli_effect(cli_ctx *c, int argc, char **argv);
/* Extension (issue 16): the HTML test report of a stored session. */
int cli_report(cli_ctx *c, int argc, char **argv);
/* `export SESSION --results FILE [--json]` and `--uff FILE` (ui/cli_export.c),
 * called by cli_export once the command line is parsed. */
typedef enum cli_export_kind { CLI_EXPORT_RESULTS, CLI_EXPORT_JSON, CLI_EXPORT_UFF } cli_export_kind;
int cli_export_results(cli_ctx *c, long long session, const char *file, cli_export_kind kind);
/* The ncurses console (no command); argv holds console options (--ascii). */
int console_main(cli_ctx *c, int argc, char **argv);

/* One row of the command table (ui/cli_help.c): main.c dispatches through
 * it; usage, `help`, the manual page and docs/cli.md come from or are
 * checked against it.  options: "NAME\tHELP\n" lines. */
typedef struct cli_command {
    const char *name;
    int (*fn)(cli_ctx *, int, char **);
    const char *synopsis; /* without the leading "mountlab" */
    const char *summary;  /* one line, no final full stop */
    const char *options;
} cli_command;

/* The row for name, or NULL; the i-th row, or NULL past the end. */
const cli_command *cli_command_find(const char *name);
const cli_command *cli_command_at(size_t i);

/* "mountlab help [COMMAND|--list|--roff]". */
int cli_help(cli_ctx *c, int argc, char **argv);
/* Usage of one command / of all, to f. */
void cli_help_command(FILE *f, const cli_command *c);
void cli_help_all(FILE *f);
/* The manual's COMMANDS section, in roff. */
void cli_help_roff(FILE *f);
/* "VERSION (git COMMIT)" or "VERSION" outside a checkout. */
const char *cli_version(void);

/* The store's path: --db, else $XDG_DATA_HOME/mountlab/sessions.db, else
 * ~/.local/share/mountlab/sessions.db; creates the folder.  NULL + *e on
 * failure. */
const char *cli_db_path(cli_ctx *c, ml_err *e);

/* Open the store read-only for a command that reads one session (report,
 * export --results/--uff): a store that does not exist yet holds no session,
 * so that is ML_ENOTFOUND ("no session N", exit 2), not an I/O failure.
 * *st is a db/store.h store (declared opaque here). */
struct store;
ml_status cli_open_session_store(cli_ctx *c, long long session, struct store **st, ml_err *e);

/* The threads a diagnosis predicts its steps on (core/diagnose.h):
 * $MOUNTLAB_THREADS (a whole number 1..64), else the processors online
 * less `spare` (at least 1, at most 64: the console spares one for its
 * loop and recorder).  A bad value is refused: ML_EINVAL naming the
 * variable. */
ml_status cli_threads(int spare, int *n, ml_err *e);

/* The diagnosis of d against the model (p, eff) on cli_threads(0)
 * threads (core/diagnose.h): *dd is prepared (the caller's to
 * diagnose_free, also when the run fails) and *r the report. */
ml_status cli_diagnose_run(const dataset *d, const mount_params *p, const effect_set *eff, diag_data **dd,
                           diag_report *r, ml_err *e);

/* Print "mountlab: <msg>" on stderr and return ml_status_exit(e->code). */
int cli_fail(const ml_err *e);

/* Print "mountlab CMD: <msg>" for a usage error, then the command's synopsis
 * from the table (when CMD is a command), and return 2. */
int cli_usage(const char *cmd, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Finish w (core/json.h), print its text and a newline on stdout and free
 * it.  Returns 0, or prints the writer's error ("mountlab: JSON: ...") and
 * returns 1: a command never prints half a JSON text. */
int cli_print_json(json_w *w);

/* Parse a finite number argument for option opt; on failure prints a message
 * naming opt and returns -1. */
int cli_number(const char *cmd, const char *opt, const char *s, double *out);

#endif
