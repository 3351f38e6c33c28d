/*
 * analog_plant.c - the emulated board's analog front end (board.h): the
 * mount itself, firmware/plant.c, run in the sampling interrupt.
 *
 * Each sample, board_analog_read() integrates the plant over the period
 * that just ended under the drive the firmware held (board_analog_write),
 * on the session clock the link stamps: the reading is sample index i
 * (fw_out.next_index; 0 for the first after power-on) at i/rate, as
 * drivers/rig.c gives core/sim.c's clock0_s (stiffness_drift, interference;
 * after an OVERRUN skip the one reading made then is stamped later than the
 * plant thought, and the next is on the clock again),
 * adds the virtual rig's sensor noise (drivers/rig.c: Gaussian, 1e-3 A,
 * 2e-4 mm, 0.05 N, 0.05 m/s^2; xoshiro256** from core/rng.c and the
 * Marsaglia polar method, here in single precision) and quantises to the
 * virtual rig's 16-bit ranges (+-4 A, +-2.5 mm, +-500 N, +-500 m/s^2).
 *
 * Options come from the semihosting command line (firmware/qemu.sh passes
 * them): --seed N, --effect NAME[:P=V,...] (repeatable, core/effects.c
 * parses them), --no-noise, --bench N (time N firmware samples without
 * the plant and exit; firmware/bench.sh).  A bad option is reported on the
 * semihosting console and QEMU exits with status 1.
 */
#include "firmware/analog_plant.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/effects.h"
#include "core/mount.h"
#include "core/params.h"
#include "core/rng.h"
#include "core/sweep.h"
#include "firmware/board.h"
#include "firmware/plant.h"

#define RATE_HZ 5000u /* what QEMU sustains on a shared host, UART byte by byte */
#define RANGE_A 4.0
#define RANGE_MM 2.5
#define RANGE_N 500.0
#define RANGE_MS2 500.0

static plant pl;
static rng noise;
static int noise_on = 1;
static plant_drive held;
static unsigned long bench_n;

/* --- semihosting (QEMU -semihosting-config) ------------------------------- */

