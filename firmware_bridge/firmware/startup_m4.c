/*
 * Cortex-M4 start-up: the vector table, the reset handler (copy .data, zero .bss, turn the FPU on)
 * and default handlers. The interrupt numbers are the MPS2 AN386's (hal_mps2.c).
 */
#include <stddef.h>
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);

void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
void Uart0Rx_Handler(void);
void Uart1Rx_Handler(void);

void Default_Handler(void)
{
    for (;;) {
    }
}

void NMI_Handler(void) __attribute__((weak, alias("Default_Handler")));
void HardFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void MemManage_Handler(void) __attribute__((weak, alias("Default_Handler")));
void BusFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void UsageFault_Handler(void) __attribute__((weak, alias("Default_Handler")));

#define IRQS 32
#define D4 {Default_Handler}, {Default_Handler}, {Default_Handler}, {Default_Handler}

/* The first word is the initial stack pointer, the rest are handlers. */
typedef union {
    void (*handler)(void);
    void *stack_top;
} vector_t;

__attribute__((section(".isr_vector"), used)) static const vector_t vectors[16 + IRQS] = {
    {.stack_top = &_estack},
    {Reset_Handler},
    {NMI_Handler},
    {HardFault_Handler},
    {MemManage_Handler},
    {BusFault_Handler},
    {UsageFault_Handler},
    {NULL}, {NULL}, {NULL}, {NULL},
    {Default_Handler}, /* SVCall */
    {Default_Handler}, /* DebugMonitor */
    {NULL},
    {Default_Handler}, /* PendSV */
    {SysTick_Handler},
    {Uart0Rx_Handler}, /* IRQ 0: UART0 RX */
    {Default_Handler},
    {Uart1Rx_Handler}, /* IRQ 2: UART1 RX */
    D4, D4, D4, D4, D4, D4, D4, {Default_Handler}, /* IRQs 3..31 */
};

void Reset_Handler(void)
{
    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0;
    }
    /* CP10 and CP11 full access: the FPU, which -mfloat-abi=hard code uses from the first call. */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm volatile("dsb\n isb" ::: "memory");
    (void)main();
    for (;;) {
    }
}
