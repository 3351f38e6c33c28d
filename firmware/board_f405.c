/*
 * board_f405.c - the STM32F405's digital side (board.h), register-level.
 *
 * The same code runs on the real board and under qemu-system-arm's
 * netduinoplus2 machine, whose USART (stm32f2xx_usart) and timers
 * (stm32f2xx_timer, TIM2..TIM5) are emulated register for register.  Two
 * things QEMU does not model are kept apart by BOARD_EMULATED: the RCC
 * (its registers read as zero, so waiting for the PLL would hang: the
 * emulated build skips clock_init) and the timers' input clock, a fixed
 * property of the machine rather than the APB1 clock (BOARD_TIMCLK_HZ).
 *
 * Interrupt priorities: USART2 above TIM2, so a received byte is never
 * lost to a long sample (the RX ring is the only thing the UART interrupt
 * writes); SysTick lowest.
 */
#include "firmware/board.h"

#include "firmware/stm32f4.h"

#ifndef BOARD_TIMCLK_HZ
#define BOARD_TIMCLK_HZ 84000000u /* APB1 42 MHz, timers x2 */
#endif
#define APB1_HZ 42000000u
#define RX_RING 1024u

#ifndef BOARD_EMULATED
static volatile uint32_t millis;
static int dwt_counts; /* board_init saw DWT_CYCCNT move */
#endif
static volatile uint8_t rx_ring[RX_RING];
static volatile uint32_t rx_w, rx_r, rx_lost;
static fw *tx_fw; /* whose TX ring the transmitter drains */

static void clock_start(void);

#ifndef BOARD_EMULATED
/* 8 MHz crystal -> PLL 336 MHz VCO -> 168 MHz core, 42 MHz APB1, 84 MHz APB2.
 * Every wait is bounded: a dead crystal leaves the chip on its 16 MHz HSI. */
static int clock_init(void)
{
    RCC->CR |= 1u << 16; /* HSEON */
    for (uint32_t n = 0; !(RCC->CR & (1u << 17)); n++)
        if (n > 500000u)
            return -1;
    RCC->PLLCFGR = 8u | (336u << 6) | (0u << 16) | (1u << 22) | (7u << 24); /* M=8 N=336 P=2 src=HSE Q=7 */
    RCC->CR |= 1u << 24;                                                    /* PLLON */
    for (uint32_t n = 0; !(RCC->CR & (1u << 25)); n++)
        if (n > 500000u)
            return -1;
    FLASH_ACR = 5u | (1u << 8) | (1u << 9) | (1u << 10); /* 5 wait states, prefetch, I/D cache */
    RCC->CFGR = (5u << 10) | (4u << 13);                 /* APB1 /4, APB2 /2 */
    RCC->CFGR |= 2u;                                     /* SW = PLL */
    for (uint32_t n = 0; ((RCC->CFGR >> 2) & 3u) != 2u; n++)
        if (n > 500000u)
            return -1;
    return 0;
}
#define CORE_HZ 168000000u
#else
static int clock_init(void) { return 0; } /* QEMU: no RCC model; the machine runs at 168 MHz */
#define CORE_HZ 168000000u
#endif

static void pin_af(gpio_regs *g, int pin, int af)
{
    g->MODER = (g->MODER & ~(3u << (2 * pin))) | (2u << (2 * pin));
    g->OSPEEDR |= 3u << (2 * pin);
    g->AFR[pin >> 3] = (g->AFR[pin >> 3] & ~(15u << (4 * (pin & 7)))) | ((uint32_t)af << (4 * (pin & 7)));
}

