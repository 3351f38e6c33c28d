/*
 * main.c - the firmware: power-on, the sampling interrupt, the main loop.
 *
 * The main loop only moves bytes: received ones into fw's decoder, the TX
 * ring into the UART; it also refreshes the independent watchdog and shows
 * the state on the LED.  Everything that decides runs in fw_sample(), in
 * the sampling interrupt (firmware/fw.h).
 *
 * LED (docs/firmware.md): 1 Hz blink waiting for a console; on with short
 * gaps while a console is connected; fast 5 Hz while streaming; two short
 * flashes a second after the watchdog tripped; 10 Hz flicker when the
 * crystal or the PLL failed at power-on.
 */
#include <math.h>
#include <string.h>

#include "firmware/board.h"
#include "firmware/fw.h"

#ifdef BOARD_EMULATED
#include <stdio.h>

#include "firmware/analog_plant.h"
#endif

static fw the_fw;
static uint32_t millis0;
static int clock_failed;

uint32_t board_on_sample(void)
{
    fw_in in;
    fw_out out;
    board_analog_read(&in);
    uint64_t due = (uint64_t)(board_millis() - millis0) * the_fw.cfg.rate_hz / 1000u;
    uint32_t behind = due > (uint64_t)the_fw.index + 1 ? (uint32_t)(due - the_fw.index - 1) : 0;
    uint32_t c0, c1;
    int dwt = board_dwt_cycles(&c0); /* real cycles where the board counts them */
    fw_sample(&the_fw, &in, &out, behind);
    if (dwt && board_dwt_cycles(&c1))
        fw_note_cycles(&the_fw, c1 - c0);
    board_analog_write(&out);
    return due > the_fw.index ? (uint32_t)(due - the_fw.index) : 0;
}

/* Move the link's bytes: received ones into fw's decoder, the TX ring out. */
static void serve_link(void)
{
    int c;
    while ((c = board_uart_getc()) >= 0)
        fw_rx_byte(&the_fw, (uint8_t)c);
    board_uart_kick(&the_fw);
}

#ifdef BOARD_EMULATED
/* The emulated board serves the link from its sampling tick: a host that
 * descheduled QEMU makes the tick catch up in one long interrupt, which
 * would starve a main loop of the commands that should stop it. */
void board_on_tick(void) { serve_link(); }
#else
void board_on_tick(void) {}
#endif

static void led_update(uint32_t ms)
{
    const fw *f = &the_fw;
    int on;
    if (clock_failed)
        on = (ms / 50) & 1;
    else if (f->tripped)
        on = (ms % 1000) < 80 || ((ms % 1000) >= 200 && (ms % 1000) < 280);
    else if (f->streaming)
        on = (ms / 100) & 1;
    else if (f->hello)
        on = (ms % 1000) < 900;
    else
        on = (ms % 1000) < 500;
    board_led(on);
}

#ifdef BOARD_EMULATED
static void feed(const proto_frame *fr)
{
    uint8_t w[PROTO_MAX_WIRE];
    size_t n;
    if (proto_encode(fr, w, sizeof w, &n) == PROTO_OK)
        for (size_t i = 0; i < n; i++)
            fw_rx_byte(&the_fw, w[i]);
}

/* The sampling work without the plant, with the controllers running (issue
 * 24): the transmissibility test, a three-section current law on the sensed
 * F_e and the adaptive cancellation at 40 Hz at once, streaming five
 * channels (SAMPLES encoded into the TX ring), inputs from a fixed pattern.
 * Counts board_cycles() over n samples: with QEMU's -icount shift=0,
 * instructions (firmware/bench.sh). */
