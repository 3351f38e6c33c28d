/*
 * rawcsv.c - strict reader and exact writer of raw sweep CSV v1 (rawcsv.h).
 *
 * Workload: files of ~80k rows x 11 columns, imported whole.  The reader
 * copies one line at a time into a scratch buffer, cuts it at the commas in
 * place and converts each field with strtod (end pointer and isfinite
 * checked), so it allocates only the dataset itself.  Any bytes at all may
 * arrive (it is fuzzed), so every field is checked before it is trusted.
 */
#include "db/rawcsv.h"

#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/json.h"

static const char *const required[] = {"run",         "test", "step",      "freq_hz",         "bias_a", "osc_a",
                                       "disp_amp_mm", "t_s",  "current_a", "displacement_mm", "force_n"};
/* Extension: an optional set-point column, the engine-force amplitude of
 * the transmissibility test (N), anywhere among the extra columns; it is a
 * step's set-point, not a channel.  Files without it read as 0. */
#define FORCE_AMP_COL "force_amp_n"
enum { NREQ = sizeof required / sizeof required[0], MAXCOL = NREQ + DS_MAX_EXTRA + 1 };
/* Extension (issue 23): the metadata `appended_runs=RUN@TIME,...` names the
 * runs appended to the session later (`mountlab run --append`), each with
 * its start (UTC, YYYY-MM-DDTHH:MM:SSZ); such a run was recorded on the
 * rig's clock afresh, so t_s may restart at its first line (and rises
 * strictly from there).  Not kept as metadata: the runs carry it. */
#define APPENDED_KEY "appended_runs"
#define APPENDED_MAX 256

typedef struct parser {
    const char *name;
    size_t line;
    dataset *d;
    char *buf; /* the current line, NUL-terminated, cut at commas */
    size_t cap;
    int ncol; /* columns of the header; 0 before it */
    double last_t;
    int have_t;
    ds_run *run;
    ds_step *step;
    int famp;         /* column of force_amp_n, or -1 */
    int xcol[MAXCOL]; /* column of extra channel k */
    int nappended, have_appended;
    struct {
        int run_no, seen;
        int64_t started;
    } appended[APPENDED_MAX];
    ml_err *e;
} parser;

