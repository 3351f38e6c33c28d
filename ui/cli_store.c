/*
 * cli_store.c - `import`, `export` and `sessions`: raw CSV in and out of the
 * session store (docs/cli.md, docs/raw-csv.md).
 *
 *     mountlab import FILE [--json] [--operator NAME] [--note TEXT]
 *     mountlab export SESSION --csv FILE
 *     mountlab export SESSION --results FILE [--json]    (ui/cli_export.c)
 *     mountlab export SESSION --uff FILE                 (ui/cli_export.c)
 *     mountlab sessions [--json] [--operator NAME] [--test TEST]
 *                       [--search TEXT] [--since DATE] [--until DATE]
 *
 * FILE may be gzip-compressed (recognised by its magic bytes, read through
 * `gzip -dc`) or "-" for stdin; an export to a name ending in ".gz" is
 * compressed the same way, "-" writes stdout.  An export is written to a
 * temporary file and renamed into place, so FILE is never left half-written.
 * DATE is YYYY-MM-DD or YYYY-MM-DDTHH:MM[:SS][Z], UTC.
 *
 * Exit status: 0 done; 2 refused (bad arguments, a malformed file, with
 * FILE:LINE, an unknown session); 1 a store or I/O failure.
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "app/login.h"
#include "app/records.h"
#include "db/rawcsv.h"
#include "db/store.h"
#include "ui/cli.h"

/* 'text' quoted for sh -c. */
static char *sh_quote(const char *s)
{
    size_t n = 3;
    for (const char *c = s; *c; c++)
        n += *c == '\'' ? 4 : 1;
    char *q = malloc(n), *o = q;
    if (!q)
        return NULL;
    *o++ = '\'';
    for (const char *c = s; *c; c++) {
        if (*c == '\'') {
            memcpy(o, "'\\''", 4);
            o += 4;
        } else {
            *o++ = *c;
        }
    }
    *o++ = '\'';
    *o = 0;
    return q;
}

static FILE *pipe_cmd(const char *fmt, const char *path, const char *mode)
{
    char *q = sh_quote(path);
    if (!q)
        return NULL;
    size_t n = strlen(fmt) + strlen(q);
    char *cmd = malloc(n);
    FILE *f = NULL;
    if (cmd) {
        snprintf(cmd, n, fmt, q);
        f = popen(cmd, mode);
    }
    free(cmd);
    free(q);
    return f;
}

static int ends_with(const char *s, const char *tail)
{
    size_t a = strlen(s), b = strlen(tail);
    return a >= b && strcmp(s + a - b, tail) == 0;
}

/* Read and parse FILE (plain, gzip or "-"). */
static ml_status read_csv(const char *path, dataset **d, ml_err *e)
{
    if (strcmp(path, "-") == 0)
        return rawcsv_read(stdin, "stdin", d, e);
    FILE *f = fopen(path, "rb");
    if (!f)
        return ml_err_set(e, errno == ENOENT ? ML_ENOTFOUND : ML_EIO, "open %s: %s", path, strerror(errno));
    unsigned char magic[2] = {0};
    int gz = fread(magic, 1, 2, f) == 2 && magic[0] == 0x1f && magic[1] == 0x8b;
    if (!gz) {
        rewind(f);
        ml_status s = rawcsv_read(f, path, d, e);
        fclose(f);
        return s;
    }
    fclose(f);
    FILE *p = pipe_cmd("gzip -dc -- %s", path, "r");
    if (!p)
        return ml_err_set(e, ML_EIO, "gzip -dc %s: %s", path, strerror(errno));
    ml_status s = rawcsv_read(p, path, d, e);
    int st = pclose(p);
    if (st != 0) {
        ds_free(*d);
        *d = NULL;
        return ml_err_set(e, ML_EPARSE, "%s: not a valid gzip file (gzip -dc exited with %d)", path,
                          WIFEXITED(st) ? WEXITSTATUS(st) : st);
    }
    return s;
}

static int open_store(cli_ctx *c, store **st, ml_err *e)
{
    const char *path = cli_db_path(c, e);
    if (!path)
        return -1;
    return store_open(st, path, 0, e) == ML_OK ? 0 : -1;
}

