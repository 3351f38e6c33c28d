/*
 * ueff.c - the effect file: parsed line by line, expressions compiled by
 * recursive descent to a flat stack program, run by a small interpreter.
 *
 * Two passes over the text: the first collects the declarations (effect,
 * param, state, let names) so that a term may name a parameter declared
 * below it; the second compiles every expression.  Every message names
 * FILE:LINE:COL and what was expected there.
 */
#include "core/ueff.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/effects.h"
#include "core/params.h"

#define MAX_LETS 16
#define MAX_LINE 1000
#define STACK_MAX 48
#define CODE_MAX 4096
#define CONST_MAX 512

typedef enum opcode { OP_CONST, OP_LOAD, OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_POW, OP_NEG, OP_F1, OP_F2 } opcode;

typedef enum fn1 {
    F_ABS,
    F_SIGN,
    F_SQRT,
    F_EXP,
    F_LOG,
    F_SIN,
    F_COS,
    F_TAN,
    F_TANH,
    F_ATAN,
    F_SINH,
    F_COSH,
    NF1
} fn1;
typedef enum fn2 { F_MIN, F_MAX, F_POW, F_ATAN2, NF2 } fn2;

static const char *const fn1_names[NF1] = {"abs", "sign", "sqrt", "exp",  "log",  "sin",
                                           "cos", "tan",  "tanh", "atan", "sinh", "cosh"};
static const char *const fn2_names[NF2] = {"min", "max", "pow", "atan2"};

static const char *const signal_names[UEFF_NSIGNALS] = {"x_e", "v_e", "x_t", "v_t",    "x_s", "v_s", "q",
                                                        "p1",  "p2",  "i",   "i_bias", "t",   "F_T"};
static const char *const point_names[UEFF_NPOINTS] = {"rubber", "coupling",     "plunger", "track", "chamber",
                                                      "force",  "displacement", "current", "d/dt",  "let"};

typedef struct instr {
    int op, arg;
} instr;

typedef struct term {
    ueff_point pt;
    int target; /* UEFF_DERIV: state index; UEFF_LET: let index */
    int line;
    int off, len;             /* code */
    unsigned long long reads; /* env slots below 64 it reads, lets folded in */
} term;

struct ueff {
    char name[UEFF_NAME];
    char *file, *text;
    int np, ns, nlet, nterm;
    int state_line[UEFF_MAX_STATES]; /* where each state is declared */
    ueff_param p[UEFF_MAX_PARAMS];
    ueff_state s[UEFF_MAX_STATES];
    char let[MAX_LETS][UEFF_NAME];
    term t[UEFF_MAX_TERMS + MAX_LETS + UEFF_MAX_STATES];
    int ncode, nconst;
    instr code[CODE_MAX];
    double konst[CONST_MAX];
    unsigned points;
    int env_size;
    effect_desc desc;
    char changes[UEFF_NAME + 64];
};

/* ---- evaluation ------------------------------------------------------ */

static double apply1(int f, double x)
{
    switch (f) {
    case F_ABS:
        return fabs(x);
    case F_SIGN:
        return x > 0 ? 1.0 : (x < 0 ? -1.0 : 0.0);
    case F_SQRT:
        return sqrt(x);
    case F_EXP:
        return exp(x);
    case F_LOG:
        return log(x);
    case F_SIN:
        return sin(x);
    case F_COS:
        return cos(x);
    case F_TAN:
        return tan(x);
    case F_TANH:
        return tanh(x);
    case F_ATAN:
        return atan(x);
    case F_SINH:
        return sinh(x);
    default:
        return cosh(x);
    }
}

/* a^b, by multiplication for a small whole exponent (a cube, a square: what
 * effect files write), else pow. */
static double ipow(double a, double b)
{
    if (b == 2)
        return a * a;
    if (b == 3)
        return a * a * a;
    if (b >= -8 && b <= 8 && b == (double)(int)b) {
        int n = (int)(b < 0 ? -b : b);
        double r = 1, x = a;
        for (; n; n >>= 1, x *= x)
            if (n & 1)
                r *= x;
        return b < 0 ? 1 / r : r;
    }
    return pow(a, b);
}

static double apply2(int f, double a, double b)
{
    switch (f) {
    case F_MIN:
        return a < b ? a : b;
    case F_MAX:
        return a > b ? a : b;
    case F_POW:
        return ipow(a, b);
    default:
        return atan2(a, b);
    }
}

