#!/bin/sh
# e2e_bench.sh - a smoke run of `mountlab bench --quick`, so the benchmarks
# keep working.  It checks that every figure the contract names (issue 9) is
# reported as a number; it asserts nothing about speed (the machine is
# shared and noisy: speed is read from `make bench`, never tested).  And the
# benchmarks stay out of the product (issue 13): libmountlab.a defines no
# benchmark symbol, no library source includes the benchmarks' internal
# headers, and a row measured alone (--only) gives its figure without the
# rows before it.
bin=${MOUNTLAB_BIN:-./mountlab}
src=$(cd "$(dirname "$0")/.." && pwd)
n=0; bad=0
t() { n=$((n + 1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; bad=1; fi; }
errs=$(mktemp); trap 'rm -f "$errs"' EXIT
out=$("$bin" bench --quick --no-peer --json 2>"$errs"); rc=$?
t $rc "bench --quick --json exits 0"
for key in frf_ns_per_point sim_nonlinear_rtf sim_linear_rtf sine_fit_us identify_ms decoder_mb_s link_samples_per_s rig_headroom_rtf anc_converge_s store_samples_per_s store_latency_ms console_cpu_pct console_latency_ms diagnose_s diagnose_file_s diagnose_file_1t_s design_s steady_step_ms ueff_eval_ns loop_max_ms report_ms fw_cycles_per_sample_est fw_flash_kib fw_ram_kib; do
    if echo "$out" | grep -Eq "\"$key\": [0-9.eE+-]+"; then t 0 "figure $key is a number"; else
        t 1 "figure $key is a number"
        grep "^bench: $key " "$errs" | sed 's/^/# /'   # why the benchmark gave none
    fi
done
"$bin" bench --bogus >/dev/null 2>&1; [ $? -eq 2 ]; t $? "an unknown option is refused with exit 2"
"$bin" bench --only no_such_figure >/dev/null 2>&1; [ $? -eq 2 ]; t $? "--only with an unknown figure is refused with exit 2"

# rows are independent: the second figure of a measurement, alone
one=$("$bin" bench --quick --no-peer --json --only store_latency_ms 2>/dev/null)
echo "$one" | grep -Eq '"store_latency_ms": [0-9.eE+-]+' && echo "$one" | grep -q '"sine_fit_us": null'
t $? "--only store_latency_ms measures it alone (and nothing else)"

# the library holds no benchmark code; the bench program does
dir=$(dirname "$bin")
lib=$dir/libmountlab.a; [ -f "$lib" ] || lib=$dir/build/libmountlab.a
prog=$dir/mountlab-bench; [ -x "$prog" ] || prog=$dir/build/mountlab-bench
syms=$(nm -g --defined-only "$lib" 2>/dev/null | awk 'NF == 3 { print $3 }')
[ -n "$syms" ] && ! echo "$syms" | grep -i bench | grep -vx cli_bench
t $? "nm $lib: no benchmark symbol (only cli_bench, the command that runs the program)"
nm -g --defined-only "$prog" 2>/dev/null | grep -q ' bench_table$'
t $? "the benchmarks are in $prog"
hits=$(cd "$src" && grep -lE '#include *"(bench/|drivers/rig_internal\.h)' core/*.[ch] drivers/*.[ch] db/*.[ch] ui/*.[ch] app/*.[ch] main.c 2>/dev/null | grep -vx drivers/rig.c)
[ -z "$hits" ]; t $? "no library source includes bench/ or drivers/rig_internal.h ($hits)"
exit $bad