int cli_import(cli_ctx *c, int argc, char **argv)
{
    const char *file = NULL, *op = NULL, *note = NULL;
    int json = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--json") == 0)
            json = 1;
        else if (strcmp(argv[i], "--operator") == 0 && i + 1 < argc)
            op = argv[++i];
        else if (strcmp(argv[i], "--note") == 0 && i + 1 < argc)
            note = argv[++i];
        else if ((argv[i][0] != '-' || strcmp(argv[i], "-") == 0) && !file)
            file = argv[i];
        else
            return cli_usage("import", "unexpected argument '%s'", argv[i]);
    }
    if (!file)
        return cli_usage("import", "which file?");
    ml_err e = {0};
    dataset *d = NULL;
    if (read_csv(file, &d, &e) != ML_OK)
        return cli_fail(&e);
    if (!op)
        op = ds_get_meta(d, "operator");
    char who[LOGIN_NAME_LEN];
    if (!op)
        op = login_name(who, sizeof who);
    if (!note)
        note = ds_get_meta(d, "notes");
    store *st;
    int64_t sid = 0;
    if (open_store(c, &st, &e) != 0) {
        ds_free(d);
        return cli_fail(&e);
    }
    ml_status s = records_import(st, d, op, note, &sid, &e);
    store_close(st);
    if (s != ML_OK) {
        ds_free(d);
        return cli_fail(&e);
    }
    size_t steps = ds_count_steps(d), samples = ds_count_samples(d);
    int status = 0;
    if (json) {
        json_w w;
        json_init(&w, JSON_SPACED);
        json_open_object(&w);
        json_member_int(&w, "session", sid);
        json_write_key(&w, "runs");
        json_write_uint(&w, d->nruns);
        json_write_key(&w, "steps");
        json_write_uint(&w, steps);
        json_write_key(&w, "samples");
        json_write_uint(&w, samples);
        json_close_object(&w);
        status = cli_print_json(&w);
    } else {
        printf("imported %s as session %lld: %zu runs, %zu steps, %zu samples\n", file, (long long)sid, d->nruns,
               steps, samples);
    }
    ds_free(d);
    return status;
}

/* Write d to path through a temporary file renamed into place. */
static ml_status write_csv(const char *path, const dataset *d, ml_err *e)
{
    if (strcmp(path, "-") == 0)
        return rawcsv_write(stdout, d, e);
    size_t n = strlen(path) + 32;
    char *tmp = malloc(n);
    if (!tmp)
        return ml_err_set(e, ML_ENOMEM, "export: out of memory");
    snprintf(tmp, n, "%s.tmp%ld", path, (long)getpid());
    int gz = ends_with(path, ".gz");
    FILE *f = gz ? pipe_cmd("gzip -c > %s", tmp, "w") : fopen(tmp, "wb");
    if (!f) {
        ml_err_set(e, ML_EIO, "create %s: %s", tmp, strerror(errno));
        free(tmp);
        return ML_EIO;
    }
    ml_status s = rawcsv_write(f, d, e);
    int rc = gz ? pclose(f) : fclose(f);
    if (s == ML_OK && rc != 0)
        s = ml_err_set(e, ML_EIO, "write %s: %s", path, gz ? "gzip failed" : strerror(errno));
    if (s == ML_OK && rename(tmp, path) != 0)
        s = ml_err_set(e, ML_EIO, "rename %s to %s: %s", tmp, path, strerror(errno));
    if (s != ML_OK)
        unlink(tmp);
    free(tmp);
    return s;
}

int cli_export(cli_ctx *c, int argc, char **argv)
{
    const char *file = NULL, *sess = NULL, *opt = NULL;
    int json = 0;
    for (int i = 1; i < argc; i++) {
        if ((strcmp(argv[i], "--csv") == 0 || strcmp(argv[i], "--results") == 0 ||
             strcmp(argv[i], "--uff") == 0) &&
            i + 1 < argc) {
            if (opt)
                return cli_usage("export", "one of --csv, --results, --uff at a time");
            opt = argv[i];
            file = argv[++i];
        } else if (strcmp(argv[i], "--json") == 0)
            json = 1;
        else if (argv[i][0] != '-' && !sess)
            sess = argv[i];
        else
            return cli_usage("export", "unexpected argument '%s'", argv[i]);
    }
    char *end = NULL;
    long long sid = sess ? strtoll(sess, &end, 10) : 0;
    if (!sess || !*sess || *end || sid < 1)
        return cli_usage("export", "SESSION must be a session number (see `mountlab sessions`)");
    if (!file)
        return cli_usage("export", "where to? (--csv FILE, --results FILE or --uff FILE)");
    if (json && strcmp(opt, "--results") != 0)
        return cli_usage("export", "--json goes with --results");
    if (strcmp(opt, "--results") == 0)
        return cli_export_results(c, sid, file, json ? CLI_EXPORT_JSON : CLI_EXPORT_RESULTS);
    if (strcmp(opt, "--uff") == 0)
        return cli_export_results(c, sid, file, CLI_EXPORT_UFF);
    ml_err e = {0};
    store *st;
    if (open_store(c, &st, &e) != 0)
        return cli_fail(&e);
    dataset *d = NULL;
    ml_status s = store_load_session(st, sid, &d, &e);
    store_close(st);
    if (s == ML_OK)
        s = write_csv(file, d, &e);
    ds_free(d);
    return s == ML_OK ? 0 : cli_fail(&e);
}

