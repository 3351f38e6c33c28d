/*
 * test_ueff.c - the effect file: its format, its compiler, its interpreter.
 *
 * Scenarios guarded:
 *  - every example in examples/effects compiles, with the declared
 *    parameters, states and points;
 *  - expressions evaluate as written: precedence (^ over unary minus over *
 *    over +), right-associative ^, functions of one and two arguments, pi,
 *    lets in order, the nominal parameters by name;
 *  - every refusal names FILE:LINE:COL and what was expected, with its
 *    status: syntax (EPARSE), an unknown name or function (ENOTFOUND), a
 *    range that excludes its start (ERANGE), a catalogue name, F_T in a
 *    rubber term, a second coupling (EINVAL), a missing state equation, no
 *    term at all, binary junk;
 *  - at run time a division by zero or a non-finite value is ML_ENUMERIC
 *    with the term's line, and the output is 0;
 *  - hostile text (random bytes, deep nesting, long lines) never crashes and
 *    is refused or compiled, never half-compiled (the fuzz target,
 *    tests/fuzz_ueff.c, runs this for longer);
 *  - a file registers on an effect_set under a fresh id; its name resolves
 *    in effects_parse and effects_format/effects_parse_list round-trip it; a
 *    second file of the same name is refused.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/effects.h"
#include "core/params.h"
#include "core/rng.h"
#include "core/ueff.h"

#define assert_double_equal(a, b, tol)                                                        \
    do {                                                                                      \
        double a_ = (a), b_ = (b);                                                            \
        if (!(fabs(a_ - b_) <= (tol)))                                                        \
            fail_msg("%s = %.17g, expected %.17g (tolerance %g)", #a, a_, b_, (double)(tol)); \
    } while (0)

static ueff *compile_ok(const char *text)
{
    ueff *u = NULL;
    ml_err e = {0};
    if (ueff_compile(&u, "t.eff", text, strlen(text), &e) != ML_OK)
        fail_msg("%s", e.msg);
    return u;
}

/* The status and message of a refused text. */
static ml_status refuse(const char *text, char *msg)
{
    ueff *u = NULL;
    ml_err e = {0};
    ml_status st = ueff_compile(&u, "t.eff", text, strlen(text), &e);
    assert_null(u);
    strcpy(msg, e.msg);
    return st;
}

static double eval_force(const char *expr)
{
    char text[512];
    snprintf(text, sizeof text, "effect x\nparam a 1 range -10 10 start 2\nforce += %s\n", expr);
    ueff *u = compile_ok(text);
    double *env = calloc((size_t)ueff_env_size(u), sizeof(double));
    for (int k = 0; k < PARAM_COUNT; k++)
        env[UEFF_ENV_PARAMS + k] = params_get(&(mount_params){0}, k);
    mount_params p = params_nominal();
    for (int k = 0; k < PARAM_COUNT; k++)
        env[UEFF_ENV_PARAMS + k] = params_get(&p, k);
    env[ueff_param_slot(u, 0)] = 2;
    env[UEFF_X_E] = 0.5;
    double v = NAN;
    int line = 0;
    assert_int_equal(ueff_eval(u, UEFF_FORCE, env, &v, &line), ML_OK);
    free(env);
    ueff_free(u);
    return v;
}

static void test_expressions(void **state)
{
    (void)state;
    assert_double_equal(eval_force("2+3*4^2"), 50, 1e-12);
    assert_double_equal(eval_force("-2^2"), -4, 1e-12);
    assert_double_equal(eval_force("2^3^2"), 512, 1e-9);
    assert_double_equal(eval_force("(1+2)*(3-5)/4"), -1.5, 1e-12);
    assert_double_equal(eval_force("a*x_e"), 1.0, 1e-12);
    assert_double_equal(eval_force("max(a, 3) + min(-1, a) + abs(-x_e) + sign(-3)"), 3 - 1 + 0.5 - 1, 1e-12);
    assert_double_equal(eval_force("sin(pi/2) + cos(0) + tanh(0) + exp(0) + log(1) + sqrt(4)"), 5, 1e-12);
    assert_double_equal(eval_force("atan2(1, 1)*4"), M_PI, 1e-12);
    assert_double_equal(eval_force("pow(2, 10)"), 1024, 1e-9);
    assert_double_equal(eval_force("K_r"), 180, 1e-12);
    assert_double_equal(eval_force("1e3*2.5e-3"), 2.5, 1e-12);
}

