/*
 * test_records.c - the one-shot commands' writes (app/records.c) on a real
 * SQLite file.
 *
 * Guards: a diagnosis is stored as its report and, when adopted, the model
 * it proposes, adopted, with the model in force as parent; a refused report
 * leaves no model behind (one transaction: before the app layer the report
 * and the model were two); nothing is adopted for DIAG_NONE, and adopting
 * an unexplained verdict is refused by records itself, storing nothing
 * (issue 22: only its caller, cli_diagnose, refused it); an
 * identification stores the model and the report naming it together, and
 * neither when the report cannot be made; an import is a session.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/records.h"
#include "tests/helpers/test_tmpdir.h"

static int setup(void **state)
{
    (void)state;
    return test_tmpdir_setup("test_records");
}

static int teardown(void **state)
{
    (void)state;
    return test_tmpdir_teardown();
}

/* A store holding one imported session of two steps; *sid its id. */
static store *store_with_session(const char *name, int64_t *sid)
{
    ml_err e = {0};
    store *st;
    assert_int_equal(store_open(&st, test_tmpdir_path(name), 0, &e), ML_OK);
    dataset *d = NULL;
    assert_int_equal(ds_new(&d, &e), ML_OK);
    ds_run *r = ds_add_run(d, 1, TEST_STIFFNESS);
    assert_non_null(r);
    for (int k = 0; k < 2; k++) {
        ds_step *s = ds_add_step(r, k + 1, 10.0 * (k + 1), 1.0, 0.0, 0.05);
        assert_non_null(s);
        for (int i = 0; i < 8; i++)
            assert_int_equal(ds_add_sample(d, s, i * 1e-3, 1.0, 0.01 * i, 2.0 * i, NULL), ML_OK);
    }
    assert_int_equal(records_import(st, d, "ada", "imported", sid, &e), ML_OK);
    assert_true(*sid > 0);
    ds_free(d);
    return st;
}

static size_t nmodels(store *st)
{
    store_model *m = NULL;
    size_t n = 0;
    ml_err e = {0};
    assert_int_equal(store_list_models(st, &m, &n, NULL, &e), ML_OK);
    free(m);
    return n;
}

static void test_diagnosis_adopted(void **state)
{
    (void)state;
    int64_t sid = 0, new_id = 0, in_force = 0;
    store *st = store_with_session("diag.db", &sid);
    ml_err e = {0};
    mount_params p;
    effect_set eff;
    assert_int_equal(store_get_adopted_model(st, &p, &eff, &in_force, NULL, &e), ML_OK);
    size_t before = nmodels(st);
    diag_report r;
    memset(&r, 0, sizeof r);
    r.verdict = DIAG_REFIT;
    r.p_before = r.p_after = params_nominal();
    r.p_after.K_r *= 1.1;
    r.eff_before = r.eff_after = effects_none();
    assert_int_equal(records_store_diagnosis(st, sid, &r, "{\"verdict\": \"refit\"}", 1, in_force, &new_id, &e),
                     ML_OK);
    assert_true(new_id > 0);
    assert_int_equal(nmodels(st), before + 1);
    int64_t adopted = 0;
    assert_int_equal(store_get_adopted_model(st, &p, &eff, &adopted, NULL, &e), ML_OK);
    assert_int_equal(adopted, new_id);
    assert_true(p.K_r == r.p_after.K_r);
    store_model m;
    assert_int_equal(store_get_model(st, new_id, &m, NULL, &e), ML_OK);
    assert_int_equal(m.parent, in_force);
    char *js = NULL;
    assert_int_equal(store_get_report(st, sid, "diagnose", &js, &e), ML_OK);
    assert_non_null(strstr(js, "refit"));
    free(js);

    /* a report the store refuses (not JSON): no model either */
    assert_int_equal(records_store_diagnosis(st, sid, &r, "not json", 1, adopted, &new_id, &e), ML_EINVAL);
    assert_int_equal(new_id, 0);
    assert_int_equal(nmodels(st), before + 1);
    /* nothing to adopt */
    r.verdict = DIAG_NONE;
    assert_int_equal(records_store_diagnosis(st, sid, &r, "{\"verdict\": \"none\"}", 1, adopted, &new_id, &e),
                     ML_OK);
    assert_int_equal(new_id, 0);
    assert_int_equal(nmodels(st), before + 1);
    /* unexplained: refused with the reason, no model and no new report */
    r.verdict = DIAG_UNEXPLAINED;
    e = (ml_err){0};
    assert_int_equal(
        records_store_diagnosis(st, sid, &r, "{\"verdict\": \"unexplained\"}", 1, adopted, &new_id, &e),
        ML_EINVAL);
    assert_non_null(strstr(e.msg, "unexplained"));
    assert_int_equal(new_id, 0);
    assert_int_equal(nmodels(st), before + 1);
    int64_t still = 0;
    assert_int_equal(store_get_adopted_model(st, &p, &eff, &still, NULL, &e), ML_OK);
    assert_int_equal(still, adopted);
    assert_int_equal(store_get_report(st, sid, "diagnose", &js, &e), ML_OK);
    assert_null(strstr(js, "unexplained"));
    free(js);
    /* without adopt the report is stored */
    assert_int_equal(
        records_store_diagnosis(st, sid, &r, "{\"verdict\": \"unexplained\"}", 0, adopted, &new_id, &e), ML_OK);
    assert_int_equal(nmodels(st), before + 1);
    store_close(st);
}

static char *make_report(long long model, void *arg, ml_err *e)
{
    if (arg) {
        ml_err_set(e, ML_ENOMEM, "no memory for the report");
        return NULL;
    }
    char *s = malloc(64);
    if (s)
        snprintf(s, 64, "{\"model\": %lld}", model);
    return s;
}

static void test_identification_together(void **state)
{
    (void)state;
    int64_t sid = 0, id = 0;
    store *st = store_with_session("ident.db", &sid);
    ml_err e = {0};
    size_t before = nmodels(st);
    mount_params p = params_nominal();
    char *json = NULL;
    int fail = 1;
    assert_int_equal(records_store_identification(st, sid, 0, &p, make_report, &fail, &id, &json, &e), ML_ENOMEM);
    assert_true(id == 0 && json == NULL);
    assert_int_equal(nmodels(st), before);
    assert_int_equal(records_store_identification(st, sid, 0, &p, make_report, NULL, &id, &json, &e), ML_OK);
    assert_true(id > 0);
    char want[64];
    snprintf(want, sizeof want, "{\"model\": %lld}", (long long)id);
    assert_string_equal(json, want);
    free(json);
    assert_int_equal(nmodels(st), before + 1);
    char *js = NULL;
    assert_int_equal(store_get_report(st, sid, "identify", &js, &e), ML_OK);
    assert_non_null(strstr(js, want + 1));
    free(js);
    store_close(st);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_diagnosis_adopted),
        cmocka_unit_test(test_identification_together),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