/* YYYY-MM-DD[THH:MM[:SS]][Z] (UTC) as Unix seconds; -1 if malformed. */
static int64_t parse_date(const char *s)
{
    struct tm tm = {0};
    int used = 0;
    if (sscanf(s, "%4d-%2d-%2d%n", &tm.tm_year, &tm.tm_mon, &tm.tm_mday, &used) != 3 || used != 10)
        return -1;
    const char *r = s + used;
    if (*r == 'T' || *r == ' ') {
        int n2 = 0;
        if (sscanf(r + 1, "%2d:%2d%n", &tm.tm_hour, &tm.tm_min, &n2) != 2 || n2 != 5)
            return -1;
        r += 1 + n2;
        if (*r == ':') {
            if (sscanf(r + 1, "%2d%n", &tm.tm_sec, &n2) != 1 || n2 != 2)
                return -1;
            r += 3;
        }
    }
    if (*r == 'Z')
        r++;
    if (*r || tm.tm_mon < 1 || tm.tm_mon > 12 || tm.tm_mday < 1 || tm.tm_mday > 31 || tm.tm_hour > 23 ||
        tm.tm_min > 59 || tm.tm_sec > 60)
        return -1;
    tm.tm_year -= 1900;
    tm.tm_mon -= 1;
    return (int64_t)timegm(&tm);
}

int cli_sessions(cli_ctx *c, int argc, char **argv)
{
    store_filter f = {0};
    int json = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--json") == 0) {
            json = 1;
            continue;
        }
        if (!v || (strcmp(a, "--operator") && strcmp(a, "--test") && strcmp(a, "--search") &&
                   strcmp(a, "--since") && strcmp(a, "--until")))
            return cli_usage("sessions", "unexpected argument '%s'", a);
        i++;
        if (strcmp(a, "--operator") == 0)
            f.operator_ = v;
        else if (strcmp(a, "--search") == 0)
            f.search = v;
        else if (strcmp(a, "--test") == 0) {
            if (mount_test_parse(v, 1) < 0)
                return cli_usage("sessions", "--test: '%s' is not a rig test", v);
            f.test = v;
        } else {
            int64_t t = parse_date(v);
            if (t < 0)
                return cli_usage("sessions", "%s: '%s' is not a date (YYYY-MM-DD[THH:MM[:SS]], UTC)", a, v);
            if (strcmp(a, "--since") == 0)
                f.since = t;
            else
                f.until = t > 0 ? t : 1;
        }
    }
    ml_err e = {0};
    store *st;
    if (open_store(c, &st, &e) != 0)
        return cli_fail(&e);
    store_session *ls = NULL;
    size_t n = 0;
    ml_status s = store_list_sessions(st, &f, &ls, &n, &e);
    store_close(st);
    if (s != ML_OK)
        return cli_fail(&e);
    int status = 0;
    if (json) {
        json_w w;
        json_init(&w, JSON_SPACED);
        json_open_array(&w);
        json_set_separator(&w, ",\n "); /* one session a line */
        for (size_t i = 0; i < n; i++) {
            json_open_object(&w);
            json_member_int(&w, "session", ls[i].id);
            json_member_str(&w, "started", ls[i].started_iso);
            json_member_str(&w, "operator", ls[i].operator_);
            json_member_int(&w, "runs", ls[i].nruns);
            json_member_str(&w, "note", ls[i].note);
            json_close_object(&w);
        }
        json_close_array(&w);
        status = cli_print_json(&w);
    } else {
        printf("%7s  %-20s  %-12s %4s %5s %9s  %-20s %s\n", "session", "started (UTC)", "operator", "runs",
               "steps", "samples", "tests", "note");
        for (size_t i = 0; i < n; i++) {
            char note[64];
            snprintf(note, sizeof note, "%s", ls[i].note);
            for (char *p = note; *p; p++)
                if (*p == '\n')
                    *p = ' ';
            printf("%7lld  %-20s  %-12s %4d %5zu %9zu  %-20s %s%s\n", (long long)ls[i].id, ls[i].started_iso,
                   ls[i].operator_, ls[i].nruns, ls[i].nsteps, ls[i].nsamples, ls[i].tests, note,
                   ls[i].ended ? "" : " (open or interrupted)");
        }
    }
    free(ls);
    return status;
}
