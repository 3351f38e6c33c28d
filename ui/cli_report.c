/*
 * cli_report.c - `report`: a stored session as one self-contained HTML file.
 *
 *     mountlab report SESSION [-o FILE]
 *
 * (The synopsis and options shown to users are the command table's row,
 * ui/cli_help.c.)
 *
 * Writes ui/report's page (docs/report.md) to FILE (default
 * session-N.html in the current folder; "-" for stdout) through a
 * temporary file renamed into place, and says where on stderr.
 *
 * Exit status: 0 written; 2 refused (bad arguments, no such session, a
 * session with no steps); 1 a store or I/O failure (an unwritable FILE).
 * No file is left at FILE unless the status is 0.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "db/store.h"
#include "ui/cli.h"
#include "ui/report.h"

#define CMD "report"

int cli_report(cli_ctx *c, int argc, char **argv)
{
    const char *sess = NULL, *out = NULL;
    for (int i = 1; i < argc; i++) {
        if ((strcmp(argv[i], "-o") == 0 || strcmp(argv[i], "--output") == 0) && i + 1 < argc)
            out = argv[++i];
        else if (argv[i][0] != '-' && !sess)
            sess = argv[i];
        else
            return cli_usage(CMD, "unexpected argument '%s'", argv[i]); /* the synopsis follows, from the table */
    }
    char *end = NULL;
    long long sid = sess ? strtoll(sess, &end, 10) : 0;
    if (!sess || !*sess || *end || sid < 1)
        return cli_usage(CMD, "SESSION must be a session number (see `mountlab sessions`)");
    char deflt[64];
    if (!out) {
        snprintf(deflt, sizeof deflt, "session-%lld.html", sid);
        out = deflt;
    }
    ml_err e = {0};
    store *st = NULL;
    if (cli_open_session_store(c, sid, &st, &e) != ML_OK)
        return cli_fail(&e);
    ml_status s = report_write(st, sid, out, &e);
    store_close(st);
    if (s != ML_OK)
        return cli_fail(&e);
    if (strcmp(out, "-") != 0)
        fprintf(stderr, "mountlab report: session %lld written to %s\n", sid, out);
    return 0;
}