/* Run one term's program; returns 0, or -1 on a division by zero or a
 * non-finite result. */
static int run(const ueff *u, const term *tm, const double *env, double *out)
{
    double st[STACK_MAX];
    int sp = 0;
    const instr *c = u->code + tm->off, *end = c + tm->len;
    for (; c < end; c++) {
        switch (c->op) {
        case OP_CONST:
            st[sp++] = u->konst[c->arg];
            break;
        case OP_LOAD:
            st[sp++] = env[c->arg];
            break;
        case OP_ADD:
            sp--;
            st[sp - 1] += st[sp];
            break;
        case OP_SUB:
            sp--;
            st[sp - 1] -= st[sp];
            break;
        case OP_MUL:
            sp--;
            st[sp - 1] *= st[sp];
            break;
        case OP_DIV:
            sp--;
            if (st[sp] == 0)
                return -1;
            st[sp - 1] /= st[sp];
            break;
        case OP_POW:
            sp--;
            st[sp - 1] = ipow(st[sp - 1], st[sp]);
            break;
        case OP_NEG:
            st[sp - 1] = -st[sp - 1];
            break;
        case OP_F1:
            st[sp - 1] = apply1(c->arg, st[sp - 1]);
            break;
        default:
            sp--;
            st[sp - 1] = apply2(c->arg, st[sp - 1], st[sp]);
            break;
        }
    }
    *out = st[0];
    return isfinite(*out) ? 0 : -1;
}

static int let_slot(const ueff *u, int k) { return UEFF_ENV_PARAMS + PARAM_COUNT + u->np + u->ns + k; }

ml_status ueff_eval(const ueff *u, ueff_point pt, double *env, double *out, int *bad_line)
{
    int nout = pt == UEFF_DERIV ? u->ns : 1;
    for (int k = 0; k < nout; k++)
        out[k] = 0;
    if (!(u->points >> pt & 1u))
        return ML_OK;
    for (int j = 0; j < u->nterm; j++) {
        const term *tm = &u->t[j];
        double v;
        if (tm->pt == UEFF_LET) {
            if (run(u, tm, env, &v) != 0)
                goto bad;
            env[let_slot(u, tm->target)] = v;
            continue;
        }
        if (tm->pt != pt)
            continue;
        if (run(u, tm, env, &v) != 0)
            goto bad;
        out[pt == UEFF_DERIV ? tm->target : 0] += v;
        continue;
    bad:
        for (int k = 0; k < nout; k++)
            out[k] = 0;
        if (bad_line)
            *bad_line = tm->line;
        return ML_ENUMERIC;
    }
    return ML_OK;
}

/* ---- accessors ---------------------------------------------------------- */

void ueff_free(ueff *u)
{
    if (!u)
        return;
    free(u->file);
    free(u->text);
    free(u);
}

const char *ueff_name(const ueff *u) { return u->name; }
const char *ueff_file(const ueff *u) { return u->file; }
const char *ueff_text(const ueff *u) { return u->text; }
int ueff_nparams(const ueff *u) { return u->np; }
const ueff_param *ueff_param_at(const ueff *u, int k) { return &u->p[k]; }
int ueff_nstates(const ueff *u) { return u->ns; }
const ueff_state *ueff_state_at(const ueff *u, int k) { return &u->s[k]; }
unsigned ueff_points(const ueff *u) { return u->points; }
int ueff_env_size(const ueff *u) { return u->env_size; }
int ueff_param_slot(const ueff *u, int k)
{
    (void)u;
    return UEFF_ENV_PARAMS + PARAM_COUNT + k;
}
int ueff_state_slot(const ueff *u, int k) { return UEFF_ENV_PARAMS + PARAM_COUNT + u->np + k; }
const effect_desc *ueff_desc(const ueff *u) { return &u->desc; }
const char *ueff_point_name(ueff_point pt) { return pt < UEFF_NPOINTS ? point_names[pt] : "?"; }
const char *ueff_signal_name(ueff_signal s) { return s < UEFF_NSIGNALS ? signal_names[s] : "?"; }

int ueff_point_find(const char *name)
{
    for (int k = 0; k < UEFF_DERIV; k++)
        if (!strcmp(point_names[k], name))
            return k;
    return -1;
}