int board_init(void)
{
    SCB_CPACR |= 0xFu << 20; /* the FPU, before any float */
    int rc = clock_init();
    RCC->AHB1ENR |= 0x7u;                   /* GPIOA, B, C */
    RCC->APB1ENR |= (1u << 0) | (1u << 17); /* TIM2, USART2 */
    /* LED: PC12 (Olimex STM32-H405), push-pull output */
    GPIOC->MODER = (GPIOC->MODER & ~(3u << 24)) | (1u << 24);
    /* USART2: PA2 TX, PA3 RX, AF7 */
    pin_af(GPIOA, 2, 7);
    pin_af(GPIOA, 3, 7);
    uint32_t div = (APB1_HZ + BOARD_UART_BAUD / 2) / BOARD_UART_BAUD; /* oversampling by 16 */
    USART2->BRR = div;
    USART2->CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_IPR8(IRQ_USART2) = 0x40;
    NVIC_IPR8(IRQ_TIM2) = 0x80;
    SHPR3 = (SHPR3 & 0x00FFFFFFu) | (0xC0u << 24); /* SysTick below both */
    NVIC_ISER(IRQ_USART2 / 32) = 1u << (IRQ_USART2 % 32);
    clock_start();
#ifndef BOARD_EMULATED
    /* cycle counter (DWT): TRCENA, then CYCCNTENA; present only if it counts
       (QEMU has none: its registers are unassigned, so never touched there) */
    DEMCR |= 1u << 24;
    DWT_CYCCNT = 0;
    DWT_CTRL |= 1u;
    uint32_t c0 = DWT_CYCCNT;
    for (volatile int k = 0; k < 16; k++)
        ;
    dwt_counts = DWT_CYCCNT != c0;
#endif
    /* independent watchdog: LSI 32 kHz / 32, reload 500 -> about 0.5 s */
    IWDG->KR = 0x5555;
    IWDG->PR = 3;
    IWDG->RLR = 500;
    IWDG->KR = 0xCCCC;
    board_analog_init(board_rate_hz());
    return rc;
}

#ifndef BOARD_EMULATED
void board_sampling_start(uint32_t rate_hz)
{
    TIM2->CR1 = 0;
    TIM2->PSC = 0;
    TIM2->ARR = (BOARD_TIMCLK_HZ + rate_hz / 2) / rate_hz - 1u;
    TIM2->CNT = 0;
    TIM2->CR2 = 2u << 4; /* TRGO on update: the ADCs' injected trigger */
    TIM2->EGR = 1u;
    TIM2->SR = 0;
    TIM2->DIER = 1u; /* UIE */
    NVIC_ISER(IRQ_TIM2 / 32) = 1u << (IRQ_TIM2 % 32);
    TIM2->CR1 = 1u; /* CEN */
}

void TIM2_IRQHandler(void)
{
    TIM2->SR = ~1u;          /* rc_w0: clear UIF only */
    (void)board_on_sample(); /* paced by hardware: one sample per update */
}

void SysTick_Handler(void) { millis++; }

static void clock_start(void)
{
    SYST_RVR = CORE_HZ / 1000u - 1u; /* 1 kHz */
    SYST_CVR = 0;
    SYST_CSR = 7u;
}

uint32_t board_millis(void) { return millis; }
#else
/* QEMU 7.2's stm32f2xx_timer cannot make a periodic update interrupt: its
 * set_alarm adds the current time twice, so each period is ARR plus the time
 * of the last CNT/EGR write (QEMU patches since 2024 fix it).  Its counter
 * read is exact, though: virtual nanoseconds since that write.  So the
 * emulated board samples on the core's SysTick (modelled exactly) and keeps
 * TIM2 free-running as its clock of real time; the real board's TIM2 code
 * above is the one part of the digital side QEMU cannot run. */
static uint64_t ns_total;
static uint32_t ns_last;

static void clock_start(void)
{
    TIM2->CR1 = 0;
    TIM2->PSC = 0;
    TIM2->ARR = 0xFFFFFFFFu;
    TIM2->DIER = 0;
    TIM2->CR1 = 1u;
    ns_last = TIM2->CNT;
}

static void clock_advance(void)
{
    uint32_t c = TIM2->CNT; /* 1 GHz: wraps every 4.3 s, read far more often */
    ns_total += (uint32_t)(c - ns_last);
    ns_last = c;
}

/* One tick a millisecond makes the samples due by then (rate/1000 of
 * them): the same record as one interrupt per sample, at a fifth of the
 * host's timer wake-ups, which is what decides whether a loaded host keeps
 * QEMU in real time. */
