/*
 * The hardware layer: the only part of the firmware that differs between boards. Port these to a
 * real board (UART drivers, a millisecond tick, a cycle counter, the ESC output) and the board core
 * (board.c, board_rx.c) builds unchanged.
 */
#ifndef HAL_H
#define HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define HAL_UART_COMPANION 0u /* MAVLink to the companion computer, 921600 8N1 */
#define HAL_UART_PLANT 1u     /* the navigation unit and the motors (emulated: hil.c's framing) */
#define HAL_MOTORS 4u
#define HAL_TICK_NONE 0xFFFFFFFFu

/* What the motors are told: speeds and arm state, and (for a plant in the loop) why and for which
   navigation sample. A real ESC driver uses omega_rad_s and armed only. */
typedef enum {
    HAL_WHY_COMMAND = 0,    /* a motor command from the companion was applied */
    HAL_WHY_ARM = 1,        /* armed, no command yet: hold the rotors' speeds */
    HAL_WHY_DISARM = 2,     /* disarmed by the companion */
    HAL_WHY_WATCHDOG = 3,   /* no valid command for 200 ms */
    HAL_WHY_NO_PROGRESS = 4, /* lockstep: no valid answer for 2 s */
    HAL_WHY_END = 5         /* the plant ended the run */
} hal_why_t;

typedef struct {
    float omega_rad_s[HAL_MOTORS];
    uint32_t answers_tick; /* the navigation sample (index since the arm) the command answers, or HAL_TICK_NONE */
    bool armed;
    uint8_t why;           /* hal_why_t */
} hal_motor_cmd_t;

/* Queue bytes on a UART; may block until there is room (never drops). */
void hal_uart_write(unsigned port, const uint8_t *data, size_t n);

/* Milliseconds since boot (wraps after 49 days; every user takes unsigned differences). */
uint32_t hal_millis(void);

/* A free-running counter for timing the board's own work, and its rate in Hz. */
uint32_t hal_cycles(void);
uint32_t hal_cycles_hz(void);
/* What hal_cycles counts: HAL_CYCLES_CLOCK (a clock, not the CPU), HAL_CYCLES_TIMER (a timer at
   the CPU clock), HAL_CYCLES_DWT (the CPU's cycle counter). */
#define HAL_CYCLES_CLOCK 0u
#define HAL_CYCLES_TIMER 1u
#define HAL_CYCLES_DWT 2u
uint32_t hal_cycles_kind(void);

/* Drive the motors. */
void hal_motor_output(const hal_motor_cmd_t *cmd);

struct board;
/* Once a second and at every disarm: the board's counters, for whoever watches the hardware. */
void hal_report(const struct board *b);

#endif /* HAL_H */
