/*
 * stm32f4.h - the few STM32F405 registers the firmware touches (RM0090),
 * as plain volatile structs.  Only what firmware/board_f405.c and
 * firmware/analog_adc.c use; names follow the reference manual.
 */
#ifndef ML_STM32F4_H
#define ML_STM32F4_H

#include <stdint.h>

#define REG(addr) (*(volatile uint32_t *)(addr))

typedef struct {
    volatile uint32_t CR, PLLCFGR, CFGR, CIR, AHB1RSTR, AHB2RSTR, AHB3RSTR, r0, APB1RSTR, APB2RSTR, r1[2], AHB1ENR,
        AHB2ENR, AHB3ENR, r2, APB1ENR, APB2ENR;
} rcc_regs;
#define RCC ((rcc_regs *)0x40023800u)
#define FLASH_ACR REG(0x40023C00u)

typedef struct {
    volatile uint32_t MODER, OTYPER, OSPEEDR, PUPDR, IDR, ODR, BSRR, LCKR, AFR[2];
} gpio_regs;
#define GPIOA ((gpio_regs *)0x40020000u)
#define GPIOB ((gpio_regs *)0x40020400u)
#define GPIOC ((gpio_regs *)0x40020800u)

typedef struct {
    volatile uint32_t SR, DR, BRR, CR1, CR2, CR3, GTPR;
} usart_regs;
#define USART2 ((usart_regs *)0x40004400u)
#define USART_SR_ORE (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE (1u << 7)
#define USART_CR1_UE (1u << 13)

typedef struct {
    volatile uint32_t CR1, CR2, SMCR, DIER, SR, EGR, CCMR1, CCMR2, CCER, CNT, PSC, ARR, RCR, CCR1, CCR2, CCR3,
        CCR4, BDTR, DCR, DMAR, OR;
} tim_regs;
#define TIM2 ((tim_regs *)0x40000000u)

typedef struct {
    volatile uint32_t SR, CR1, CR2, SMPR1, SMPR2, JOFR[4], HTR, LTR, SQR1, SQR2, SQR3, JSQR, JDR[4], DR;
} adc_regs;
#define ADC1 ((adc_regs *)0x40012000u)
#define ADC2 ((adc_regs *)0x40012100u)
#define ADC3 ((adc_regs *)0x40012200u)
#define ADC_CCR REG(0x40012304u)

typedef struct {
    volatile uint32_t CR, SWTRIGR, DHR12R1, DHR12L1, DHR8R1, DHR12R2, DHR12L2, DHR8R2, DHR12RD, DHR12LD, DHR8RD,
        DOR1, DOR2, SR;
} dac_regs;
#define DAC ((dac_regs *)0x40007400u)

typedef struct {
    volatile uint32_t KR, PR, RLR, SR;
} iwdg_regs;
#define IWDG ((iwdg_regs *)0x40003000u)

/* Cortex-M4 core */
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define NVIC_ISER(n) REG(0xE000E100u + 4u * (n))
#define NVIC_IPR8(n) (*(volatile uint8_t *)(0xE000E400u + (n)))
#define SCB_CPACR REG(0xE000ED88u)
#define SHPR3 REG(0xE000ED20u)
#define DEMCR REG(0xE000EDFCu)
#define DWT_CTRL REG(0xE0001000u)
#define DWT_CYCCNT REG(0xE0001004u)

#define IRQ_TIM2 28
#define IRQ_USART2 38

#endif
