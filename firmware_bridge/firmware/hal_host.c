/*
 * Host build of the board firmware, for tests: the same board core behind a hardware layer of stdin
 * and stdout, on a clock the input sets. Input lines:
 *   T            the clock moves to T ms (the board's poll runs)
 *   T C HEX      ... then these bytes arrive on the companion UART
 *   T P HEX      ... then these bytes arrive on the plant UART
 * After each line it prints what the board wrote, one line per UART write burst:
 *   C HEX        bytes to the companion
 *   P HEX        bytes to the plant
 * and a line "." (so a driver can go step by step).
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "board.h"
#include "hil.h"

static uint32_t now_ms;
static board_t board;
static hil_rx_t plant_rx;

static uint8_t out_buf[2][65536];
static size_t out_n[2];

uint32_t hal_millis(void)
{
    return now_ms;
}

uint32_t hal_cycles(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint32_t)((uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec);
}

uint32_t hal_cycles_hz(void)
{
    return 1000000000u;
}

uint32_t hal_cycles_kind(void)
{
    return HAL_CYCLES_CLOCK;
}

static void flush_port(unsigned port)
{
    static const char tag[2] = {'C', 'P'};
    if (out_n[port] == 0) {
        return;
    }
    putchar(tag[port]);
    putchar(' ');
    for (size_t i = 0; i < out_n[port]; i++) {
        printf("%02x", out_buf[port][i]);
    }
    putchar('\n');
    out_n[port] = 0;
}

void hal_uart_write(unsigned port, const uint8_t *data, size_t n)
{
    /* One output line per run of writes to the same UART, in the order they happened. */
    flush_port(port ^ 1u);
    if (out_n[port] + n > sizeof out_buf[port]) {
        flush_port(port);
    }
    memcpy(out_buf[port] + out_n[port], data, n);
    out_n[port] += n;
}

static int hex_value(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

int main(void)
{
    static char line[1 << 17];
    static uint8_t bytes[1 << 16];
    const board_config_t defaults = {false, 4u, 1000.0f};
    board_init(&board, &defaults);
    unsigned long lineno = 0;
    while (fgets(line, sizeof line, stdin)) {
        lineno++;
        char *p = line;
        char *end = NULL;
        const unsigned long t = strtoul(p, &end, 10);
        if (end == p) {
            fprintf(stderr, "fw_host: input line %lu: expected a time in ms\n", lineno);
            return 2;
        }
        now_ms = (uint32_t)t;
        if (hil_configured()) {
            board_poll(&board, now_ms);
        }
        p = end;
        while (*p == ' ') p++;
        if (*p == 'C' || *p == 'P') {
            const char port = *p++;
            while (*p == ' ') p++;
            size_t n = 0;
            while (hex_value(p[0]) >= 0 && hex_value(p[1]) >= 0 && n < sizeof bytes) {
                bytes[n++] = (uint8_t)(hex_value(p[0]) * 16 + hex_value(p[1]));
                p += 2;
            }
            if (port == 'C') {
                board_companion_bytes(&board, bytes, (uint32_t)n, now_ms);
            } else {
                hil_plant_bytes(&plant_rx, &board, bytes, (uint32_t)n, now_ms);
            }
        }
        flush_port(0);
        flush_port(1);
        puts(".");
        fflush(stdout);
    }
    return 0;
}