int ueff_reads(const ueff *u, ueff_point pt, ueff_signal s)
{
    for (int j = 0; j < u->nterm; j++)
        if (u->t[j].pt == pt && (u->t[j].reads >> s & 1ull))
            return 1;
    return 0;
}

int ueff_program_length(const ueff *u, ueff_point pt)
{
    int n = 0;
    for (int j = 0; j < u->nterm; j++)
        if (u->t[j].pt == pt || u->t[j].pt == UEFF_LET)
            n += u->t[j].len;
    return n;
}

/* ---- the compiler ------------------------------------------------------- */

typedef struct cx {
    ueff *u;
    ml_err *e;
    const char *file;
    int line;
    const char *base; /* the line's first character: columns count from it */
    const char *p;
    int depth, maxdepth;
    int nest;      /* parentheses and unary operators open (the recursion's depth) */
    ueff_point pt; /* the term being compiled */
    int let_limit; /* a let may read only the lets before it */
    unsigned long long reads;
    ml_status st;
} cx;

static int col(const cx *c, const char *at) { return (int)(at - c->base) + 1; }

static ml_status fail_at(cx *c, const char *at, ml_status code, const char *fmt, const char *what)
{
    if (c->st != ML_OK)
        return c->st;
    char buf[300];
    snprintf(buf, sizeof buf, fmt, what);
    c->st = ml_err_set(c->e, code, "%s:%d:%d: %s", c->file, c->line, col(c, at), buf);
    return c->st;
}

static void skip_ws(cx *c)
{
    while (*c->p == ' ' || *c->p == '\t')
        c->p++;
}

static int emit(cx *c, int opc, int arg, int dstack)
{
    ueff *u = c->u;
    if (u->ncode >= CODE_MAX) {
        fail_at(c, c->p, ML_EINVAL, "%s", "the file's expressions are too long (4096 operations in all)");
        return -1;
    }
    u->code[u->ncode++] = (instr){opc, arg};
    c->depth += dstack;
    if (c->depth > c->maxdepth)
        c->maxdepth = c->depth;
    if (c->depth > STACK_MAX - 2) {
        fail_at(c, c->p, ML_EINVAL, "%s", "expression nested too deeply");
        return -1;
    }
    return 0;
}

static int is_ident0(int ch) { return isalpha(ch) || ch == '_'; }
static int is_ident(int ch) { return isalnum(ch) || ch == '_'; }

/* Copy an identifier at c->p into buf; 0 if there is none. */
static int ident(cx *c, char *buf, size_t n)
{
    const char *s = c->p;
    if (!is_ident0((unsigned char)*s))
        return 0;
    size_t k = 0;
    while (is_ident((unsigned char)s[k]))
        k++;
    if (k >= n)
        k = n - 1;
    memcpy(buf, s, k);
    buf[k] = 0;
    while (is_ident((unsigned char)*c->p))
        c->p++;
    return 1;
}

/* The env slot of a name, -1 if unknown, -2 for a let not yet defined. */
static int name_slot(const cx *c, const char *n)
{
    const ueff *u = c->u;
    for (int k = 0; k < UEFF_NSIGNALS; k++)
        if (!strcmp(signal_names[k], n))
            return k;
    int pi = params_find(n);
    if (pi >= 0)
        return UEFF_ENV_PARAMS + pi;
    for (int k = 0; k < u->np; k++)
        if (!strcmp(u->p[k].name, n))
            return ueff_param_slot(u, k);
    for (int k = 0; k < u->ns; k++)
        if (!strcmp(u->s[k].name, n))
            return ueff_state_slot(u, k);
    for (int k = 0; k < u->nlet; k++)
        if (!strcmp(u->let[k], n))
            return k < c->let_limit ? let_slot(u, k) : -2;
    return -1;
}

static int expr(cx *c);