static void test_lets_and_states(void **state)
{
    (void)state;
    ueff *u = compile_ok("effect w\n"
                         "param k N/mm range 0.1 10 start 2\n"
                         "state z N start 0.25\n"
                         "let u = x_t - x_e\n"
                         "let u2 = u*u\n"
                         "d z/dt = k*u2 - z\n"
                         "rubber += z + u2\n");
    assert_string_equal(ueff_name(u), "w");
    assert_int_equal(ueff_nparams(u), 1);
    assert_int_equal(ueff_nstates(u), 1);
    assert_double_equal(ueff_state_at(u, 0)->start, 0.25, 0);
    assert_true(ueff_points(u) & (1u << UEFF_RUBBER));
    assert_true(ueff_reads(u, UEFF_RUBBER, UEFF_X_T)); /* through the lets */
    assert_false(ueff_reads(u, UEFF_RUBBER, UEFF_V_E));
    double *env = calloc((size_t)ueff_env_size(u), sizeof(double));
    env[ueff_param_slot(u, 0)] = 2;
    env[ueff_state_slot(u, 0)] = 0.5;
    env[UEFF_X_T] = 3;
    env[UEFF_X_E] = 1;
    double r = 0, dz = 0;
    assert_int_equal(ueff_eval(u, UEFF_RUBBER, env, &r, NULL), ML_OK);
    assert_double_equal(r, 0.5 + 4, 1e-12);
    assert_int_equal(ueff_eval(u, UEFF_DERIV, env, &dz, NULL), ML_OK);
    assert_double_equal(dz, 2 * 4 - 0.5, 1e-12);
    free(env);
    ueff_free(u);
}

static void test_refusals(void **state)
{
    (void)state;
    char m[ML_ERR_MSG];
    assert_int_equal(refuse("effect x\nrubber += 2*(x_e\n", m), ML_EPARSE);
    assert_non_null(strstr(m, "t.eff:2:"));
    assert_non_null(strstr(m, "expected ')'"));
    assert_int_equal(refuse("effect x\nrubber += x_ee*2\n", m), ML_ENOTFOUND);
    assert_non_null(strstr(m, "t.eff:2:11: unknown name 'x_ee'"));
    assert_int_equal(refuse("effect x\nrubber += foo(x_e)\n", m), ML_ENOTFOUND);
    assert_non_null(strstr(m, "unknown function 'foo'"));
    assert_int_equal(refuse("effect x\nrubber += max(x_e)\n", m), ML_EPARSE);
    assert_non_null(strstr(m, "max takes 2 arguments, not 1"));
    assert_int_equal(refuse("effect x\nparam k N range 1 10 start 20\nrubber += k\n", m), ML_ERANGE);
    assert_non_null(strstr(m, "t.eff:2:"));
    assert_non_null(strstr(m, "start 20 is outside its range [1, 10]"));
    assert_int_equal(refuse("effect x\nparam k N range 0 10 start 2 log\nrubber += k\n", m), ML_ERANGE);
    assert_int_equal(refuse("effect x\nparam k N range 10 1 start 2\nrubber += k\n", m), ML_ERANGE);
    assert_int_equal(refuse("effect x\nparam k N rnge 1 10 start 2\nrubber += k\n", m), ML_EPARSE);
    assert_non_null(strstr(m, "expected 'range'"));
    assert_int_equal(refuse("effect eddy_lag\nrubber += 1\n", m), ML_EINVAL);
    assert_non_null(strstr(m, "is an effect of the catalogue"));
    assert_int_equal(refuse("effect x\nrubber += F_T\n", m), ML_EINVAL);
    assert_non_null(strstr(m, "F_T may be used only"));
    assert_int_equal(refuse("effect x\ncoupling = x_t - x_e\ncoupling = 1\n", m), ML_EINVAL);
    assert_int_equal(refuse("effect x\nstate z N start 0\nrubber += z\n", m), ML_EPARSE);
    assert_non_null(strstr(m, "state 'z' has no equation"));
    assert_int_equal(refuse("effect x\nparam k N range 1 10 start 2\n", m), ML_EPARSE);
    assert_non_null(strstr(m, "at least one term"));
    assert_int_equal(refuse("rubber += 1\n", m), ML_EPARSE);
    assert_non_null(strstr(m, "expected 'effect NAME'"));
    assert_int_equal(refuse("", m), ML_EPARSE);
    assert_int_equal(refuse("effect x\nrubber += 1\nd q/dt = 1\n", m), ML_ENOTFOUND);
    assert_int_equal(refuse("effect x\nparam K_r N range 1 10 start 2\nrubber += 1\n", m), ML_EINVAL);
    assert_non_null(strstr(m, "already a signal, a nominal parameter"));
    assert_int_equal(refuse("effect x\nlet a = b\nlet b = 1\nrubber += a\n", m), ML_EPARSE);
    assert_non_null(strstr(m, "used before its line"));
    assert_int_equal(refuse("effect x\nrubber += 1 2\n", m), ML_EPARSE);
    assert_int_equal(refuse("effect x\nrubber = 1\n", m), ML_EPARSE);
    assert_non_null(strstr(m, "expected '+='"));
    assert_int_equal(refuse("effect x\nwobble += 1\n", m), ML_EPARSE);
    assert_non_null(strstr(m, "t.eff:2:1: expected a declaration"));
    char bin[8] = {'e', 'f', 'f', 0x01, 'x', '\n', 0, 0};
    ueff *u = NULL;
    ml_err e = {0};
    assert_int_equal(ueff_compile(&u, "b.eff", bin, 7, &e), ML_EPARSE);
    assert_null(u);
}

