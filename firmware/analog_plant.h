/*
 * analog_plant.h - what the emulated board adds to board.h: its console on
 * QEMU's semihosting (messages, exit) and the benchmark request.
 */
#ifndef ML_ANALOG_PLANT_H
#define ML_ANALOG_PLANT_H

/* Write a NUL-terminated message to QEMU's semihosting console. */
void analog_plant_say(const char *s);

/* End the emulation: exit status 0 (failed == 0) or 1. */
void analog_plant_exit(int failed) __attribute__((noreturn));

/* Samples firmware/bench.sh asked to time (--bench N), 0 for a normal boot. */
unsigned long analog_plant_bench(void);

#endif
