/*
 * fw_figures.h - the firmware's figures of issue 18 in `mountlab bench`:
 * fw_cycles_per_sample and fw_samples_per_s, fw_flash_kib and fw_ram_kib.
 *
 * They come from firmware/bench.sh --json (QEMU's instruction count of the
 * sampling interrupt's work, arm-none-eabi-size of the real board's image,
 * and `mountlab probe` on the emulated board over its pty), found in the
 * source tree beside the mountlab program (c->mountlab's folder, or its
 * parent).  The script takes about 15 s, so it runs once per bench run and
 * every repetition reports that one measurement.  It uses the images of the
 * mountlab program's own build folder when they are there (build-asan/), else
 * the script's default (build/).  Needs `make firmware`;
 * without the tree or the images the figures are reported as not run.
 */
#ifndef ML_BENCH_FW_FIGURES_H
#define ML_BENCH_FW_FIGURES_H

#include "bench/bench.h"

/* out[0] cycles per sample (instructions x the assumed CPI), out[1]
 * samples per second delivered with zero loss. */
ml_status bench_fw_speed(bench_ctx *c, double *out, ml_err *e);
/* out[0] flash KiB, out[1] static RAM KiB of the real board's image. */
ml_status bench_fw_size(bench_ctx *c, double *out, ml_err *e);

#endif