static int primary(cx *c)
{
    skip_ws(c);
    const char *at = c->p;
    if (*c->p == '(') {
        c->p++;
        if (expr(c))
            return -1;
        skip_ws(c);
        if (*c->p != ')')
            return fail_at(c, c->p, ML_EPARSE, "expected '%s'", ")"), -1;
        c->p++;
        return 0;
    }
    if (isdigit((unsigned char)*c->p) || *c->p == '.') {
        char *end;
        double v = strtod(c->p, &end);
        if (end == c->p || !isfinite(v))
            return fail_at(c, at, ML_EPARSE, "expected %s", "a finite number"), -1;
        if (is_ident0((unsigned char)*end))
            return fail_at(c, end, ML_EPARSE, "expected %s", "an operator after the number"), -1;
        c->p = end;
        if (c->u->nconst >= CONST_MAX)
            return fail_at(c, at, ML_EINVAL, "%s", "too many numbers in the file (512)"), -1;
        c->u->konst[c->u->nconst] = v;
        return emit(c, OP_CONST, c->u->nconst++, 1);
    }
    char n[UEFF_NAME + 8];
    if (!ident(c, n, sizeof n))
        return fail_at(c, at, ML_EPARSE, "expected %s", "a number, a name or '('"), -1;
    skip_ws(c);
    if (*c->p == '(') { /* a function */
        int f1 = -1, f2 = -1;
        for (int k = 0; k < NF1; k++)
            if (!strcmp(fn1_names[k], n))
                f1 = k;
        for (int k = 0; k < NF2; k++)
            if (!strcmp(fn2_names[k], n))
                f2 = k;
        if (f1 < 0 && f2 < 0)
            return fail_at(c, at, ML_ENOTFOUND,
                           "unknown function '%s' (known: abs sign sqrt exp log sin cos tan tanh atan sinh cosh, "
                           "min max pow atan2)",
                           n),
                   -1;
        c->p++;
        int nargs = 0;
        skip_ws(c);
        if (*c->p != ')')
            for (;;) {
                if (expr(c))
                    return -1;
                nargs++;
                skip_ws(c);
                if (*c->p != ',')
                    break;
                c->p++;
            }
        if (*c->p != ')')
            return fail_at(c, c->p, ML_EPARSE, "expected %s", "',' or ')'"), -1;
        c->p++;
        int want = f1 >= 0 ? 1 : 2;
        if (nargs != want) {
            char msg[80];
            snprintf(msg, sizeof msg, "%s takes %d argument%s, not %d", n, want, want > 1 ? "s" : "", nargs);
            return fail_at(c, at, ML_EPARSE, "%s", msg), -1;
        }
        return f1 >= 0 ? emit(c, OP_F1, f1, 0) : emit(c, OP_F2, f2, -1);
    }
    int slot = name_slot(c, n);
    if (slot == -1 && !strcmp(n, "pi")) {
        if (c->u->nconst >= CONST_MAX)
            return fail_at(c, at, ML_EINVAL, "%s", "too many numbers in the file (512)"), -1;
        c->u->konst[c->u->nconst] = M_PI;
        return emit(c, OP_CONST, c->u->nconst++, 1);
    }
    if (slot == -2)
        return fail_at(c, at, ML_EPARSE, "let '%s' is used before its line (a let reads only the lets above it)",
                       n),
               -1;
    if (slot < 0)
        return fail_at(c, at, ML_ENOTFOUND,
                       "unknown name '%s' (expected a signal x_e v_e x_t v_t x_s v_s q p1 p2 i i_bias t F_T, a "
                       "nominal parameter, or a parameter, state or let of the file)",
                       n),
               -1;
    if (slot == UEFF_F_T && c->pt != UEFF_DERIV && c->pt != UEFF_FORCE && c->pt != UEFF_DISPLACEMENT &&
        c->pt != UEFF_CURRENT)
        return fail_at(c, at, ML_EINVAL,
                       "F_T may be used only in a state's equation or a sensor line, not in a %s term (it is "
                       "the sum the terms make)",
                       point_names[c->pt]),
               -1;
    if (slot < 64)
        c->reads |= 1ull << slot;
    if (slot >= let_slot(c->u, 0)) { /* a let: fold in what it reads */
        int k = slot - let_slot(c->u, 0);
        for (int j = 0; j < c->u->nterm; j++)
            if (c->u->t[j].pt == UEFF_LET && c->u->t[j].target == k)
                c->reads |= c->u->t[j].reads;
    }
    return emit(c, OP_LOAD, slot, 1);
}

static int unary(cx *c);

/* power := primary ('^' unary)?   (right-associative, binds tighter than unary minus on its left) */
static int power(cx *c)
{
    if (primary(c))
        return -1;
    skip_ws(c);
    if (*c->p == '^') {
        c->p++;
        if (unary(c))
            return -1;
        return emit(c, OP_POW, 0, -1);
    }
    return 0;
}

