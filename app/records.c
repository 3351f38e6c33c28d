/*
 * records.c - the one-shot commands' writes (see records.h): one
 * transaction each, rolled back whole on any failure.
 */
#include "app/records.h"

#include <stdlib.h>

ml_status records_import(store *st, const dataset *d, const char *operator_, const char *note, int64_t *session,
                         ml_err *e)
{
    return store_import_dataset(st, d, operator_, note, session, e);
}

/* Commit when s is ML_OK, roll back otherwise; returns s or the commit's failure. */
static ml_status finish(store *st, ml_status s, ml_err *e)
{
    if (s == ML_OK)
        return store_tx_commit(st, e);
    store_tx_rollback(st);
    return s;
}

ml_status records_store_diagnosis(store *st, int64_t session, const diag_report *r, const char *json, int adopt,
                                  int64_t parent, int64_t *new_id, ml_err *e)
{
    *new_id = 0;
    /* refused here, not only by the callers: an unexplained verdict's model
       explains nothing, an ambiguous one's is not yet known (effects.md), so
       nothing is stored for them */
    if (adopt && (r->verdict == DIAG_UNEXPLAINED || r->verdict == DIAG_AMBIGUOUS))
        return diagnose_adoptable(r, e);
    ml_status s = store_tx_begin(st, e);
    if (s != ML_OK)
        return s;
    s = store_add_report(st, session, "diagnose", json, e);
    if (s == ML_OK && adopt && r->verdict != DIAG_NONE) {
        mount_params p;
        effect_set eff;
        diagnose_extended_model(r, &p, &eff);
        s = store_add_model(st, parent, &p, &eff, "diagnose", session, new_id, e);
        if (s == ML_OK)
            s = store_adopt_model(st, *new_id, e);
    }
    s = finish(st, s, e);
    if (s != ML_OK)
        *new_id = 0;
    return s;
}

ml_status records_store_identification(store *st, int64_t session, int64_t parent, const mount_params *p,
                                       char *(*report)(long long model_id, void *arg, ml_err *e), void *arg,
                                       int64_t *model_id, char **json, ml_err *e)
{
    *model_id = 0;
    *json = NULL;
    effect_set none = effects_none();
    ml_status s = store_tx_begin(st, e);
    if (s != ML_OK)
        return s;
    s = store_add_model(st, parent, p, &none, "identify", session, model_id, e);
    if (s == ML_OK && !(*json = report((long long)*model_id, arg, e)))
        s = e && e->code != ML_OK ? e->code : ML_ENOMEM;
    if (s == ML_OK)
        s = store_add_report(st, session, "identify", *json, e);
    s = finish(st, s, e);
    if (s != ML_OK) {
        free(*json);
        *json = NULL;
        *model_id = 0;
    }
    return s;
}
