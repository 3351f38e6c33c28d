#!/bin/sh
# e2e_bench.sh - a smoke run of `mountlab bench --quick`, so the benchmarks
# keep working.  It checks that every figure the contract names (issue 9) is
# reported as a number; it asserts nothing about speed (the machine is
# shared and noisy: speed is read from `make bench`, never tested).
bin=${MOUNTLAB_BIN:-./mountlab}
n=0; bad=0
t() { n=$((n + 1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; bad=1; fi; }
out=$("$bin" bench --quick --no-peer --json 2>/dev/null); rc=$?
t $rc "bench --quick --json exits 0"
for key in frf_ns_per_point sim_nonlinear_rtf sim_linear_rtf sine_fit_us identify_ms decoder_mb_s link_samples_per_s store_samples_per_s console_cpu_pct console_latency_ms diagnose_s; do
    echo "$out" | grep -Eq "\"$key\": [0-9.eE+-]+" ; t $? "figure $key is a number"
done
"$bin" bench --bogus >/dev/null 2>&1; [ $? -eq 2 ]; t $? "an unknown option is refused with exit 2"
exit $bad
