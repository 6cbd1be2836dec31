/*
 * Board receive path: see board_rx.h and PROTOCOL.md ("Companion -> board", "Safety").
 */
#include "board_rx.h"

#include <math.h>
#include <string.h>

mavlink_status_t m_mavlink_status[MAVLINK_COMM_NUM_BUFFERS];
mavlink_message_t m_mavlink_buffer[MAVLINK_COMM_NUM_BUFFERS];

#ifndef BOARD_RX_SYSID
#define BOARD_RX_SYSID 1u
#endif
#ifndef BOARD_RX_COMPID
#define BOARD_RX_COMPID 1u /* MAV_COMP_ID_AUTOPILOT1 */
#endif

void board_rx_init(board_rx_t *rx, uint8_t chan, float omega_max_rad_s, uint32_t watchdog_ms)
{
    memset(rx, 0, sizeof(*rx));
    rx->chan = chan;
    rx->sysid = (uint8_t)BOARD_RX_SYSID;
    rx->compid = (uint8_t)BOARD_RX_COMPID;
    rx->omega_max_rad_s = omega_max_rad_s;
    rx->watchdog_ms = watchdog_ms;
    rx->frame_start = -1;
    mavlink_reset_channel_status(chan);
}

static void motors_off(board_rx_t *rx)
{
    for (unsigned i = 0; i < BOARD_RX_MOTORS; i++) {
        rx->motor_rad_s[i] = 0.0f;
    }
}

board_rx_event_t board_rx_check_speeds(const float omega_rad_s[BOARD_RX_MOTORS], float omega_max_rad_s)
{
    for (unsigned i = 0; i < BOARD_RX_MOTORS; i++) {
        const float omega = omega_rad_s[i];
        if (!isfinite(omega)) {
            return BOARD_RX_REJECT_NONFINITE;
        }
        if (omega < 0.0f) {
            return BOARD_RX_REJECT_NEGATIVE;
        }
        if (omega > omega_max_rad_s) {
            return BOARD_RX_REJECT_ABOVE_MAX;
        }
    }
    return BOARD_RX_NONE;
}

/* The whole command is judged before any of it is applied: a bad value is never clamped. */
static board_rx_event_t check_command(const board_rx_t *rx, const mavlink_actuator_output_status_t *cmd)
{
    if (cmd->active != BOARD_RX_ACTIVE_MASK) {
        return BOARD_RX_REJECT_MASK;
    }
    return board_rx_check_speeds(cmd->actuator, rx->omega_max_rad_s);
}

static board_rx_event_t on_motor_command(board_rx_t *rx, const mavlink_message_t *msg, uint32_t now_ms)
{
    mavlink_actuator_output_status_t cmd;
    mavlink_msg_actuator_output_status_decode(msg, &cmd);
    board_rx_event_t ev = check_command(rx, &cmd);
    if (ev == BOARD_RX_NONE && !rx->armed) {
        ev = BOARD_RX_REJECT_DISARMED;
    }
    switch (ev) {
    case BOARD_RX_NONE:
        for (unsigned i = 0; i < BOARD_RX_MOTORS; i++) {
            rx->motor_rad_s[i] = cmd.actuator[i];
        }
        rx->last_time_usec = cmd.time_usec;
        rx->last_valid_ms = now_ms;
        rx->counters.commands++;
        return BOARD_RX_CMD;
    case BOARD_RX_REJECT_MASK: rx->counters.reject_mask++; break;
    case BOARD_RX_REJECT_NONFINITE: rx->counters.reject_nonfinite++; break;
    case BOARD_RX_REJECT_NEGATIVE: rx->counters.reject_negative++; break;
    case BOARD_RX_REJECT_ABOVE_MAX: rx->counters.reject_above_max++; break;
    default: rx->counters.reject_disarmed++; break;
    }
    return ev;
}

static board_rx_event_t on_command_long(board_rx_t *rx, const mavlink_message_t *msg, uint32_t now_ms)
{
    mavlink_command_long_t cmd;
    mavlink_msg_command_long_decode(msg, &cmd);
    const bool for_us = cmd.target_system == rx->sysid
                        && (cmd.target_component == rx->compid || cmd.target_component == MAV_COMP_ID_ALL);
    if (!for_us || cmd.command != MAV_CMD_COMPONENT_ARM_DISARM) {
        rx->counters.ignored++;
        return BOARD_RX_NONE;
    }
    if (cmd.param1 == 1.0f) {
        if (!rx->armed) {
            /* The watchdog runs from the arm: a companion that never commands is caught too. */
            rx->armed = true;
            rx->last_valid_ms = now_ms;
        }
        rx->counters.arms++;
        return BOARD_RX_ARM;
    }
    if (cmd.param1 == 0.0f) {
        rx->armed = false;
        motors_off(rx);
        rx->counters.disarms++;
        return BOARD_RX_DISARM;
    }
    rx->counters.reject_arm_param++;
    return BOARD_RX_REJECT_ARM_PARAM;
}

board_rx_event_t board_rx_handle(board_rx_t *rx, const mavlink_message_t *msg, uint32_t now_ms)
{
    rx->counters.frames++;
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
        return on_motor_command(rx, msg, now_ms);
    case MAVLINK_MSG_ID_COMMAND_LONG:
        return on_command_long(rx, msg, now_ms);
    default:
        rx->counters.ignored++;
        return BOARD_RX_NONE;
    }
}

