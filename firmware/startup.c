/*
 * startup.c - the STM32F405's vector table and reset handler: copy .data,
 * clear .bss, then main().  Unused interrupts land in a handler that stops
 * (the independent watchdog then resets the chip).
 */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);

void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
void TIM2_IRQHandler(void);
void USART2_IRQHandler(void);

void Default_Handler(void)
{
    for (;;)
        ;
}

void Reset_Handler(void)
{
    uint32_t *s = &_sidata, *d = &_sdata;
    while (d < &_edata)
        *d++ = *s++;
    for (d = &_sbss; d < &_ebss;)
        *d++ = 0;
    main();
    for (;;)
        ;
}

#define IRQS 82
typedef void (*handler)(void);

__attribute__((section(".isr_vector"), used)) static const handler vectors[16 + IRQS] = {
    [0] = (handler)&_estack, [1] = Reset_Handler,         [2] = Default_Handler, /* NMI */
    [3] = Default_Handler,                                                       /* HardFault */
    [4] = Default_Handler,                                                       /* MemManage */
    [5] = Default_Handler,                                                       /* BusFault */
    [6] = Default_Handler,                                                       /* UsageFault */
    [11] = Default_Handler,                                                      /* SVC */
    [14] = Default_Handler,                                                      /* PendSV */
    [15] = SysTick_Handler,  [16 + 28] = TIM2_IRQHandler, [16 + 38] = USART2_IRQHandler,
};