static int unary(cx *c)
{
    skip_ws(c);
    if (*c->p == '-' || *c->p == '+') {
        int neg = *c->p == '-';
        c->p++;
        if (++c->nest > 64)
            return fail_at(c, c->p, ML_EINVAL, "%s", "expression nested too deeply"), -1;
        int rc = unary(c);
        c->nest--;
        if (rc)
            return -1;
        return neg ? emit(c, OP_NEG, 0, 0) : 0;
    }
    return power(c);
}

static int term_(cx *c)
{
    if (unary(c))
        return -1;
    for (;;) {
        skip_ws(c);
        char o = *c->p;
        if (o != '*' && o != '/')
            return 0;
        c->p++;
        if (unary(c) || emit(c, o == '*' ? OP_MUL : OP_DIV, 0, -1))
            return -1;
    }
}

static int expr(cx *c)
{
    if (++c->nest > 64) /* recursion guard on ((((... */
        return fail_at(c, c->p, ML_EINVAL, "%s", "expression nested too deeply"), -1;
    int rc = term_(c);
    c->nest--;
    if (rc)
        return -1;
    for (;;) {
        skip_ws(c);
        char o = *c->p;
        if (o != '+' && o != '-')
            return 0;
        c->p++;
        if (term_(c) || emit(c, o == '+' ? OP_ADD : OP_SUB, 0, -1))
            return -1;
    }
}

/* Compile the expression at c->p to the end of the line as a term. */
static int compile_term(cx *c, ueff_point pt, int target)
{
    ueff *u = c->u;
    if (u->nterm >= (int)(sizeof u->t / sizeof u->t[0]))
        return fail_at(c, c->p, ML_EINVAL, "%s", "too many lines of terms (16 terms, 16 lets)"), -1;
    c->pt = pt;
    c->depth = c->maxdepth = c->nest = 0;
    c->reads = 0;
    c->let_limit = pt == UEFF_LET ? target : u->nlet;
    int off = u->ncode;
    skip_ws(c);
    if (!*c->p)
        return fail_at(c, c->p, ML_EPARSE, "expected %s", "an expression"), -1;
    if (expr(c))
        return -1;
    skip_ws(c);
    if (*c->p)
        return fail_at(c, c->p, ML_EPARSE, "expected %s", "an operator or the end of the line"), -1;
    term *tm = &u->t[u->nterm++];
    *tm = (term){pt, target, c->line, off, u->ncode - off, c->reads};
    u->points |= 1u << pt;
    return 0;
}

/* ---- lines ----------------------------------------------------------------- */

/* Next whitespace-separated word of the line into w; its start in *at. */
static int word(cx *c, char *w, size_t n, const char **at)
{
    skip_ws(c);
    *at = c->p;
    size_t k = 0;
    while (*c->p && *c->p != ' ' && *c->p != '\t') {
        if (k + 1 < n)
            w[k++] = *c->p;
        c->p++;
    }
    w[k] = 0;
    return k > 0;
}

static int valid_name(const char *n)
{
    if (!is_ident0((unsigned char)n[0]) || strlen(n) >= UEFF_NAME)
        return 0;
    for (const char *s = n; *s; s++)
        if (!is_ident((unsigned char)*s))
            return 0;
    return 1;
}

static int number_word(cx *c, double *v, const char *what)
{
    char w[64];
    const char *at;
    if (!word(c, w, sizeof w, &at))
        return fail_at(c, at, ML_EPARSE, "expected %s", what), -1;
    if (params_parse_double(w, v) != 0)
        return fail_at(c, at, ML_EPARSE, "expected %s", what), -1;
    return 0;
}

static int keyword(cx *c, const char *kw)
{
    char w[64];
    const char *at;
    if (!word(c, w, sizeof w, &at) || strcmp(w, kw) != 0) {
        char msg[80];
        snprintf(msg, sizeof msg, "'%s'", kw);
        return fail_at(c, at, ML_EPARSE, "expected %s", msg), -1;
    }
    return 0;
}