static bool parser_idle(const board_rx_t *rx)
{
    return mavlink_get_channel_status(rx->chan)->parse_state <= MAVLINK_PARSE_STATE_IDLE;
}

static board_rx_event_t parse_byte(board_rx_t *rx, uint8_t byte, uint32_t now_ms, bool *completed,
                                   bool *failed)
{
    /* mavlink_parse_char flags a bad CRC or unknown id in the channel's parse_error after the call
       (cleared on the next one), and hands back in packet_rx_drop_count the count from before that
       clearing: this byte's header errors plus the previous byte's flag, which was counted then. */
    const mavlink_status_t *chan_status = mavlink_get_channel_status(rx->chan);
    const uint8_t carried = chan_status->parse_error;
    mavlink_message_t msg;
    mavlink_status_t status;
    const uint8_t got = mavlink_parse_char(rx->chan, byte, &msg, &status);
    const uint32_t errors = (uint32_t)(status.packet_rx_drop_count - carried) + chan_status->parse_error;
    rx->counters.parse_errors += errors;
    *completed = got != 0;
    *failed = got == 0 && errors > 0;
    if (got && rx->on_frame) {
        rx->counters.frames++;
        rx->on_frame(&msg, now_ms, rx->frame_ctx);
        return BOARD_RX_NONE;
    }
    return got ? board_rx_handle(rx, &msg, now_ms) : BOARD_RX_NONE;
}

/* Drop the first `count` bytes of the replay buffer. */
static void replay_drop(board_rx_t *rx, uint16_t count)
{
    memmove(rx->replay, rx->replay + count, (size_t)(rx->replay_n - count));
    rx->replay_n = (uint16_t)(rx->replay_n - count);
    rx->replay_pos = (uint16_t)(rx->replay_pos - count);
}

board_rx_event_t board_rx_push(board_rx_t *rx, uint8_t byte, uint32_t now_ms)
{
    board_rx_event_t last = BOARD_RX_NONE;
    if (rx->replay_n >= sizeof rx->replay) {
        /* Unreachable: the buffer starts at the current frame's start byte, and a frame attempt
           ends within MAVLINK_MAX_PACKET_LEN bytes. Never overrun all the same. */
        rx->replay_n = rx->replay_pos = 0;
        rx->frame_start = -1;
        mavlink_reset_channel_status(rx->chan);
    }
    rx->replay[rx->replay_n++] = byte;
    while (rx->replay_pos < rx->replay_n) {
        const uint8_t b = rx->replay[rx->replay_pos++];
        if (rx->frame_start < 0) {
            if (b != MAVLINK_STX && b != MAVLINK_STX_MAVLINK1) {
                replay_drop(rx, rx->replay_pos); /* noise between frames, which the parser skips too */
                continue;
            }
            replay_drop(rx, (uint16_t)(rx->replay_pos - 1)); /* the buffer now starts at this start byte */
            rx->frame_start = 0;
        }
        bool completed = false, failed = false;
        const board_rx_event_t ev = parse_byte(rx, b, now_ms, &completed, &failed);
        if (completed) {
            rx->frame_start = -1;
            replay_drop(rx, rx->replay_pos);
        } else if (failed || parser_idle(rx)) {
            /* The frame begun at the buffer's start failed (the parser may already have taken this
               byte as a new start: it is parsed again below anyway). What followed its start byte
               may hold intact frames it swallowed: parse it again. */
            mavlink_reset_channel_status(rx->chan);
            rx->frame_start = -1;
            rx->replay_pos = 1;
            replay_drop(rx, 1);
        }
        if (ev != BOARD_RX_NONE) {
            last = ev;
            if (rx->sink) {
                rx->sink(ev, now_ms, rx->sink_ctx);
            }
        }
    }
    return last;
}

board_rx_event_t board_rx_tick(board_rx_t *rx, uint32_t now_ms)
{
    /* Unsigned difference: correct across the 49-day wrap of a millisecond clock. */
    if (rx->armed && (uint32_t)(now_ms - rx->last_valid_ms) >= rx->watchdog_ms) {
        rx->armed = false;
        motors_off(rx);
        rx->counters.watchdogs++;
        return BOARD_RX_WATCHDOG;
    }
    return BOARD_RX_NONE;
}

const char *board_rx_event_name(board_rx_event_t ev)
{
    switch (ev) {
    case BOARD_RX_NONE: return "none";
    case BOARD_RX_CMD: return "cmd";
    case BOARD_RX_ARM: return "arm";
    case BOARD_RX_DISARM: return "disarm";
    case BOARD_RX_WATCHDOG: return "watchdog";
    case BOARD_RX_REJECT_MASK: return "mask";
    case BOARD_RX_REJECT_NONFINITE: return "nonfinite";
    case BOARD_RX_REJECT_NEGATIVE: return "negative";
    case BOARD_RX_REJECT_ABOVE_MAX: return "above_max";
    case BOARD_RX_REJECT_DISARMED: return "disarmed";
    case BOARD_RX_REJECT_ARM_PARAM: return "arm_param";
    }
    return "unknown";
}
