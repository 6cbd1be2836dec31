/*
 * Hardware layer for the Arm MPS2 AN386 (Cortex-M4 at 25 MHz), as QEMU's mps2-an386 emulates it:
 * CMSDK APB UART0 (0x40004000) to the companion, UART1 (0x40005000) to the plant, both received
 * by interrupt into ring buffers and sent by polling. The CMSDK TIMER0 (0x40000000), free-running at
 * the CPU clock, is the clock (milliseconds) and the cycle counter (the DWT cycle counter instead when
 * it counts; QEMU 7.2 does not emulate it). The clock is read from the timer rather than counted in
 * SysTick interrupts: an emulator starved by its host loses interrupts, never timer counts, so the
 * 200 ms watchdog stays true to the wall. SysTick only wakes the main loop every millisecond.
 */
#include <stdint.h>

#include "board.h"
#include "hil.h"

#define CPU_HZ 25000000u
#define BAUD 921600u
#define CYCLES_PER_MS (CPU_HZ / 1000u)

typedef struct {
    volatile uint32_t data;
    volatile uint32_t state; /* bit 0 TX full, bit 1 RX full */
    volatile uint32_t ctrl;  /* bit 0 TX enable, bit 1 RX enable, bit 3 RX interrupt enable */
    volatile uint32_t intstatus; /* write 1s: clear */
    volatile uint32_t bauddiv;
} cmsdk_uart_t;

#define UART0 ((cmsdk_uart_t *)0x40004000u)
#define UART1 ((cmsdk_uart_t *)0x40005000u)
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define NVIC_ISER0 (*(volatile uint32_t *)0xE000E100u)
#define TIMER0_CTRL (*(volatile uint32_t *)0x40000000u)
#define TIMER0_VALUE (*(volatile uint32_t *)0x40000004u)
#define TIMER0_RELOAD (*(volatile uint32_t *)0x40000008u)
#define DEMCR (*(volatile uint32_t *)0xE000EDFCu)
#define DWT_CTRL (*(volatile uint32_t *)0xE0001000u)
#define DWT_CYCCNT (*(volatile uint32_t *)0xE0001004u)

#define RING 2048u /* power of two */

typedef struct {
    volatile uint8_t buf[RING];
    volatile uint32_t head; /* written by the interrupt */
    volatile uint32_t tail; /* written by the main loop */
    volatile uint32_t overruns;
} ring_t;

static ring_t rx0, rx1;
static uint32_t clock_last_raw; /* the main loop's clock state (hal_millis is not reentrant) */
static uint32_t clock_rem_counts;
static uint32_t clock_ms;
static int use_dwt;
static board_t board;
static hil_rx_t plant_rx;

static void ring_isr(cmsdk_uart_t *u, ring_t *r)
{
    /* Clear first, then drain: a byte that lands after the last read raises the interrupt again.
       (Cleared last, its interrupt would be lost, and the UART, holding it, would take no more.) */
    u->intstatus = 2u;
    while (u->state & 2u) {
        const uint8_t c = (uint8_t)u->data;
        if (r->head - r->tail < RING) {
            r->buf[r->head % RING] = c;
            r->head++;
        } else {
            r->overruns++;
        }
    }
}

void Uart0Rx_Handler(void)
{
    ring_isr(UART0, &rx0);
}

void Uart1Rx_Handler(void)
{
    ring_isr(UART1, &rx1);
}

void SysTick_Handler(void)
{
    /* Nothing to do: the interrupt ends the main loop's WFI once a millisecond. */
}

static uint32_t timer_counts(void)
{
    return 0xFFFFFFFFu - TIMER0_VALUE; /* a free-running down counter at the CPU clock */
}

/* Call at least once per 171 s (the timer's wrap); the main loop calls it every millisecond. */
uint32_t hal_millis(void)
{
    const uint32_t raw = timer_counts();
    clock_rem_counts += raw - clock_last_raw;
    clock_last_raw = raw;
    clock_ms += clock_rem_counts / CYCLES_PER_MS;
    clock_rem_counts %= CYCLES_PER_MS;
    return clock_ms;
}

uint32_t hal_cycles(void)
{
    if (use_dwt) {
        return DWT_CYCCNT;
    }
    return timer_counts();
}

uint32_t hal_cycles_hz(void)
{
    return CPU_HZ;
}

uint32_t hal_cycles_kind(void)
{
    return use_dwt ? HAL_CYCLES_DWT : HAL_CYCLES_TIMER;
}

void hal_uart_write(unsigned port, const uint8_t *data, size_t n)
{
    cmsdk_uart_t *u = port == HAL_UART_COMPANION ? UART0 : UART1;
    for (size_t i = 0; i < n; i++) {
        while (u->state & 1u) {
        }
        u->data = data[i];
    }
}

static uint32_t ring_take(ring_t *r, uint8_t *out, uint32_t max)
{
    uint32_t n = 0;
    while (r->tail != r->head && n < max) {
        out[n++] = r->buf[r->tail % RING];
        r->tail++;
    }
    return n;
}

static void uart_init(cmsdk_uart_t *u)
{
    u->bauddiv = CPU_HZ / BAUD;
    u->ctrl = 1u | 2u | 8u;
}

int main(void)
{
    const board_config_t defaults = {false, 4u, 1000.0f};
    board_init(&board, &defaults);
    uart_init(UART0);
    uart_init(UART1);
    SYST_RVR = CYCLES_PER_MS - 1u;
    SYST_CVR = 0;
    SYST_CSR = 7u; /* enable, interrupt, CPU clock */
    TIMER0_RELOAD = 0xFFFFFFFFu;
    TIMER0_VALUE = 0xFFFFFFFFu;
    TIMER0_CTRL = 1u; /* enabled, no interrupt */
    clock_last_raw = timer_counts();
    DEMCR |= 1u << 24;
    DWT_CTRL |= 1u;
    const uint32_t c0 = DWT_CYCCNT;
    for (volatile int i = 0; i < 100; i++) {
    }
    use_dwt = DWT_CYCCNT != c0;
    NVIC_ISER0 = (1u << 0) | (1u << 2);
    uint32_t polled = 0xFFFFFFFFu;
    for (;;) {
        uint8_t buf[64];
        uint32_t n;
        while ((n = ring_take(&rx0, buf, sizeof buf)) > 0) {
            board_companion_bytes(&board, buf, n, hal_millis());
        }
        while ((n = ring_take(&rx1, buf, sizeof buf)) > 0) {
            hil_plant_bytes(&plant_rx, &board, buf, n, hal_millis());
        }
        const uint32_t now = hal_millis();
        if (now != polled && hil_configured()) {
            board_poll(&board, now);
            polled = now;
        }
        /* Sleep until the next interrupt. With interrupts masked around the check, a pending one
           should still end the WFI, but QEMU's M-profile model only wakes for an interrupt that could
           be taken, so the check runs unmasked: an interrupt between the check and the WFI costs at
           most one SysTick period (1 ms). */
        if (rx0.tail == rx0.head && rx1.tail == rx1.head && (hal_millis() == polled || !hil_configured())) {
            __asm volatile("wfi" ::: "memory");
        }
    }
}