/* A name not yet taken by a signal, a nominal parameter or the file. */
static int new_name(cx *c, char *out, const char *what)
{
    char w[UEFF_NAME + 8];
    skip_ws(c);
    const char *at = c->p;
    int got = ident(c, w, sizeof w);
    if (got && *c->p && *c->p != ' ' && *c->p != '\t' && *c->p != '=')
        got = 0;
    if (!got || !valid_name(w)) {
        char msg[96];
        snprintf(msg, sizeof msg, "a %s name (a letter or '_', then letters, digits, '_'; at most %d)", what,
                 UEFF_NAME - 1);
        return fail_at(c, at, ML_EPARSE, "expected %s", msg), -1;
    }
    int saved = c->let_limit;
    c->let_limit = MAX_LETS;
    int taken = name_slot(c, w) != -1 || !strcmp(w, c->u->name);
    c->let_limit = saved;
    for (int k = 0; k < NF1; k++)
        taken |= !strcmp(fn1_names[k], w);
    for (int k = 0; k < NF2; k++)
        taken |= !strcmp(fn2_names[k], w);
    if (taken)
        return fail_at(c, at, ML_EINVAL,
                       "'%s' is already a signal, a nominal parameter, a function or a name of "
                       "the file",
                       w),
               -1;
    strcpy(out, w);
    return 0;
}

static int end_of_line(cx *c)
{
    skip_ws(c);
    if (*c->p)
        return fail_at(c, c->p, ML_EPARSE, "expected %s", "the end of the line"), -1;
    return 0;
}

static int decl_param(cx *c)
{
    ueff *u = c->u;
    const char *at = c->p;
    if (u->np >= UEFF_MAX_PARAMS)
        return fail_at(c, at, ML_EINVAL, "%s", "too many parameters (at most 4)"), -1;
    ueff_param *p = &u->p[u->np];
    const char *uat;
    if (new_name(c, p->name, "parameter"))
        return -1;
    if (!word(c, p->unit, sizeof p->unit, &uat) || !strcmp(p->unit, "range"))
        return fail_at(c, uat, ML_EPARSE, "expected %s", "the parameter's unit (1 if none)"), -1;
    if (keyword(c, "range") || number_word(c, &p->lo, "the range's low end (a number)") ||
        number_word(c, &p->hi, "the range's high end (a number)"))
        return -1;
    const char *sat = c->p;
    if (keyword(c, "start") || number_word(c, &p->start, "the starting value (a number)"))
        return -1;
    skip_ws(c);
    if (!strncmp(c->p, "log", 3)) {
        c->p += 3;
        p->log_scale = 1;
    }
    if (end_of_line(c))
        return -1;
    char msg[200];
    if (!(p->lo < p->hi)) {
        snprintf(msg, sizeof msg, "parameter %s: the range [%g, %g] is empty", p->name, p->lo, p->hi);
        return fail_at(c, at, ML_ERANGE, "%s", msg), -1;
    }
    if (p->start < p->lo || p->start > p->hi) {
        snprintf(msg, sizeof msg, "parameter %s: the start %g is outside its range [%g, %g]", p->name, p->start,
                 p->lo, p->hi);
        return fail_at(c, sat, ML_ERANGE, "%s", msg), -1;
    }
    if (p->log_scale && !(p->lo > 0)) {
        snprintf(msg, sizeof msg, "parameter %s: 'log' needs a range above zero, not [%g, %g]", p->name, p->lo,
                 p->hi);
        return fail_at(c, at, ML_ERANGE, "%s", msg), -1;
    }
    u->np++;
    return 0;
}

static int decl_state(cx *c)
{
    ueff *u = c->u;
    const char *at = c->p, *uat;
    if (u->ns >= UEFF_MAX_STATES)
        return fail_at(c, at, ML_EINVAL, "%s", "too many states (at most 4)"), -1;
    ueff_state *s = &u->s[u->ns];
    if (new_name(c, s->name, "state"))
        return -1;
    if (!word(c, s->unit, sizeof s->unit, &uat) || !strcmp(s->unit, "start"))
        return fail_at(c, uat, ML_EPARSE, "expected %s", "the state's unit (1 if none)"), -1;
    if (keyword(c, "start") || number_word(c, &s->start, "the state's value at rest (a number)") || end_of_line(c))
        return -1;
    u->state_line[u->ns++] = c->line;
    return 0;
}

