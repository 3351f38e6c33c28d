/*
 * efile.c - effect files: read, compile, keep.
 */
#include "ui/efile.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

ml_status efile_load(const char *path, ueff **out, ml_err *e)
{
    *out = NULL;
    FILE *f = fopen(path, "rb");
    if (!f)
        return ml_err_set(e, ML_EIO, "cannot read effect file %s: %s", path, strerror(errno));
    char *text = malloc(UEFF_TEXT_MAX + 1);
    if (!text) {
        fclose(f);
        return ml_err_set(e, ML_ENOMEM, "%s: out of memory", path);
    }
    size_t len = fread(text, 1, UEFF_TEXT_MAX + 1, f);
    int err = ferror(f) ? errno : 0;
    fclose(f);
    ml_status st;
    if (err)
        st = ml_err_set(e, ML_EIO, "cannot read effect file %s: %s", path, strerror(err));
    else if (len > UEFF_TEXT_MAX)
        st = ml_err_set(e, ML_EINVAL, "%s: larger than %d bytes: not an effect file", path, UEFF_TEXT_MAX);
    else
        st = ueff_compile(out, path, text, len, e);
    free(text);
    return st;
}

ml_status efile_add(efile_list *l, const char *path, effect_set *eff, int *id, ml_err *e)
{
    ueff *u;
    ml_status st = efile_load(path, &u, e);
    return st != ML_OK ? st : ueffs_keep(l, u, eff, id, e);
}

ml_status efile_add_text(efile_list *l, const char *name, const char *text, effect_set *eff, int *id, ml_err *e)
{
    return ueffs_add_text(l, name, text, strlen(text), eff, id, e);
}

ml_status efile_add_all(efile_list *l, const char **paths, int n, effect_set *eff, ml_err *e)
{
    for (int k = 0; k < n; k++) {
        int id;
        ml_status st = efile_add(l, paths[k], eff, &id, e);
        if (st != ML_OK) {
            if (st != ML_EIO && st != ML_ENOMEM)
                st = e->code = ML_EINVAL;
            return st;
        }
    }
    return ML_OK;
}

void efile_list_free(efile_list *l) { ueffs_free(l); }
