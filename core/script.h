/*
 * script.h - the console's script language: parse and check a whole script
 * into a sweep program before anything moves.
 *
 * The grammar is docs/cli.md's, extended (docs/script.md is the
 * user's reference).  One command per line, `#` starts a comment (outside
 * double quotes), blank lines are fine, words are separated by blanks:
 *
 *     set bias A | set osc A | set amp MM | set freq HZ | set test TEST
 *     set settle S | set dwell S [N cycles] | set dwell Ncycles
 *     set controller "H(s)"          (A/mm, core/tf.h grammar; "" removes it)
 *     set limit force|disp|current VALUE warn|hold|stop|zero
 *     sweep TEST FROM TO POINTS [log|lin] [biases L] [oscs L] [amps L]
 *     sweep TEST at F1,F2,...        [biases L] [oscs L] [amps L]
 *     wait S | stream S | note TEXT | tare | safe
 *
 * One table, script_commands[], describes every command: the parser
 * dispatches through it, the console's `?` help and docs/script.md list it,
 * and the console's command line parses with script_parse_line, so the
 * console can do nothing a script cannot (stop, hold and resume are marked
 * console-only: they act on a running program).
 *
 * Checking is complete and happens first: every line is parsed (unknown
 * command, wrong argument count, a bad number through params_parse_double,
 * an unknown test, limit channel or action, a malformed H(s)) and the
 * set-points are simulated line by line from the starting settings through
 * every sweep combination and frequency, each state checked against the
 * interlocks (core/sweep.h).  Every bad line gets its own diagnostic
 * "NAME:LINE: what"; any diagnostic refuses the script.
 *
 * Pure: no I/O; allocates only the program and the diagnostics.
 */
#ifndef ML_SCRIPT_H
#define ML_SCRIPT_H

#include <stddef.h>

#include "core/ml_err.h"
#include "core/sweep.h"

typedef struct script_cmd_desc {
    const char *word;     /* first word: "set", "sweep", "wait", ... */
    const char *sub;      /* second word for `set` ("bias"), else NULL */
    const char *synopsis; /* "set bias A" */
    const char *help;     /* one line, units included */
    int console_only;     /* 1: acts on a running program (stop, hold, resume) */
} script_cmd_desc;

extern const script_cmd_desc script_commands[];
extern const size_t script_ncommands;

/* One refusal. */
typedef struct script_diag {
    int line;             /* 1-based */
    ml_status code;       /* ML_EPARSE, ML_EINTERLOCK, ML_ERANGE */
    char msg[ML_ERR_MSG]; /* "NAME:LINE: what" */
} script_diag;

typedef struct script_diags {
    size_t n, cap;
    script_diag *d; /* owned; script_diags_free */
} script_diags;

void script_diags_free(script_diags *d);

/* Parse and check text (a whole script; NUL-terminated) named name (for
 * messages: the file name, "-" for stdin).  The set-points start from
 * *start (the engine's present settings) and are checked against *il.  On
 * success *out (zeroed by the caller or freshly declared) holds the program
 * (rest_at_end = 1) and ML_OK is returned.  Otherwise out is left empty,
 * every bad line is in *diags (may be NULL), and *e gets the first code and
 * all the messages, one per line (truncated to fit).  An empty script (no
 * commands) is refused too ("nothing to do"). */
ml_status script_parse(const char *text, const char *name, const sweep_settings *start, const sweep_interlock *il,
                       sweep_program *out, script_diags *diags, ml_err *e);

/* The console's command line: parse one line exactly as a script line,
 * returning the program of that one line (rest_at_end = 0).  Console-only
 * words are refused here (the shell handles them before).  Message
 * "console:1: what" (name = "console"). */
ml_status script_parse_line(const char *line, const sweep_settings *start, const sweep_interlock *il,
                            sweep_program *out, ml_err *e);

/* The settings a program leaves in effect (after its last SET op), from start. */
sweep_settings script_final_settings(const sweep_program *p, const sweep_settings *start);

/* Write the help text (every command's synopsis and help, one per line)
 * into buf (snprintf semantics: returns the length it needed). */
int script_help(char *buf, size_t len);

#endif