/* Pass 1: declarations.  Pass 2: expressions.  Returns 0 or -1. */
static int one_line(cx *c, int pass, int *seen_effect, int *ncoupling, unsigned *derived, int *nlet2)
{
    ueff *u = c->u;
    char w[UEFF_NAME + 16];
    const char *at;
    skip_ws(c);
    if (!*c->p || *c->p == '#')
        return 0;
    if (!word(c, w, sizeof w, &at))
        return 0;
    if (!*seen_effect && strcmp(w, "effect") != 0)
        return fail_at(c, at, ML_EPARSE, "expected %s", "'effect NAME' as the first declaration"), -1;
    if (!strcmp(w, "effect")) {
        if (pass == 2) {
            *seen_effect = 1;
            return 0;
        }
        if (*seen_effect)
            return fail_at(c, at, ML_EPARSE, "%s", "a second 'effect' line (one effect a file)"), -1;
        *seen_effect = 1;
        const char *nat;
        if (!word(c, u->name, sizeof u->name, &nat) || !valid_name(u->name))
            return fail_at(c, nat, ML_EPARSE, "expected %s", "the effect's name (letters, digits, '_')"), -1;
        if (effects_find(u->name) >= 0)
            return fail_at(c, nat, ML_EINVAL,
                           "'%s' is an effect of the catalogue: a written effect needs a name of its own",
                           u->name),
                   -1;
        return end_of_line(c);
    }
    if (!strcmp(w, "param"))
        return pass == 1 ? decl_param(c) : 0;
    if (!strcmp(w, "state"))
        return pass == 1 ? decl_state(c) : 0;
    if (!strcmp(w, "let")) {
        char n[UEFF_NAME];
        if (pass == 1) {
            if (u->nlet >= MAX_LETS)
                return fail_at(c, at, ML_EINVAL, "%s", "too many lets (at most 16)"), -1;
            if (new_name(c, n, "let"))
                return -1;
            strcpy(u->let[u->nlet++], n);
            return 0;
        }
        skip_ws(c);
        ident(c, n, sizeof n);
        skip_ws(c);
        if (*c->p != '=')
            return fail_at(c, c->p, ML_EPARSE, "expected %s", "'='"), -1;
        c->p++;
        return compile_term(c, UEFF_LET, (*nlet2)++);
    }
    if (!strcmp(w, "d")) { /* d NAME/dt = EXPR */
        if (pass == 1)
            return 0;
        skip_ws(c);
        const char *sat = c->p;
        char n[UEFF_NAME + 8];
        if (!ident(c, n, sizeof n) || strncmp(c->p, "/dt", 3) != 0)
            return fail_at(c, sat, ML_EPARSE, "expected %s", "'d STATE/dt = EXPRESSION'"), -1;
        c->p += 3;
        int k = -1;
        for (int j = 0; j < u->ns; j++)
            if (!strcmp(u->s[j].name, n))
                k = j;
        if (k < 0)
            return fail_at(c, sat, ML_ENOTFOUND,
                           "'%s' is not a state of the file (declare it: state NAME UNIT start V)", n),
                   -1;
        if (*derived >> k & 1u)
            return fail_at(c, sat, ML_EINVAL, "a second equation for state '%s'", n), -1;
        *derived |= 1u << k;
        skip_ws(c);
        if (*c->p != '=')
            return fail_at(c, c->p, ML_EPARSE, "expected %s", "'='"), -1;
        c->p++;
        return compile_term(c, UEFF_DERIV, k);
    }
    int pt = ueff_point_find(w);
    if (pt < 0)
        return fail_at(
                   c, at, ML_EPARSE, "expected %s",
                   "a declaration (effect, param, state, let, d STATE/dt) or a point (rubber, coupling, plunger, "
                   "track, chamber, force, displacement, current)"),
               -1;
    if (pass == 1)
        return 0;
    skip_ws(c);
    const char *op = pt == UEFF_COUPLING ? "=" : "+=";
    if (strncmp(c->p, op, strlen(op)) != 0 || (pt == UEFF_COUPLING && c->p[1] == '=')) {
        char msg[40];
        snprintf(msg, sizeof msg, "'%s'", op);
        return fail_at(c, c->p, ML_EPARSE, "expected %s", msg), -1;
    }
    if (pt == UEFF_COUPLING && ++*ncoupling > 1)
        return fail_at(c, at, ML_EINVAL, "%s", "a second coupling line (the top has one link)"), -1;
    c->p += strlen(op);
    return compile_term(c, (ueff_point)pt, 0);
}