static void bench(unsigned long n)
{
    uint16_t seq = 0;
    proto_frame fr = {.id = PROTO_HELLO, .seq = seq++, .u.hello_version = PROTO_VERSION};
    feed(&fr);
    proto_cmd cmds[7] = {
        {.id = PROTO_SET_TEST, .tag = 1, .u.test = 5},
        {.id = PROTO_SET_SOS, .tag = 2},
        {.id = PROTO_SET_BIAS, .tag = 3, .u.value = 1.0},
        {.id = PROTO_SET_FORCE, .tag = 4, .u.value = 10},
        {.id = PROTO_SET_FREQ, .tag = 5, .u.value = 40},
        {.id = PROTO_STREAM, .tag = 6, .u.on = 1},
        {.id = PROTO_SET_ANC, .tag = 7, .u.anc = {1, 0.2, 14.3, 0.1}},
    };
    proto_sos *q = &cmds[1].u.sos;
    q->nsec = 3;
    q->gain = 1e-6; /* the law's work is the same at any gain; this one leaves the coil unclamped */
    for (int k = 0; k < 3; k++) {
        double b[3] = {0.2, 0.1, -0.05}, a[3] = {1, -1.6, 0.64};
        memcpy(q->b[k], b, sizeof b);
        memcpy(q->a[k], a, sizeof a);
    }
    fw_in in = {{0}, 0};
    fw_out out;
    for (int c = 0; c < 7; c++) {
        fr = (proto_frame){.id = cmds[c].id, .seq = seq++};
        fr.u.cmd = cmds[c];
        feed(&fr);
        fw_sample(&the_fw, &in, &out, 0);
    }
    static float dist[125]; /* 40 Hz at 5 kHz: 125 samples a cycle, made before the clock starts */
    for (int k = 0; k < 125; k++)
        dist[k] = 3.0f * sinf((float)(2.0 * M_PI * 40.0 / (double)the_fw.cfg.rate_hz) * (float)k);
    uint32_t ndrain = 0;
    uint32_t t0 = board_cycles();
    for (unsigned long k = 0; k < n; k++) {
        in.ch[0] = (int16_t)(8192 + (k & 255));
        in.ch[1] = (int16_t)((k * 37) & 4095);
        /* F_T: a 40 Hz disturbance the cancellation works against through a path of
           14.3 N/A (its estimate's), so it adapts, converges and stays on */
        float ft = dist[k % 125] + 14.3f * out.ctrl_a;
        in.ch[2] = (int16_t)(ft / (float)the_fw.cfg.scale[2]);
        in.ch[3] = (int16_t)(k & 511);
        in.ch[4] = (int16_t)((k * 13) & 2047);
        the_fw.last_heard = the_fw.index; /* a console is there: the watchdog keeps the drive on */
        fw_sample(&the_fw, &in, &out, 0);
        uint32_t m;
        fw_tx_peek(&the_fw, &m);
        fw_tx_take(&the_fw, m); /* no UART: the bytes are made, then discarded */
        ndrain += m;
    }
    uint32_t t1 = board_cycles();
    char line[160];
    snprintf(line, sizeof line, "fw_bench samples %lu counts %lu bytes %lu frames %lu anc %s\n", n,
             (unsigned long)(uint32_t)(t1 - t0), (unsigned long)ndrain, (unsigned long)the_fw.st.frames_tx,
             anc_state_name(the_fw.anc.state));
    analog_plant_say(line);
    analog_plant_exit(0);
}
#endif

int main(void)
{
    clock_failed = board_init() != 0;
    fw_config cfg;
    memset(&cfg, 0, sizeof cfg);
    cfg.rate_hz = board_rate_hz();
    board_scale(cfg.scale);
    cfg.engine_force = board_engine_force();
    strncpy(cfg.fw_name, board_name(), PROTO_FW_LEN - 1);
    fw_init(&the_fw, &cfg);
#ifdef BOARD_EMULATED
    if (analog_plant_bench())
        bench(analog_plant_bench());
#endif
    millis0 = board_millis();
    board_sampling_start(cfg.rate_hz);
    for (;;) {
#ifndef BOARD_EMULATED
        serve_link();
#endif
        board_kick_watchdog();
        led_update(board_millis());
        board_idle();
    }
}