static ml_status fail(parser *p, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

static ml_status fail(parser *p, const char *fmt, ...)
{
    char what[384];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    return ml_err_set(p->e, ML_EPARSE, "%s:%zu: %s", p->name, p->line, what);
}

/* A finite double occupying all of s. */
static int parse_num(const char *s, double *out)
{
    if (!*s || isspace((unsigned char)*s))
        return -1;
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (*end || end == s || !isfinite(v))
        return -1;
    *out = v;
    return 0;
}

/* A positive decimal integer occupying all of s. */
static int parse_pos_int(const char *s, int *out)
{
    if (!isdigit((unsigned char)*s))
        return -1;
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (*end || errno == ERANGE || v < 1 || v > INT_MAX)
        return -1;
    *out = (int)v;
    return 0;
}

static int is_ident(const char *s)
{
    if (!*s)
        return 0;
    for (; *s; s++)
        if (!isalnum((unsigned char)*s) && *s != '_' && *s != '.' && *s != '-')
            return 0;
    return 1;
}

/* "2026-12-17T21:04:05Z" exactly (the writer's form), as Unix s. */
static int parse_utc(const char *s, size_t len, int64_t *out)
{
    struct tm tm = {0};
    int used = -1;
    if (len != 20 ||
        sscanf(s, "%4d-%2d-%2dT%2d:%2d:%2dZ%n", &tm.tm_year, &tm.tm_mon, &tm.tm_mday, &tm.tm_hour, &tm.tm_min,
               &tm.tm_sec, &used) != 6 ||
        used != 20)
        return -1;
    tm.tm_year -= 1900;
    tm.tm_mon -= 1;
    time_t t = timegm(&tm);
    struct tm back;
    char again[32];
    if (t == (time_t)-1 || !gmtime_r(&t, &back) ||
        strftime(again, sizeof again, "%Y-%m-%dT%H:%M:%SZ", &back) != 20 ||
        memcmp(again, s, 20) != 0) /* 2026-02-30 and the like */
        return -1;
    *out = (int64_t)t;
    return 0;
}

/* appended_runs=RUN@TIME[,RUN@TIME...] */
static ml_status appended_runs(parser *p, const char *val)
{
    if (p->have_appended)
        return fail(p, "metadata '%s' given twice", APPENDED_KEY);
    p->have_appended = 1;
    const char *c = val;
    while (*c) {
        const char *at = strchr(c, '@'), *end = c + strcspn(c, ",");
        char num[16];
        int run_no;
        int64_t t;
        if (!at || at > end || at - c >= (int)sizeof num)
            return fail(p, "%s: '%.40s' is not RUN@YYYY-MM-DDTHH:MM:SSZ", APPENDED_KEY, c);
        snprintf(num, sizeof num, "%.*s", (int)(at - c), c);
        if (parse_pos_int(num, &run_no) != 0 || parse_utc(at + 1, (size_t)(end - at - 1), &t) != 0)
            return fail(p, "%s: '%.*s' is not RUN@YYYY-MM-DDTHH:MM:SSZ", APPENDED_KEY,
                        (int)(end - c < 40 ? end - c : 40), c);
        for (int k = 0; k < p->nappended; k++)
            if (p->appended[k].run_no == run_no)
                return fail(p, "%s: run %d named twice", APPENDED_KEY, run_no);
        if (p->nappended == APPENDED_MAX)
            return fail(p, "%s: more than %d runs", APPENDED_KEY, APPENDED_MAX);
        p->appended[p->nappended].run_no = run_no;
        p->appended[p->nappended].seen = 0;
        p->appended[p->nappended++].started = t;
        c = *end ? end + 1 : end;
        if (*end && !*c)
            return fail(p, "%s: a trailing comma", APPENDED_KEY);
    }
    if (!p->nappended)
        return fail(p, "%s: names no run", APPENDED_KEY);
    return ML_OK;
}

/* Its index in appended_runs, or -1. */
static int appended_index(const parser *p, int run_no)
{
    for (int k = 0; k < p->nappended; k++)
        if (p->appended[k].run_no == run_no)
            return k;
    return -1;
}

/* "# key=value": metadata when key is an identifier; any other comment is
 * ignored. */
static ml_status comment_line(parser *p, char *s)
{
    s++;
    while (*s == ' ' || *s == '\t')
        s++;
    char *eq = strchr(s, '=');
    if (!eq)
        return ML_OK;
    char *kend = eq;
    while (kend > s && (kend[-1] == ' ' || kend[-1] == '\t'))
        kend--;
    char save = *kend;
    *kend = 0;
    if (!is_ident(s)) {
        *kend = save;
        return ML_OK;
    }
    const char *val = eq + 1;
    if (strlen(s) >= DS_NAME_LEN)
        return fail(p, "metadata key '%s' is too long", s);
    if (strcmp(s, "sample_rate_hz") == 0) {
        double v;
        if (parse_num(val, &v) != 0 || v <= 0)
            return fail(p, "sample_rate_hz '%s' is not a positive number", val);
        if (p->d->sample_rate_hz != 0)
            return fail(p, "metadata '%s' given twice", s);
        p->d->sample_rate_hz = v;
        return ML_OK;
    }
    if (strcmp(s, APPENDED_KEY) == 0) {
        if (p->ncol)
            return fail(p, "metadata '%s' after the header (it must precede the samples)", APPENDED_KEY);
        return appended_runs(p, val);
    }
    if (ds_get_meta(p->d, s))
        return fail(p, "metadata '%s' given twice", s);
    ml_status st = ds_set_meta(p->d, s, val);
    if (st == ML_ERANGE)
        return fail(p, "more than %s metadata entries", "32");
    if (st != ML_OK)
        return ml_err_set(p->e, ML_ENOMEM, "%s:%zu: out of memory", p->name, p->line);
    return ML_OK;
}

/* Cut s at commas; returns the field count (MAXCOL + 1 means too many). */
static int split(char *s, char **f)
{
    int n = 0;
    for (;;) {
        if (n == MAXCOL + 1)
            return n;
        f[n++] = s;
        char *c = strchr(s, ',');
        if (!c)
            return n;
        *c = 0;
        s = c + 1;
    }
}

static ml_status header_line(parser *p, char *s)
{
    char *f[MAXCOL + 1];
    int n = split(s, f);
    for (int i = 0; i < NREQ; i++) {
        if (i >= n)
            return fail(p, "bad header: column '%s' is missing", required[i]);
        if (strcmp(f[i], required[i]) != 0) {
            char what[160];
            snprintf(what, sizeof what, "bad header: column %d must be '%s', found '%.64s'", i + 1, required[i],
                     f[i]);
            return fail(p, "%s", what);
        }
    }
    p->famp = -1;
    for (int i = NREQ; i < n; i++)
        if (strcmp(f[i], FORCE_AMP_COL) == 0 && p->famp < 0)
            p->famp = i;
    if (n - NREQ - (p->famp >= 0) > DS_MAX_EXTRA)
        return fail(p, "bad header: more than %s extra columns", "4");
    int nx = 0;
    for (int i = NREQ; i < n; i++) {
        if (!is_ident(f[i]) || strlen(f[i]) >= DS_NAME_LEN)
            return fail(p, "bad header: extra column name '%.64s' is not a short identifier", f[i]);
        for (int j = 0; j < i; j++)
            if (strcmp(f[i], f[j]) == 0)
                return fail(p, "bad header: column '%.64s' appears twice", f[i]);
        if (i == p->famp)
            continue;
        strcpy(p->d->extra_name[nx], f[i]);
        p->xcol[nx++] = i;
    }
    p->d->nextra = nx;
    p->ncol = n;
    return ML_OK;
}

/* The header's name of column i. */
static const char *col_name(const parser *p, int i)
{
    if (i < NREQ)
        return required[i];
    if (i == p->famp)
        return FORCE_AMP_COL;
    for (int k = 0; k < p->d->nextra; k++)
        if (p->xcol[k] == i)
            return p->d->extra_name[k];
    return "?";
}

static ml_status data_line(parser *p, char *s)
{
    char *f[MAXCOL + 1];
    int n = split(s, f);
    if (n != p->ncol) {
        char what[96];
        snprintf(what, sizeof what, "%d columns, the header has %d", n > MAXCOL ? n - 1 : n, p->ncol);
        return fail(p, n > MAXCOL ? "more than %s" : "%s", what);
    }
    int run_no, step_no;
    if (parse_pos_int(f[0], &run_no) != 0)
        return fail(p, "run '%.40s' is not a positive integer", f[0]);
    int test = mount_test_parse(f[1], 1);
    if (test < 0)
        return fail(p, "unknown test '%.40s'", f[1]);
    if (parse_pos_int(f[2], &step_no) != 0)
        return fail(p, "step '%.40s' is not a positive integer", f[2]);
    double v[MAXCOL];
    for (int i = 3; i < n; i++) {
        if (parse_num(f[i], &v[i]) != 0) {
            char what[128];
            snprintf(what, sizeof what, "%s '%.40s' is not a finite number", col_name(p, i), f[i]);
            return fail(p, "%s", what);
        }
    }
    int fresh = (!p->run || p->run->run_no != run_no) ? appended_index(p, run_no) : -1;
    if (p->have_t && !(v[7] > p->last_t) && fresh < 0) {
        char what[96];
        snprintf(what, sizeof what, "t_s %.17g does not rise (previous %.17g)", v[7], p->last_t);
        return fail(p, "%s", what);
    }
    p->last_t = v[7];
    p->have_t = 1;

    dataset *d = p->d;
    if (!p->run || p->run->run_no != run_no) {
        for (size_t i = 0; i < d->nruns; i++)
            if (d->runs[i].run_no == run_no)
                return fail(p, "run %s appears again after other runs", f[0]);
        p->run = ds_add_run(d, run_no, (mount_test)test);
        p->step = NULL;
        if (!p->run)
            return ml_err_set(p->e, ML_ENOMEM, "%s:%zu: out of memory", p->name, p->line);
        if (fresh >= 0) {
            p->run->appended = 1;
            p->run->started = p->appended[fresh].started;
            p->appended[fresh].seen = 1;
        }
    } else if ((int)p->run->test != test) {
        char what[128];
        snprintf(what, sizeof what, "test changes from %s to %.40s within run %d", mount_test_name(p->run->test),
                 f[1], run_no);
        return fail(p, "%s", what);
    }
    if (!p->step || p->step->step_no != step_no) {
        for (size_t j = 0; j < p->run->nsteps; j++)
            if (p->run->steps[j].step_no == step_no)
                return fail(p, "step %s appears again in its run after other steps", f[2]);
        p->step = ds_add_step(p->run, step_no, v[3], v[4], v[5], v[6]);
        if (!p->step)
            return ml_err_set(p->e, ML_ENOMEM, "%s:%zu: out of memory", p->name, p->line);
        if (p->famp >= 0) {
            if (!(v[p->famp] >= 0))
                return fail(p, "%s %.17g is negative", FORCE_AMP_COL, v[p->famp]);
            p->step->force_amp_n = v[p->famp];
        }
    } else {
        const double sp[4] = {p->step->freq_hz, p->step->bias_a, p->step->osc_a, p->step->disp_amp_mm};
        for (int i = 0; i < 4; i++)
            if (sp[i] != v[3 + i])
                return fail(p, "set-point %s changes within the step", required[3 + i]);
        if (p->famp >= 0 && v[p->famp] != p->step->force_amp_n)
            return fail(p, "set-point %s changes within the step", FORCE_AMP_COL);
    }
    double x[DS_MAX_EXTRA];
    for (int k = 0; k < d->nextra; k++)
        x[k] = v[p->xcol[k]];
    if (ds_add_sample(d, p->step, v[7], v[8], v[9], v[10], x) != ML_OK)
        return ml_err_set(p->e, ML_ENOMEM, "%s:%zu: out of memory", p->name, p->line);
    return ML_OK;
}

static ml_status one_line(parser *p, char *s, size_t len)
{
    if (len && s[len - 1] == '\r')
        s[--len] = 0;
    if (memchr(s, 0, len))
        return fail(p, "%s", "NUL byte in the line");
    if (p->line == 1)
        return strcmp(s, RAWCSV_MAGIC) == 0
                   ? ML_OK
                   : fail(p, "not a mountlab raw CSV (the first line must be '%s')", RAWCSV_MAGIC);
    if (len == 0)
        return fail(p, "%s", "empty line");
    if (s[0] == '#')
        return comment_line(p, s);
    return p->ncol ? data_line(p, s) : header_line(p, s);
}

ml_status rawcsv_parse(const char *text, size_t len, const char *name, dataset **out, ml_err *e)
{
    *out = NULL;
    parser p = {.name = name ? name : "raw CSV", .e = e};
    if (ds_new(&p.d, e) != ML_OK)
        return ml_err_prefix(e, "%s: ", p.name);
    ml_status s = ML_OK;
    size_t off = 0;
    while (s == ML_OK && (off < len || p.line == 0)) {
        const char *nl = off < len ? memchr(text + off, '\n', len - off) : NULL;
        size_t l = nl ? (size_t)(nl - (text + off)) : len - off;
        if (l + 1 > p.cap) {
            size_t ncap = p.cap ? p.cap : 256;
            while (ncap < l + 1)
                ncap *= 2;
            char *b = realloc(p.buf, ncap);
            if (!b) {
                s = ml_err_set(e, ML_ENOMEM, "%s: out of memory", p.name);
                break;
            }
            p.buf = b;
            p.cap = ncap;
        }
        if (l)
            memcpy(p.buf, text + off, l);
        p.buf[l] = 0;
        p.line++;
        s = one_line(&p, p.buf, l);
        off += l + 1;
    }
    if (s == ML_OK && ds_count_samples(p.d) == 0)
        s = fail(&p, "%s", p.ncol ? "no samples" : "no header line");
    for (int k = 0; s == ML_OK && k < p.nappended; k++)
        if (!p.appended[k].seen)
            s = fail(&p, "%s names run %d, which the file does not have", APPENDED_KEY, p.appended[k].run_no);
    free(p.buf);
    if (s != ML_OK) {
        ds_free(p.d);
        return s;
    }
    *out = p.d;
    return ML_OK;
}

ml_status rawcsv_read(FILE *f, const char *name, dataset **out, ml_err *e)
{
    *out = NULL;
    size_t n = 0, cap = 1 << 20;
    char *buf = malloc(cap);
    if (!buf)
        return ml_err_set(e, ML_ENOMEM, "%s: out of memory", name);
    for (;;) {
        if (n == cap) {
            char *b = realloc(buf, cap * 2);
            if (!b) {
                free(buf);
                return ml_err_set(e, ML_ENOMEM, "%s: out of memory", name);
            }
            buf = b;
            cap *= 2;
        }
        size_t got = fread(buf + n, 1, cap - n, f);
        n += got;
        if (got == 0)
            break;
    }
    if (ferror(f)) {
        free(buf);
        return ml_err_set(e, ML_EIO, "read %s: %s", name, strerror(errno));
    }
    ml_status s = rawcsv_parse(buf, n, name, out, e);
    free(buf);
    return s;
}

/* ---- writer -------------------------------------------------------------- */

typedef struct writer {
    FILE *f;
    char buf[1 << 16];
    size_t n;
    int err;
} writer;

static void w_flush(writer *w)
{
    if (w->n && !w->err && fwrite(w->buf, 1, w->n, w->f) != w->n)
        w->err = errno ? errno : EIO;
    w->n = 0;
}

static void w_put(writer *w, const char *s, size_t len)
{
    if (w->n + len > sizeof w->buf)
        w_flush(w);
    if (len > sizeof w->buf) {
        if (!w->err && fwrite(s, 1, len, w->f) != len)
            w->err = errno ? errno : EIO;
        return;
    }
    memcpy(w->buf + w->n, s, len);
    w->n += len;
}

static void w_str(writer *w, const char *s) { w_put(w, s, strlen(s)); }

static void w_num(writer *w, double v)
{
    char b[JSON_NUM_MAX];
    w_put(w, b, (size_t)json_fmt_double(b, v));
}

ml_status rawcsv_write(FILE *f, const dataset *d, ml_err *e)
{
    for (int k = 0; k < d->nmeta; k++) {
        const char *v = d->meta_val[k] ? d->meta_val[k] : "";
        if (!is_ident(d->meta_key[k]) || strcmp(d->meta_key[k], "sample_rate_hz") == 0 || strpbrk(v, "\r\n"))
            return ml_err_set(e, ML_EINVAL, "export: metadata '%s' cannot be written as one '# key=value' line",
                              d->meta_key[k]);
    }
    for (size_t i = 0; i < d->nruns; i++)
        if (!mount_test_on_rig(d->runs[i].test))
            return ml_err_set(e, ML_EINVAL, "export: run %d is not a rig test", d->runs[i].run_no);
    writer *w = malloc(sizeof *w);
    if (!w)
        return ml_err_set(e, ML_ENOMEM, "export: out of memory");
    w->f = f;
    w->n = 0;
    w->err = 0;
    w_str(w, RAWCSV_MAGIC "\n");
    if (d->sample_rate_hz > 0) {
        w_str(w, "# sample_rate_hz=");
        w_num(w, d->sample_rate_hz);
        w_str(w, "\n");
    }
    for (int k = 0; k < d->nmeta; k++) {
        if (strcmp(d->meta_key[k], APPENDED_KEY) == 0) /* the runs say it (below) */
            continue;
        w_str(w, "# ");
        w_str(w, d->meta_key[k]);
        w_str(w, "=");
        w_str(w, d->meta_val[k] ? d->meta_val[k] : "");
        w_str(w, "\n");
    }
    const char *sep = "# " APPENDED_KEY "=";
    for (size_t i = 0; i < d->nruns; i++) {
        if (!d->runs[i].appended)
            continue;
        char item[64];
        time_t t = (time_t)d->runs[i].started;
        struct tm tm;
        if (!gmtime_r(&t, &tm))
            memset(&tm, 0, sizeof tm);
        size_t k = (size_t)snprintf(item, sizeof item, "%s%d@", sep, d->runs[i].run_no);
        strftime(item + k, sizeof item - k, "%Y-%m-%dT%H:%M:%SZ", &tm);
        w_str(w, item);
        sep = ",";
    }
    if (sep[0] == ',')
        w_str(w, "\n");
    for (int i = 0; i < NREQ; i++) {
        w_str(w, i ? "," : "");
        w_str(w, required[i]);
    }
    /* the engine-force amplitude only where it means something: files of the
     * other tests stay exactly version 1 */
    int famp = 0;
    for (size_t i = 0; i < d->nruns; i++)
        famp |= d->runs[i].test == TEST_TRANSMISSIBILITY;
    if (famp)
        w_str(w, "," FORCE_AMP_COL);
    for (int k = 0; k < d->nextra; k++) {
        w_str(w, ",");
        w_str(w, d->extra_name[k]);
    }
    w_str(w, "\n");
    for (size_t i = 0; i < d->nruns; i++) {
        const ds_run *r = &d->runs[i];
        for (size_t j = 0; j < r->nsteps; j++) {
            const ds_step *s = &r->steps[j];
            char pre[256];
            int np = snprintf(pre, sizeof pre, "%d,%s,%d,", r->run_no, mount_test_name(r->test), s->step_no);
            const double sp[4] = {s->freq_hz, s->bias_a, s->osc_a, s->disp_amp_mm};
            for (int k = 0; k < 4; k++) {
                np += json_fmt_double(pre + np, sp[k]); /* pre has room: 4 numbers of < JSON_NUM_MAX */
                pre[np++] = ',';
            }
            char fa[JSON_NUM_MAX + 2];
            int nfa = 0;
            if (famp) {
                nfa = json_fmt_double(fa, s->force_amp_n);
                fa[nfa++] = ',';
            }
            for (size_t m = 0; m < s->n; m++) {
                w_put(w, pre, (size_t)np);
                w_num(w, s->t[m]);
                w_str(w, ",");
                w_num(w, s->current_a[m]);
                w_str(w, ",");
                w_num(w, s->disp_mm[m]);
                w_str(w, ",");
                w_num(w, s->force_n[m]);
                if (famp) {
                    w_str(w, ",");
                    w_put(w, fa, (size_t)nfa - 1);
                }
                for (int k = 0; k < d->nextra; k++) {
                    w_str(w, ",");
                    w_num(w, s->extra[k][m]);
                }
                w_str(w, "\n");
            }
        }
    }
    w_flush(w);
    if (!w->err && fflush(f) != 0)
        w->err = errno ? errno : EIO;
    int err = w->err;
    free(w);
    if (err)
        return ml_err_set(e, ML_EIO, "export: write: %s", strerror(err));
    return ML_OK;
}
