/*
 * cli.c - what the headless commands share: the store path, messages.
 */
#include "ui/cli.h"

#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/diagnose.h"
#include "core/params.h"
#include "db/store.h"

static int mkdir_p(char *path)
{
    for (char *s = path + 1; *s; s++) {
        if (*s != '/')
            continue;
        *s = 0;
        int r = mkdir(path, 0755);
        *s = '/';
        if (r != 0 && errno != EEXIST)
            return -1;
    }
    return (mkdir(path, 0755) == 0 || errno == EEXIST) ? 0 : -1;
}

const char *cli_db_path(cli_ctx *c, ml_err *e)
{
    if (c->db_path)
        return c->db_path;
    const char *xdg = getenv("XDG_DATA_HOME"), *home = getenv("HOME");
    char dir[3500];
    if (xdg && *xdg)
        snprintf(dir, sizeof dir, "%s/mountlab", xdg);
    else if (home && *home)
        snprintf(dir, sizeof dir, "%s/.local/share/mountlab", home);
    else {
        ml_err_set(e, ML_EINVAL, "no --db given and neither XDG_DATA_HOME nor HOME is set");
        return NULL;
    }
    if (mkdir_p(dir) != 0) {
        ml_err_set(e, ML_EIO, "create %s: %s", dir, strerror(errno));
        return NULL;
    }
    snprintf(c->db_buf, sizeof c->db_buf, "%s/sessions.db", dir);
    c->db_path = c->db_buf;
    return c->db_path;
}

int cli_fail(const ml_err *e)
{
    fprintf(stderr, "mountlab: %s\n", e->msg[0] ? e->msg : ml_status_str(e->code));
    return ml_status_exit(e->code);
}

int cli_usage(const char *cmd, const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "mountlab %s: ", cmd);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    const cli_command *c = cli_command_find(cmd);
    if (c)
        fprintf(stderr, "usage: mountlab %s\n", c->synopsis);
    return 2;
}

int cli_number(const char *cmd, const char *opt, const char *s, double *out)
{
    if (!s) {
        cli_usage(cmd, "%s needs a number", opt);
        return -1;
    }
    if (params_parse_double(s, out) != 0) {
        cli_usage(cmd, "%s: '%s' is not a finite number", opt, s);
        return -1;
    }
    return 0;
}

int cli_print_json(json_w *w)
{
    ml_err e = {0};
    const char *text = json_finish(w, &e);
    if (text)
        printf("%s\n", text);
    json_free(w);
    return text ? 0 : cli_fail(&e);
}

ml_status cli_threads(int spare, int *n, ml_err *e)
{
    const char *v = getenv("MOUNTLAB_THREADS");
    if (v && *v) {
        char *end;
        errno = 0;
        long k = strtol(v, &end, 10);
        if (errno || *end || end == v || k < 1 || k > DIAG_MAX_THREADS)
            return ml_err_set(e, ML_EINVAL, "MOUNTLAB_THREADS=%s: expected a whole number of threads from 1 to %d",
                              v, DIAG_MAX_THREADS);
        *n = (int)k;
        return ML_OK;
    }
    long k = sysconf(_SC_NPROCESSORS_ONLN) - spare;
    *n = k < 1 ? 1 : k > DIAG_MAX_THREADS ? DIAG_MAX_THREADS : (int)k;
    return ML_OK;
}

ml_status cli_diagnose_run(const dataset *d, const mount_params *p, const effect_set *eff, diag_data **dd,
                           diag_report *r, ml_err *e)
{
    int threads = 1;
    if (cli_threads(0, &threads, e) != ML_OK || diagnose_prepare(d, dd, e) != ML_OK)
        return e->code;
    diagnose_set_threads(*dd, threads);
    return diagnose_run(*dd, p, eff, NULL, r, e);
}

ml_status cli_open_session_store(cli_ctx *c, long long session, store **st, ml_err *e)
{
    *st = NULL;
    const char *path = cli_db_path(c, e);
    if (!path)
        return e->code;
    struct stat sb;
    if (stat(path, &sb) != 0 && errno == ENOENT)
        return ml_err_set(e, ML_ENOTFOUND, "no session %lld (the store %s does not exist yet)", session, path);
    return store_open(st, path, STORE_READONLY, e);
}