void board_sampling_start(uint32_t rate_hz)
{
    (void)rate_hz;
    SHPR3 = (SHPR3 & 0x00FFFFFFu) | (0x80u << 24); /* sampling: TIM2's priority */
    SYST_RVR = CORE_HZ / 1000u - 1u;
    SYST_CVR = 0;
    SYST_CSR = 7u;
}

/* Every sample due is made at once, up to 400 a tick (a tick the host
 * delivered late is made up); beyond that the firmware's OVERRUN rule
 * skips ahead. */
void SysTick_Handler(void)
{
    clock_advance();
    board_on_tick(); /* received bytes first: commands take effect this tick */
    for (int k = 0; k < 400 && board_on_sample() > 0; k++)
        ;
    board_on_tick(); /* and what the samples made goes out */
}

void TIM2_IRQHandler(void) {}

/* As of the last tick: every register access costs the emulator a lock
 * handover, so the clock is read once a tick, not once a sample. */
uint32_t board_millis(void)
{
    __asm__ volatile("cpsid i" ::: "memory");
    uint32_t ms = (uint32_t)(ns_total / 1000000u);
    __asm__ volatile("cpsie i" ::: "memory");
    return ms;
}
#endif

void USART2_IRQHandler(void)
{
    uint32_t sr = USART2->SR;
    if (sr & (USART_SR_RXNE | USART_SR_ORE)) {
        uint8_t b = (uint8_t)USART2->DR; /* reading DR also clears ORE */
        if (sr & USART_SR_ORE)
            rx_lost++;
        if (rx_w - rx_r < RX_RING)
            rx_ring[rx_w++ % RX_RING] = b;
        else
            rx_lost++;
    }
    if ((USART2->CR1 & USART_CR1_TXEIE) && (sr & USART_SR_TXE)) {
        uint32_t n;
        const uint8_t *p = tx_fw ? fw_tx_peek(tx_fw, &n) : 0;
        if (p && n) {
            USART2->DR = *p;
            fw_tx_take(tx_fw, 1);
        } else {
            USART2->CR1 &= ~USART_CR1_TXEIE; /* drained: quiet until the next kick */
        }
    }
}

int board_uart_getc(void)
{
    if (rx_r == rx_w)
        return -1;
    return rx_ring[rx_r++ % RX_RING];
}

uint32_t board_uart_rx_lost(void) { return rx_lost; }

void board_uart_kick(fw *f)
{
    tx_fw = f;
    uint32_t n;
    const uint8_t *p = fw_tx_peek(f, &n);
#ifdef BOARD_EMULATED
    /* QEMU 7.2's stm32f2xx_usart raises no TXE interrupt (only RXNE), but
     * its transmitter is synchronous: DR is free again the moment it is
     * written (TXE always reads 1, so SR is not polled: each register access
     * costs the emulator a lock handover) */
    while (n) {
        USART2->DR = *p;
        fw_tx_take(f, 1);
        p = fw_tx_peek(f, &n);
    }
#else
    (void)p;
    if (n)
        USART2->CR1 |= USART_CR1_TXEIE;
#endif
}

void board_led(int on) { GPIOC->BSRR = on ? 1u << 12 : 1u << (12 + 16); }

uint32_t board_cycles(void)
{
#ifdef BOARD_EMULATED
    /* QEMU has no DWT; TIM2 counts virtual nanoseconds, which under
     * `-icount shift=0` are instructions executed (firmware/bench.sh) */
    return TIM2->CNT;
#else
    return DWT_CYCCNT;
#endif
}

int board_dwt_cycles(uint32_t *cycles)
{
#ifdef BOARD_EMULATED
    (void)cycles;
    return 0;
#else
    if (!dwt_counts)
        return 0;
    *cycles = DWT_CYCCNT;
    return 1;
#endif
}

void board_kick_watchdog(void) { IWDG->KR = 0xAAAA; }

void board_idle(void) { __asm__ volatile("wfi"); }
