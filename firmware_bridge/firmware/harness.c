/*
 * Host harness for the board receive path. Reads lines "t_ms [hexbytes]" on stdin: the clock
 * moves to t_ms (the watchdog is checked), then the bytes arrive at t_ms. Prints one line per event:
 *   cmd T TIME_USEC W0 W1 W2 W3     (the accepted speeds, exact, as C99 hex floats)
 *   arm T | disarm T | watchdog T | reject T REASON
 * and at the end of input
 *   counters NAME=VALUE ...
 *   state ARMED W0 W1 W2 W3
 * Usage: board_rx_ref [omega_max_rad_s]
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>

#include "board_rx.h"

static board_rx_t rx;

static void print_event(board_rx_event_t ev, uint32_t t_ms)
{
    switch (ev) {
    case BOARD_RX_NONE:
        return;
    case BOARD_RX_CMD:
        printf("cmd %" PRIu32 " %" PRIu64 " %a %a %a %a\n", t_ms, rx.last_time_usec,
               (double)rx.motor_rad_s[0], (double)rx.motor_rad_s[1], (double)rx.motor_rad_s[2],
               (double)rx.motor_rad_s[3]);
        return;
    case BOARD_RX_ARM:
    case BOARD_RX_DISARM:
    case BOARD_RX_WATCHDOG:
        printf("%s %" PRIu32 "\n", board_rx_event_name(ev), t_ms);
        return;
    default:
        printf("reject %" PRIu32 " %s\n", t_ms, board_rx_event_name(ev));
        return;
    }
}

static int hex_value(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static int fail(unsigned long line, const char *what)
{
    fprintf(stderr, "board_rx_ref: input line %lu: %s\n", line, what);
    return 2;
}

static void sink(board_rx_event_t ev, uint32_t t_ms, void *ctx)
{
    (void)ctx;
    print_event(ev, t_ms);
}

int main(int argc, char **argv)
{
    float omega_max_rad_s = BOARD_RX_DEFAULT_OMEGA_MAX_RAD_S;
    if (argc > 2) {
        fprintf(stderr, "usage: board_rx_ref [omega_max_rad_s] < events\n");
        return 2;
    }
    if (argc == 2) {
        char *end = NULL;
        omega_max_rad_s = strtof(argv[1], &end);
        if (end == argv[1] || *end != '\0') {
            fprintf(stderr, "board_rx_ref: omega_max_rad_s is not a number: %s\n", argv[1]);
            return 2;
        }
    }
    board_rx_init(&rx, MAVLINK_COMM_0, omega_max_rad_s, BOARD_RX_COMMAND_WATCHDOG_MS);
    rx.sink = sink;

    unsigned long line = 0;
    int c = getchar();
    while (c != EOF) {
        line++;
        if (c < '0' || c > '9') return fail(line, "expected a time in ms");
        uint32_t t_ms = 0;
        while (c >= '0' && c <= '9') {
            t_ms = t_ms * 10u + (uint32_t)(c - '0');
            c = getchar();
        }
        print_event(board_rx_tick(&rx, t_ms), t_ms);
        while (c == ' ') c = getchar();
        while (c != '\n' && c != EOF) {
            const int hi = hex_value(c);
            const int lo = hex_value(getchar());
            if (hi < 0 || lo < 0) return fail(line, "expected pairs of hex digits");
            (void)board_rx_push(&rx, (uint8_t)(hi * 16 + lo), t_ms); /* events arrive through sink */
            c = getchar();
        }
        if (c == '\n') c = getchar();
    }

    const board_rx_counters_t *k = &rx.counters;
    printf("counters frames=%" PRIu32 " parse_errors=%" PRIu32 " commands=%" PRIu32
           " reject_mask=%" PRIu32 " reject_nonfinite=%" PRIu32 " reject_negative=%" PRIu32
           " reject_above_max=%" PRIu32 " reject_disarmed=%" PRIu32 " reject_arm_param=%" PRIu32
           " arms=%" PRIu32 " disarms=%" PRIu32 " watchdogs=%" PRIu32 " ignored=%" PRIu32 "\n",
           k->frames, k->parse_errors, k->commands, k->reject_mask, k->reject_nonfinite,
           k->reject_negative, k->reject_above_max, k->reject_disarmed, k->reject_arm_param,
           k->arms, k->disarms, k->watchdogs, k->ignored);
    printf("state %d %a %a %a %a\n", rx.armed ? 1 : 0, (double)rx.motor_rad_s[0],
           (double)rx.motor_rad_s[1], (double)rx.motor_rad_s[2], (double)rx.motor_rad_s[3]);
    return 0;
}
