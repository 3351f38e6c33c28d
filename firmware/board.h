/*
 * board.h - the board layer: everything the firmware needs from the chip
 * and the wiring, behind one interface.
 *
 * One header, implemented in two halves:
 *   - board_f405.c: the STM32F405's digital side, register-level, the same
 *     code on the real board and under qemu-system-arm (netduinoplus2):
 *     clocks, the sampling timer TIM2, the SysTick millisecond clock,
 *     USART2 with interrupt-driven RX and TX rings, the status LED, the
 *     cycle counter and the independent watchdog;
 *   - the analog front end, chosen at build time:
 *       analog_adc.c    the real board: ADC1/2/3 sampled on TIM2's trigger,
 *                       DAC1/DAC2 for the coil amplifier and the shaker;
 *       analog_plant.c  the emulated board: firmware/plant.c (the mount
 *                       model) run in the sampling interrupt, with the
 *                       virtual rig's sensor noise and optional effects.
 *
 * Usage (firmware/main.c):
 *     board_init(&cfg);                 // clocks, pins, UART, analog front end
 *     board_sampling_start(rate_hz);    // board_on_sample() from now on
 *     for (;;) { ... board_uart_getc() ... board_idle(); }
 *
 * Units: Hz, A, mm, N, m/s^2; samples are int16 counts whose scale the
 * front end states (board_scale()).
 */
#ifndef ML_BOARD_H
#define ML_BOARD_H

#include <stdint.h>

#include "firmware/fw.h"

#define BOARD_UART_BAUD 921600u

/* --- digital side (board_f405.c) ------------------------------------------ */

/* Clocks (168 MHz from an 8 MHz crystal on the real board), pins, the LED,
 * USART2 at BOARD_UART_BAUD 8N1, SysTick at 1 kHz, the independent watchdog
 * (about 0.5 s), then the analog front end (board_analog_init).  Returns 0,
 * or -1 when the crystal or the PLL did not start (the firmware then runs
 * on the 16 MHz internal oscillator and blinks the fault pattern). */
int board_init(void);

/* Start the sampling timer at rate_hz: from now on board_on_sample() is
 * called from its interrupt, once per period. */
void board_sampling_start(uint32_t rate_hz);

/* Called by the board in the sampling interrupt (defined by main.c): one
 * sample.  Returns the samples still due by the real-time clock after this
 * one (0 when on time); a board whose tick can be late (the emulated one,
 * whose host may deschedule QEMU) calls it again, a bounded number of times,
 * until none is due. */
uint32_t board_on_sample(void);

/* Called by a board that serves the link from its sampling tick (the
 * emulated one, whose main loop a late host can starve) before the samples
 * of each tick; defined by main.c.  The real board serves it from the main
 * loop instead. */
void board_on_tick(void);

/* Milliseconds since board_init (SysTick). */
uint32_t board_millis(void);

/* Next received byte, or -1 when none is waiting (RX ring, filled by the
 * USART interrupt; overflowing bytes are counted and dropped). */
int board_uart_getc(void);
/* Bytes lost to a full RX ring or a hardware overrun since power-on. */
uint32_t board_uart_rx_lost(void);
/* Start (or keep) the transmitter draining fw's TX ring. */
void board_uart_kick(fw *f);

/* Status LED on (1) or off (0). */
void board_led(int on);

/* Core cycle counter: DWT->CYCCNT on the real board; under QEMU (no DWT)
 * virtual nanoseconds, one per instruction with -icount shift=0. */
uint32_t board_cycles(void);
/* The real core cycle counter (DWT->CYCCNT, enabled by board_init through
 * CoreDebug DEMCR.TRCENA and DWT_CTRL.CYCCNTENA): 1 and *cycles when the
 * board has one that counts, 0 when not (QEMU: no DWT; a core whose counter
 * reads 0 or stands still).  board_init found out which. */
int board_dwt_cycles(uint32_t *cycles);

/* Refresh the independent watchdog (main loop). */
void board_kick_watchdog(void);

/* Wait for an interrupt. */
void board_idle(void);

/* --- analog front end (analog_adc.c or analog_plant.c) -------------------- */

/* Configure the converters; rate_hz is the sample rate to come.  The
 * emulated board reads its options (seed, hidden effects) here. */
void board_analog_init(uint32_t rate_hz);

/* Firmware id for the descriptor ("mountlab-f405 1" / "mountlab-qemu 1"). */
const char *board_name(void);

/* 1 when the board has the engine mass's exciter and its force sensor F_e
 * (channel 4 on the force scale; the transmissibility test, issue 24): the
 * emulated board does, the real board's front end not yet (0). */
int board_engine_force(void);

/* Units per count of each channel (the descriptor's scales). */
void board_scale(double scale[PROTO_CHANNELS]);

/* The sample rate this front end runs at, Hz. */
uint32_t board_rate_hz(void);

/* In the sampling interrupt: this period's inputs. */
void board_analog_read(fw_in *in);

/* In the sampling interrupt: hold this drive until the next sample.  The
 * coil command goes to the servo amplifier as a current demand, the shaker
 * command to its amplifier as a displacement demand. */
void board_analog_write(const fw_out *out);

#endif
