/*
 * analog_adc.c - the real board's analog front end (board.h).
 *
 * ADC1's injected group converts the four streamed channels and ADC2's the
 * plunger position, both started by TIM2's TRGO at every sampling tick, so
 * the sampling instant is set by hardware, not by interrupt latency.  The
 * interrupt reads the results of the previous tick (one sample of latency,
 * the same for every channel, so no phase between channels).  Each channel's
 * zero is subtracted by the ADC itself (JOFRx) and the result is left
 * aligned and sign-extended: a signed count of 8 per 12-bit LSB, which is
 * what the descriptor's scale multiplies.
 *
 * DAC1 (PA4) gives the coil servo amplifier its current demand, DAC2 (PA5)
 * the shaker amplifier its displacement demand.  docs/firmware.md has the
 * wiring table and the calibration procedure; the numbers are in chan[].
 */
#include "firmware/board.h"

#include "firmware/stm32f4.h"

#define VREF 3.3
#define LSB_V (VREF / 4096.0)
/* A signed injected result counts 8 per LSB (left aligned, sign in bit 15). */
#define COUNT_V (LSB_V / 8.0)

/* One analog input: its pin (ADC123_INx), its zero in raw 12-bit LSB (the
 * conditioner's output at zero, from calibration) and its sensitivity in
 * physical units per volt at the pin. */
typedef struct chan {
    uint8_t adc_in;
    uint16_t zero_lsb;
    double units_per_v;
} chan;

static const chan chans[5] = {
    {0, 0, 1.0},      /* PA0  coil current sense: amplifier monitor 1 V/A, 0 V at 0 A */
    {1, 2048, 2.0},   /* PA1  LVDT conditioner: +-1.65 V over +-3.3 mm, 2 mm/V */
    {6, 2048, 250.0}, /* PA6  load cell amplifier: +-1.65 V over +-412 N, 250 N/V */
    {7, 2048, 250.0}, /* PA7  plunger accelerometer: 4 mV/(m/s^2), 250 m/s^2 per V */
    {8, 2048, 2.0},   /* PB0  plunger position (TRAVEL interlock only): 2 mm/V */
};

#define COIL_A_PER_V 1.0    /* servo amplifier transconductance, A/V (DAC1) */
#define SHAKER_MM_PER_V 1.5 /* shaker displacement demand, mm/V about mid-scale (DAC2) */

const char *board_name(void) { return "mountlab-f405 1"; }

uint32_t board_rate_hz(void) { return 5000; /* 8 bytes a sample fit 921600 baud at 47% */ }

void board_scale(double scale[PROTO_CHANNELS])
{
    for (int c = 0; c < PROTO_CHANNELS; c++)
        scale[c] = chans[c].units_per_v * COUNT_V;
}

static void analog_pin(gpio_regs *g, int pin) { g->MODER |= 3u << (2 * pin); }

void board_analog_init(uint32_t rate_hz)
{
    (void)rate_hz;                         /* the converters follow TIM2's trigger, whatever its rate */
    RCC->APB2ENR |= (1u << 8) | (1u << 9); /* ADC1, ADC2 */
    RCC->APB1ENR |= 1u << 29;              /* DAC */
    analog_pin(GPIOA, 0);
    analog_pin(GPIOA, 1);
    analog_pin(GPIOA, 4);
    analog_pin(GPIOA, 5);
    analog_pin(GPIOA, 6);
    analog_pin(GPIOA, 7);
    analog_pin(GPIOB, 0);
    ADC_CCR = 1u << 16; /* ADCCLK = APB2 / 4 = 21 MHz */
    /* ADC1: scan, left aligned, injected JL=3 (4 conversions) on TIM2_TRGO */
    ADC1->CR1 = 1u << 8;
    ADC1->CR2 = (1u << 11) | (1u << 20) | (3u << 16); /* ALIGN, JEXTEN rising, JEXTSEL=3 (TIM2_TRGO) */
    ADC1->SMPR2 = 0x09249249u;                        /* 15 cycles on channels 0..9 */
    ADC1->JSQR = (3u << 20) | ((uint32_t)chans[0].adc_in << 0) | ((uint32_t)chans[1].adc_in << 5) |
                 ((uint32_t)chans[2].adc_in << 10) | ((uint32_t)chans[3].adc_in << 15);
    for (int k = 0; k < 4; k++)
        ADC1->JOFR[k] = chans[k].zero_lsb;
    ADC1->CR2 |= 1u; /* ADON */
    /* ADC2: the plunger position alone, same trigger */
    ADC2->CR1 = 0;
    ADC2->CR2 = (1u << 11) | (1u << 20) | (3u << 16);
    ADC2->SMPR2 = 0x09249249u;
    ADC2->JSQR = (uint32_t)chans[4].adc_in << 15; /* JL=0: one conversion, in JSQ4 */
    ADC2->JOFR[0] = chans[4].zero_lsb;
    ADC2->CR2 |= 1u;
    /* DACs: both channels enabled, buffered, software update */
    DAC->CR = (1u << 0) | (1u << 16);
    DAC->DHR12R1 = 0;
    DAC->DHR12R2 = 2048;
}

int board_engine_force(void) { return 0; }

void board_analog_read(fw_in *in)
{
    for (int c = 0; c < PROTO_CHANNELS; c++)
        in->ch[c] = (int16_t)ADC1->JDR[c];
    in->plunger_mm = (float)((int16_t)ADC2->JDR[0] * COUNT_V * chans[4].units_per_v);
    ADC1->SR = 0;
    ADC2->SR = 0;
}

static uint32_t dac12(float v)
{
    float c = v / (float)LSB_V;
    return c < 0 ? 0u : c > 4095.0f ? 4095u : (uint32_t)(c + 0.5f);
}

void board_analog_write(const fw_out *out)
{
    DAC->DHR12R1 = dac12(out->coil_a / (float)COIL_A_PER_V);
    DAC->DHR12R2 = dac12((float)(VREF / 2) + out->shaker_mm / (float)SHAKER_MM_PER_V);
}
