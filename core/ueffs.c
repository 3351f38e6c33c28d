/*
 * ueffs.c - written effects compiled and owned together (see ueffs.h).
 */
#include "core/ueffs.h"

ml_status ueffs_keep(ueffs *l, ueff *u, effect_set *eff, int *id, ml_err *e)
{
    if (l->n >= UEFFS_MAX) {
        ml_err_set(e, ML_EINVAL, "%s: too many effect files (at most %d)", ueff_file(u), UEFFS_MAX);
        ueff_free(u);
        return ML_EINVAL;
    }
    ml_status st = effects_add_user(eff, u, id, e);
    if (st != ML_OK) {
        ueff_free(u);
        return st;
    }
    l->u[l->n++] = u;
    return ML_OK;
}

ml_status ueffs_add_text(ueffs *l, const char *file, const char *text, size_t len, effect_set *eff, int *id,
                         ml_err *e)
{
    ueff *u;
    ml_status st = ueff_compile(&u, file, text, len, e);
    return st != ML_OK ? st : ueffs_keep(l, u, eff, id, e);
}

void ueffs_free(ueffs *l)
{
    for (int k = 0; k < l->n; k++)
        ueff_free(l->u[k]);
    l->n = 0;
}