static int semihost(int op, void *arg)
{
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void analog_plant_say(const char *s) { semihost(0x04, (void *)s); /* SYS_WRITE0 */ }

void analog_plant_exit(int failed)
{
    /* SYS_EXIT: ADP_Stopped_ApplicationExit (0x20026) is a clean exit, anything else exit 1 */
    semihost(0x18, (void *)(failed ? 0x20024 : 0x20026));
    for (;;)
        ;
}

static void fail(const char *what, const char *msg)
{
    analog_plant_say("mountlab-qemu: ");
    analog_plant_say(what);
    analog_plant_say(msg);
    analog_plant_say("\n");
    analog_plant_exit(1);
}

static void parse_options(effect_set *eff)
{
    static char line[512];
    struct {
        char *buf;
        int len;
    } cmd = {line, (int)sizeof line - 1};
    if (semihost(0x15, &cmd) != 0) /* SYS_GET_CMDLINE */
        return;
    line[sizeof line - 1] = 0;
    char *save = NULL;
    strtok_r(line, " ", &save); /* argv[0]: the image */
    for (char *a = strtok_r(NULL, " ", &save); a; a = strtok_r(NULL, " ", &save)) {
        ml_err e = {0};
        if (strcmp(a, "--no-noise") == 0) {
            noise_on = 0;
            continue;
        }
        char *v = strtok_r(NULL, " ", &save);
        if (!v)
            fail(a, ": needs a value");
        char *end;
        if (strcmp(a, "--effect") == 0) {
            if (effects_parse(eff, v, &e) != ML_OK)
                fail("--effect: ", e.msg);
        } else if (strcmp(a, "--seed") == 0) {
            unsigned long long s = strtoull(v, &end, 10);
            if (*end || end == v)
                fail("--seed: ", "not a non-negative integer");
            rng_seed(&noise, s);
        } else if (strcmp(a, "--bench") == 0) {
            bench_n = strtoul(v, &end, 10);
            if (*end || bench_n == 0)
                fail("--bench: ", "not a positive count");
        } else {
            fail(a, ": unknown option (--seed N, --effect NAME:P=V, --no-noise, --bench N)");
        }
    }
}

/* --- board.h ------------------------------------------------------------------- */

const char *board_name(void) { return "mountlab-qemu 1"; }

uint32_t board_rate_hz(void) { return RATE_HZ; }

int board_engine_force(void) { return 1; }

void board_scale(double scale[PROTO_CHANNELS])
{
    scale[0] = RANGE_A / 32767.0;
    scale[1] = RANGE_MM / 32767.0;
    scale[2] = RANGE_N / 32767.0;
    scale[3] = RANGE_MS2 / 32767.0;
}

unsigned long analog_plant_bench(void) { return bench_n; }

void board_analog_init(uint32_t rate_hz)
{
    effect_set eff = effects_none();
    mount_params p = params_nominal();
    rng_seed(&noise, 1); /* the virtual rig's default seed */
    parse_options(&eff);
    plant_init(&pl, &p, &eff, 1.0 / rate_hz, (float)MOUNT_COIL_RATING_A);
    analog_plant_say("mountlab-qemu: options accepted\n"); /* qemu.sh waits for this line */
    memset(&held, 0, sizeof held);
}

/* Standard normal deviate: core/rng.c's polar method, in float. */
static float normal(void)
{
    static float spare;
    static int has_spare;
    if (has_spare) {
        has_spare = 0;
        return spare;
    }
    float u, v, q;
    do {
        u = (float)(rng_u64(&noise) >> 40) * 0x1.0p-23f - 1.0f;
        v = (float)(rng_u64(&noise) >> 40) * 0x1.0p-23f - 1.0f;
        q = u * u + v * v;
    } while (q >= 1.0f || q == 0.0f);
    float f = sqrtf(-2.0f * logf(q) / q);
    spare = v * f;
    has_spare = 1;
    return u * f;
}

static int16_t adc(float v, float counts_per_unit)
{
    float c = rintf(v * counts_per_unit);
    if (c > 32767.0f)
        c = 32767.0f;
    if (c < -32767.0f)
        c = -32767.0f;
    return (int16_t)c;
}

void board_analog_read(fw_in *in)
{
    plant_sample o;
    plant_step(&pl, &held, &o);
    float nz = noise_on ? 1.0f : 0.0f;
    in->ch[0] = adc(o.current_a + nz * 1e-3f * normal(), (float)(32767.0 / RANGE_A));
    in->ch[1] = adc(o.disp_mm + nz * 2e-4f * normal(), (float)(32767.0 / RANGE_MM));
    in->ch[2] = adc(o.force_n + nz * 0.05f * normal(), (float)(32767.0 / RANGE_N));
    in->ch[3] = adc(o.accel_ms2 + nz * 0.05f * normal(), (float)(32767.0 / RANGE_MS2));
    /* F_e, on the force scale; its noise drawn only in its test, so the other
       tests' noise is as it always was */
    in->ch[4] =
        held.test == TEST_TRANSMISSIBILITY ? adc(o.fe_n + nz * 0.05f * normal(), (float)(32767.0 / RANGE_N)) : 0;
    in->plunger_mm = o.x_s;
}

void board_analog_write(const fw_out *out)
{
    held.test = out->test;
    held.bias_a = out->bias_a;
    held.ctrl_a = out->ctrl_a;
    held.osc_a = out->osc_a;
    held.amp_mm = out->amp_mm;
    held.force_n = out->force_n;
    held.phase = (float)out->phase * (float)(2.0 * M_PI / 4294967296.0);
    held.dphase = (float)out->dphase * (float)(2.0 * M_PI / 4294967296.0);
    held.index = out->next_index;
}
