/*
 * uff.c - dataset 58 writer (uff.h): fixed columns, Fortran edit
 * descriptors, one function per dataset.
 */
#include "ui/uff.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void uff_fortran_e(double v, int w, int d, char *out)
{
    if (!isfinite(v) || d < 1 || d > 30) {
        memset(out, '*', (size_t)w);
        out[w] = 0;
        return;
    }
    char mant[64];
    int ex = 0;
    if (v != 0) {
        /* printf rounds to d significant digits: d.ddddE+xx -> 0.dddddE+(xx+1) */
        char buf[64];
        snprintf(buf, sizeof buf, "%.*E", d - 1, fabs(v));
        char *E = strchr(buf, 'E');
        ex = atoi(E + 1) + 1;
        int k = 0;
        for (const char *c = buf; c < E && k < d; c++)
            if (*c >= '0' && *c <= '9')
                mant[k++] = *c;
        mant[k] = 0;
    } else {
        memset(mant, '0', (size_t)d);
        mant[d] = 0;
    }
    char body[96];
    if (ex >= -99 && ex <= 99)
        snprintf(body, sizeof body, "%s0.%sE%c%02d", v < 0 ? "-" : "", mant, ex < 0 ? '-' : '+', abs(ex));
    else
        snprintf(body, sizeof body, "%s0.%s%c%03d", v < 0 ? "-" : "", mant, ex < 0 ? '-' : '+', abs(ex));
    int len = (int)strlen(body);
    if (len > w) {
        memset(out, '*', (size_t)w);
        out[w] = 0;
        return;
    }
    snprintf(out, (size_t)w + 1, "%*s", w, body);
}

/* Text as an A field: printable ASCII only (others become '?'), cut to
 * width; pad: left-justified and blank-filled to exactly width. */
static void a_field(char *out, const char *s, int width, int pad)
{
    if (!s || !*s)
        s = "NONE";
    int k = 0;
    for (const unsigned char *c = (const unsigned char *)s; *c && k < width; c++)
        out[k++] = (*c >= 0x20 && *c < 0x7f) ? (char)*c : '?';
    while (pad && k < width)
        out[k++] = ' ';
    out[k] = 0;
}

static void axis_record(FILE *f, const uff_axis *a)
{
    char lab[24], un[24];
    a_field(lab, a->label, 20, 1);
    a_field(un, a->units, 20, 1);
    fprintf(f, "%10d%5d%5d%5d %s %s\n", a->data_type, a->len_exp, a->force_exp, a->temp_exp, lab, un);
}

ml_status uff_write_frf(FILE *f, const uff_frf *r, ml_err *e)
{
    if (r->n == 0)
        return ml_err_set(e, ML_EINVAL, "UFF record %d: no data points", r->func_id);
    for (size_t i = 0; i < r->n; i++)
        if (!isfinite(r->freq_hz[i]) || !isfinite(creal(r->h[i])) || !isfinite(cimag(r->h[i])))
            return ml_err_set(e, ML_EINVAL, "UFF record %d: point %zu is not finite", r->func_id, i + 1);
    fprintf(f, "%6d\n%6d\n", -1, 58);
    char line[UFF_LINE + 1];
    for (int k = 0; k < 5; k++) {
        a_field(line, r->id[k], UFF_LINE, 0);
        fprintf(f, "%s\n", line);
    }
    char re[12], fe[12];
    a_field(re, r->resp_entity, 10, 1);
    a_field(fe, r->ref_entity, 10, 1);
    fprintf(f, "%5d%10d%5d%10d %s%10d%4d %s%10d%4d\n", 4, r->func_id, r->version, 0, re, r->resp_node, r->resp_dir,
            fe, r->ref_node, r->ref_dir);
    char a[16], b[16], c[16];
    uff_fortran_e(0.0, 13, 5, a);
    uff_fortran_e(0.0, 13, 5, b);
    uff_fortran_e(r->z, 13, 5, c);
    fprintf(f, "%10d%10zu%10d%s%s%s\n", 6, r->n, 0, a, b, c);
    axis_record(f, &r->x);
    axis_record(f, &r->num);
    axis_record(f, &r->den);
    axis_record(f, &r->zax);
    for (size_t i = 0; i < r->n; i++) {
        char x[16], y0[24], y1[24];
        uff_fortran_e(r->freq_hz[i], 13, 5, x);
        uff_fortran_e(creal(r->h[i]), 20, 12, y0);
        uff_fortran_e(cimag(r->h[i]), 20, 12, y1);
        fprintf(f, "%s%s%s\n", x, y0, y1);
    }
    fprintf(f, "%6d\n", -1);
    return ferror(f) ? ml_err_set(e, ML_EIO, "UFF: write failed") : ML_OK;
}