static ml_status run_pass(cx *c, ueff *u, int pass, const char *text, size_t len)
{
    int seen_effect = 0, ncoupling = 0, nlet2 = 0;
    unsigned derived = 0;
    char buf[MAX_LINE + 2];
    size_t pos = 0;
    c->line = 0;
    while (pos < len) {
        size_t end = pos;
        while (end < len && text[end] != '\n')
            end++;
        c->line++;
        size_t n = end - pos;
        if (n > 0 && text[pos + n - 1] == '\r')
            n--;
        if (n > MAX_LINE)
            return ml_err_set(c->e, ML_EPARSE, "%s:%d:1: the line is longer than %d characters", c->file, c->line,
                              MAX_LINE);
        memcpy(buf, text + pos, n);
        buf[n] = 0;
        for (size_t k = 0; k < n; k++)
            if ((unsigned char)buf[k] < 0x20 && buf[k] != '\t')
                return ml_err_set(c->e, ML_EPARSE, "%s:%d:%zu: expected text (a control character 0x%02x)",
                                  c->file, c->line, k + 1, (unsigned char)buf[k]);
        char *hash = strchr(buf, '#');
        if (hash)
            *hash = 0;
        c->base = c->p = buf;
        if (one_line(c, pass, &seen_effect, &ncoupling, &derived, &nlet2) != 0)
            return c->st != ML_OK ? c->st : ML_EPARSE;
        pos = end + 1;
    }
    if (pass == 1 && !seen_effect)
        return ml_err_set(c->e, ML_EPARSE, "%s:%d:1: expected 'effect NAME' (the file declares nothing)", c->file,
                          c->line ? c->line : 1);
    if (pass == 2) {
        for (int k = 0; k < u->ns; k++)
            if (!(derived >> k & 1u))
                return ml_err_set(c->e, ML_EPARSE,
                                  "%s:%d:1: state '%s' has no equation (expected 'd %s/dt = ...')", c->file,
                                  u->state_line[k], u->s[k].name, u->s[k].name);
        int nterms = 0;
        for (int j = 0; j < u->nterm; j++)
            nterms += u->t[j].pt != UEFF_LET && u->t[j].pt != UEFF_DERIV;
        if (nterms == 0)
            return ml_err_set(
                c->e, ML_EPARSE,
                "%s:%d:1: expected at least one term at a point (rubber, coupling, plunger, track, chamber, "
                "force, displacement, current): the effect changes nothing",
                c->file, c->line ? c->line : 1);
    }
    return ML_OK;
}

ml_status ueff_compile(ueff **out, const char *file, const char *text, size_t len, ml_err *e)
{
    *out = NULL;
    if (!file)
        file = "(effect)";
    if (len > UEFF_TEXT_MAX)
        return ml_err_set(e, ML_EINVAL, "%s:1:1: %zu bytes is too long for an effect file (at most %d)", file, len,
                          UEFF_TEXT_MAX);
    const char *nul = memchr(text, 0, len);
    if (nul) {
        int line = 1, col = 1;
        for (const char *q = text; q < nul; q++, col++)
            if (*q == '\n')
                line++, col = 0;
        return ml_err_set(e, ML_EPARSE, "%s:%d:%d: expected text (a NUL byte)", file, line, col);
    }
    ueff *u = calloc(1, sizeof *u);
    if (!u || !(u->file = strdup(file)) || !(u->text = malloc(len + 1))) {
        ueff_free(u);
        return ml_err_set(e, ML_ENOMEM, "%s: out of memory", file);
    }
    memcpy(u->text, text, len);
    u->text[len] = 0;
    cx c = {0};
    c.u = u;
    c.e = e;
    c.file = file;
    ml_status st = run_pass(&c, u, 1, text, len);
    if (st == ML_OK)
        st = run_pass(&c, u, 2, text, len);
    if (st != ML_OK) {
        ueff_free(u);
        return st;
    }
    u->env_size = let_slot(u, u->nlet);
    effect_desc *d = &u->desc;
    d->name = u->name;
    d->nparams = u->np;
    for (int k = 0; k < u->np; k++)
        d->p[k] = (effect_param_desc){u->p[k].name, u->p[k].unit, u->p[k].start,
                                      u->p[k].lo,   u->p[k].hi,   u->p[k].log_scale};
    d->closed_form = 0;
    d->amp_dependent = 1;
    d->harmonics = 1;
    d->clocked = 0;
    for (int j = 0; j < u->nterm; j++)
        d->clocked |= (int)(u->t[j].reads >> UEFF_T & 1ull);
    d->shows = EFF_SHOWS_ALL;
    snprintf(u->changes, sizeof u->changes, "written in an effect file (%s)", u->name);
    d->changes = u->changes;
    d->signature = "as its file's terms say";
    *out = u;
    return ML_OK;
}