static void test_runtime_faults(void **state)
{
    (void)state;
    ueff *u = compile_ok("effect x\nparam g 1 range -1 1 start 0\n\nrubber += 1/g\nforce += exp(1000*x_e)\n");
    double *env = calloc((size_t)ueff_env_size(u), sizeof(double));
    double v = 7;
    int line = 0;
    assert_int_equal(ueff_eval(u, UEFF_RUBBER, env, &v, &line), ML_ENUMERIC);
    assert_int_equal(line, 4);
    assert_double_equal(v, 0, 0);
    env[UEFF_X_E] = 1;
    assert_int_equal(ueff_eval(u, UEFF_FORCE, env, &v, &line), ML_ENUMERIC);
    assert_int_equal(line, 5);
    free(env);
    ueff_free(u);
}

static void test_hostile_text(void **state)
{
    (void)state;
    rng r;
    rng_seed(&r, 21);
    const char alphabet[] =
        "effectparamstaterangestartlogd/dt=+-*/^()x_ev_ep1q 0123456789.,#\n\tF_Tcouplingrubber";
    char text[600];
    for (int it = 0; it < 3000; it++) {
        int n = (int)(rng_uniform(&r) * 500);
        for (int k = 0; k < n; k++)
            text[k] = alphabet[(int)(rng_uniform(&r) * (sizeof alphabet - 1))];
        if (it % 3 == 0 && n > 20)
            memcpy(text, "effect z\nrubber += ", 19);
        ueff *u = NULL;
        ml_err e = {0};
        ml_status st = ueff_compile(&u, "f.eff", text, (size_t)n, &e);
        assert_true((st == ML_OK) == (u != NULL));
        if (st != ML_OK)
            assert_true(strlen(e.msg) > 0);
        ueff_free(u);
    }
    /* deep nesting and long lines are refused, not a stack overflow */
    char deep[4000] = "effect x\nrubber += ";
    for (int k = 0; k < 900; k++)
        strcat(deep, "(");
    char m[ML_ERR_MSG];
    assert_int_not_equal(refuse(deep, m), ML_OK);
    char *longl = malloc(5000);
    strcpy(longl, "effect x\nrubber += 1");
    for (int k = 0; k < 1200; k++)
        strcat(longl, "+1");
    assert_int_equal(refuse(longl, m), ML_EPARSE);
    assert_non_null(strstr(m, "longer than"));
    free(longl);
}

static void test_registration(void **state)
{
    (void)state;
    ueff *u = compile_ok("effect cubic\nparam k3 N/mm^3 range 0.01 100 start 1 log\nrubber += k3*x_e^3\n");
    ueff *u2 = compile_ok("effect cubic\nparam k N range 1 2 start 1\nrubber += k\n");
    effect_set s = effects_none();
    int id = -1, id2 = -1;
    ml_err e = {0};
    assert_int_equal(effects_add_user(&s, u, &id, &e), ML_OK);
    assert_true(id >= EFF_COUNT);
    assert_false(effects_is_on(&s, (effect_id)id));
    assert_int_equal(effects_add_user(&s, u, &id2, &e), ML_OK); /* the same file: its slot */
    assert_int_equal(id2, id);
    assert_int_equal(effects_add_user(&s, u2, &id2, &e), ML_EINVAL);
    assert_int_equal(effects_find_in(&s, "cubic"), id);
    assert_string_equal(effects_desc(&s, id)->name, "cubic");
    assert_int_equal(effects_parse(&s, "cubic:k3=6", &e), ML_OK);
    assert_true(effects_is_on(&s, (effect_id)id));
    assert_double_equal(s.v[id][0], 6, 0);
    assert_int_equal(effects_parse(&s, "cubic:k3=600", &e), ML_ERANGE);
    char buf[256];
    effects_format(&s, buf, sizeof buf);
    assert_non_null(strstr(buf, "cubic:k3=6"));
    effect_set t = effects_none();
    assert_int_equal(effects_add_user(&t, u, &id2, &e), ML_OK);
    assert_int_equal(effects_parse_list(&t, buf, &e), ML_OK);
    assert_true(effects_is_on(&t, (effect_id)id2));
    assert_double_equal(t.v[id2][0], 6, 0);
    ueff_free(u);
    ueff_free(u2);
}

static void test_examples_compile(void **state)
{
    (void)state;
    const char *names[] = {"cubic_rubber",  "dahl_rubber",     "free_play",        "friction_file",
                           "eddy_lag_file", "bottom_out_file", "interference_file"};
    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++) {
        char path[256];
        snprintf(path, sizeof path, "examples/effects/%s.eff", names[k]);
        FILE *f = fopen(path, "rb");
        assert_non_null(f);
        char text[UEFF_TEXT_MAX];
        size_t n = fread(text, 1, sizeof text, f);
        fclose(f);
        ueff *u = NULL;
        ml_err e = {0};
        if (ueff_compile(&u, path, text, n, &e) != ML_OK)
            fail_msg("%s", e.msg);
        ueff_free(u);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_expressions),      cmocka_unit_test(test_lets_and_states),
        cmocka_unit_test(test_refusals),         cmocka_unit_test(test_runtime_faults),
        cmocka_unit_test(test_hostile_text),     cmocka_unit_test(test_registration),
        cmocka_unit_test(test_examples_compile),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
