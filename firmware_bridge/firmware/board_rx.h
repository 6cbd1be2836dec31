/*
 * Board receive path of the fcstack wire contract (PROTOCOL.md): MAVLink 2 bytes in, motor
 * speeds, arm state and a command watchdog out. Fixed-size state, no allocation, no I/O, float
 * arithmetic only, so that it builds for a Cortex-M4 as it does on the host.
 */
#ifndef BOARD_RX_H
#define BOARD_RX_H

#include <stdbool.h>
#include <stdint.h>

#include "mavlink_port.h"

#ifndef BOARD_RX_COMMAND_WATCHDOG_MS
#define BOARD_RX_COMMAND_WATCHDOG_MS 200u
#endif
#ifndef BOARD_RX_DEFAULT_OMEGA_MAX_RAD_S
#define BOARD_RX_DEFAULT_OMEGA_MAX_RAD_S 1000.0f
#endif
#define BOARD_RX_MOTORS 4u
#define BOARD_RX_ACTIVE_MASK 0x0Fu

typedef enum {
    BOARD_RX_NONE = 0,        /* nothing happened (mid-frame, or a frame that needs no action) */
    BOARD_RX_CMD,             /* motor command accepted: motor_rad_s holds it */
    BOARD_RX_ARM,
    BOARD_RX_DISARM,
    BOARD_RX_WATCHDOG,        /* no valid command in time while armed: motors 0, disarmed */
    BOARD_RX_REJECT_MASK,     /* active != 0b1111 */
    BOARD_RX_REJECT_NONFINITE,
    BOARD_RX_REJECT_NEGATIVE,
    BOARD_RX_REJECT_ABOVE_MAX,
    BOARD_RX_REJECT_DISARMED, /* a valid command while disarmed */
    BOARD_RX_REJECT_ARM_PARAM /* ARM_DISARM with param1 neither 1 nor 0 */
} board_rx_event_t;

typedef struct {
    uint32_t frames;          /* frames that passed the CRC */
    uint32_t parse_errors;    /* frames lost to CRC, unknown id or bad flags */
    uint32_t commands;        /* motor commands accepted */
    uint32_t reject_mask;
    uint32_t reject_nonfinite;
    uint32_t reject_negative;
    uint32_t reject_above_max;
    uint32_t reject_disarmed;
    uint32_t reject_arm_param;
    uint32_t arms;
    uint32_t disarms;
    uint32_t watchdogs;
    uint32_t ignored;         /* good frames that are not for this board or need no action */
} board_rx_counters_t;

typedef struct {
    uint8_t chan;             /* MAVLink channel whose parser buffers this link uses */
    uint8_t sysid;
    uint8_t compid;
    bool armed;
    float omega_max_rad_s;
    uint32_t watchdog_ms;
    uint32_t last_valid_ms;   /* time of the last accepted command, or of the arm */
    uint64_t last_time_usec;  /* time_usec of the last accepted command */
    float motor_rad_s[BOARD_RX_MOTORS];
    board_rx_counters_t counters;
    /* Bytes since the start byte of the frame being parsed. When that frame fails its CRC, the bytes
       after its start byte are parsed again: a corrupted length can swallow an intact frame, and a
       start byte found inside a payload can chain such false starts, which the plain parser never
       undoes. At most one frame long, so fixed-size. */
    uint8_t replay[MAVLINK_MAX_PACKET_LEN + 1];
    uint16_t replay_n;
    uint16_t replay_pos;
    int16_t frame_start;      /* 0 while a frame (starting at replay[0]) is being parsed, -1 between frames */
    /* Optional: called for every event as it happens (one pushed byte can complete several frames
       when a failed frame is parsed again). */
    void (*sink)(board_rx_event_t ev, uint32_t now_ms, void *ctx);
    void *sink_ctx;
    /* Optional: when set, every frame that passes its CRC goes here instead of board_rx_handle (the
       firmware's board handles frames itself and uses only the parser and the checks below). */
    void (*on_frame)(const mavlink_message_t *msg, uint32_t now_ms, void *ctx);
    void *frame_ctx;
} board_rx_t;

void board_rx_init(board_rx_t *rx, uint8_t chan, float omega_max_rad_s, uint32_t watchdog_ms);

/* One received byte at now_ms; returns the last thing it completed (every one goes to the sink). */
board_rx_event_t board_rx_push(board_rx_t *rx, uint8_t byte, uint32_t now_ms);

/* One decoded frame at now_ms (what board_rx_push does once a frame is complete). */
board_rx_event_t board_rx_handle(board_rx_t *rx, const mavlink_message_t *msg, uint32_t now_ms);

/* The clock: call at least once per millisecond; returns BOARD_RX_WATCHDOG when it fires. */
board_rx_event_t board_rx_tick(board_rx_t *rx, uint32_t now_ms);

const char *board_rx_event_name(board_rx_event_t ev);

/* The contract's value rules for the four speeds: finite, not negative, at most omega_max. Returns
   BOARD_RX_NONE when they hold, else the first rule broken (motors in order). */
board_rx_event_t board_rx_check_speeds(const float omega_rad_s[BOARD_RX_MOTORS], float omega_max_rad_s);

#endif /* BOARD_RX_H */
