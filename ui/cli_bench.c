/*
 * cli_bench.c - `mountlab bench [--json] [--quick] [--no-peer] [--only KEY]`.
 *
 * The benchmarks are their own program (bench/, built as mountlab-bench), so
 * the library ships no benchmark code.  This command finds that program and
 * runs it in this process's place with the same arguments, telling it where
 * mountlab is (MOUNTLAB_BIN, for the console figures).  The program is, in
 * order:
 *   1. $MOUNTLAB_BENCH, if set;
 *   2. mountlab-bench beside this binary (build/mountlab beside
 *      build/mountlab-bench);
 *   3. build/mountlab-bench below this binary's folder (./mountlab at the
 *      top of the source tree);
 *   4. ../libexec/mountlab/mountlab-bench (an install:
 *      PREFIX/bin/mountlab and PREFIX/libexec/mountlab/mountlab-bench).
 * If none is there: exit 1 with a message naming where it looked.
 */
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "ui/cli.h"

static const char *const bench_places[] = {
    "mountlab-bench",
    "build/mountlab-bench",
    "../libexec/mountlab/mountlab-bench",
};
#define NPLACES (sizeof bench_places / sizeof bench_places[0])

int cli_bench(cli_ctx *cc, int argc, char **argv)
{
    (void)cc;
    char exe[PATH_MAX], dir[PATH_MAX], prog[PATH_MAX + 64];
    ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (n <= 0) {
        fprintf(stderr, "mountlab bench: cannot find this program's path: %s\n", strerror(errno));
        return 1;
    }
    exe[n] = 0;
    snprintf(dir, sizeof dir, "%s", exe);
    char *slash = strrchr(dir, '/');
    if (slash)
        *slash = 0;
    const char *env = getenv("MOUNTLAB_BENCH");
    int found = 0;
    if (env && *env) {
        snprintf(prog, sizeof prog, "%s", env);
        found = access(prog, X_OK) == 0;
    }
    for (size_t k = 0; !found && k < NPLACES; k++) {
        snprintf(prog, sizeof prog, "%s/%s", dir, bench_places[k]);
        found = access(prog, X_OK) == 0;
    }
    if (!found) {
        fprintf(stderr,
                "mountlab bench: the benchmark program is not built or installed (looked for %s%s%s/{%s,%s,%s}; "
                "`make` builds build/mountlab-bench)\n",
                env && *env ? env : "", env && *env ? " and " : "", dir, bench_places[0], bench_places[1],
                bench_places[2]);
        return 1;
    }
    if (setenv("MOUNTLAB_BIN", exe, 1) != 0) {
        fprintf(stderr, "mountlab bench: setenv: %s\n", strerror(errno));
        return 1;
    }
    char **args = calloc((size_t)argc + 1, sizeof *args);
    if (!args) {
        fprintf(stderr, "mountlab bench: out of memory\n");
        return 1;
    }
    args[0] = prog;
    for (int i = 1; i < argc; i++)
        args[i] = argv[i];
    fflush(stdout);
    execv(prog, args);
    fprintf(stderr, "mountlab bench: cannot run %s: %s\n", prog, strerror(errno));
    free(args);
    return 1;
}
