/*
 * The board core: see board.h and PROTOCOL.md. The rules follow sitl/board.py (BoardCore) one for
 * one, and a test holds the two to the same output for the same input.
 */
#include "board.h"

#include <string.h>

#define RAD_S_TO_RPM 9.5492965855137201f /* 30 / pi */

static const char WATCHDOG_TEXT[] = "command watchdog: no motor command for 200 ms, motors stopped";
static const char NO_PROGRESS_TEXT[] = "lockstep: no valid answer for 2 s, motors stopped";

/* --- output ------------------------------------------------------------------------------------ */

static void send(board_t *b, mavlink_message_t *msg)
{
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    const uint16_t n = mavlink_msg_to_send_buffer(buf, msg);
    (void)b;
    hal_uart_write(HAL_UART_COMPANION, buf, n);
}

static void send_heartbeat(board_t *b)
{
    mavlink_message_t msg;
    mavlink_msg_heartbeat_pack_chan(BOARD_SYSID, BOARD_COMPID, b->rx.chan, &msg, MAV_TYPE_QUADROTOR,
                                    MAV_AUTOPILOT_GENERIC, b->armed ? MAV_MODE_FLAG_SAFETY_ARMED : 0,
                                    b->cfg.lockstep ? BOARD_CUSTOM_MODE_LOCKSTEP : 0,
                                    b->armed ? MAV_STATE_ACTIVE : MAV_STATE_STANDBY);
    send(b, &msg);
}

static void send_ack(board_t *b, uint16_t command, uint8_t result)
{
    mavlink_message_t msg;
    mavlink_msg_command_ack_pack_chan(BOARD_SYSID, BOARD_COMPID, b->rx.chan, &msg, command, result, 0, 0,
                                      BOARD_PEER_SYSID, BOARD_PEER_COMPID);
    send(b, &msg);
}

static void send_text(board_t *b, const char *text)
{
    char field[50];
    const size_t n = strlen(text);
    memset(field, 0, sizeof field);
    memcpy(field, text, n < sizeof field ? n : sizeof field);
    mavlink_message_t msg;
    mavlink_msg_statustext_pack_chan(BOARD_SYSID, BOARD_COMPID, b->rx.chan, &msg, MAV_SEVERITY_CRITICAL, field,
                                     0, 0);
    send(b, &msg);
}

static void send_sample(board_t *b, uint32_t stamp_ms, const board_nav_t *s)
{
    static const float no_offset[4] = {0.0f, 0.0f, 0.0f, 0.0f};
    mavlink_message_t msg;
    mavlink_msg_attitude_quaternion_pack_chan(BOARD_SYSID, BOARD_COMPID, b->rx.chan, &msg, stamp_ms,
                                              s->q_body_to_ned[0], s->q_body_to_ned[1], s->q_body_to_ned[2],
                                              s->q_body_to_ned[3], s->omega_body_rad_s[0],
                                              s->omega_body_rad_s[1], s->omega_body_rad_s[2], no_offset);
    send(b, &msg);
    mavlink_msg_local_position_ned_pack_chan(BOARD_SYSID, BOARD_COMPID, b->rx.chan, &msg, stamp_ms,
                                             s->pos_ned_m[0], s->pos_ned_m[1], s->pos_ned_m[2], s->vel_ned_m_s[0],
                                             s->vel_ned_m_s[1], s->vel_ned_m_s[2]);
    send(b, &msg);
}

static void send_cycles(board_t *b, const char *name, board_cycles_t *w, uint32_t now_ms)
{
    mavlink_message_t msg;
    const float mean = w->n ? (float)w->sum / (float)w->n : 0.0f;
    mavlink_msg_debug_vect_pack_chan(BOARD_SYSID, BOARD_COMPID, b->rx.chan, &msg, name, (uint64_t)now_ms * 1000u,
                                     mean, (float)w->max, (float)w->n);
    send(b, &msg);
    memset(w, 0, sizeof *w);
}

static void motors(board_t *b, const float omega[HAL_MOTORS], uint32_t answers_tick, hal_why_t why)
{
    hal_motor_cmd_t cmd;
    static const float zero[HAL_MOTORS] = {0.0f, 0.0f, 0.0f, 0.0f};
    memcpy(cmd.omega_rad_s, omega ? omega : zero, sizeof cmd.omega_rad_s);
    cmd.answers_tick = answers_tick;
    cmd.armed = b->armed;
    cmd.why = (uint8_t)why;
    hal_motor_output(&cmd);
}

static void record(board_cycles_t *life, board_cycles_t *window, uint32_t cycles)
{
    board_cycles_t *both[2] = {life, window};
    for (unsigned i = 0; i < 2; i++) {
        both[i]->n++;
        both[i]->sum += cycles;
        if (cycles > both[i]->max) {
            both[i]->max = cycles;
        }
    }
}

/* Motors to 0 and disarmed, told to the companion (heartbeat) and the motors. */
static void stop(board_t *b, hal_why_t why)
{
    b->armed = false;
    b->last_why = (uint8_t)why;
    send_heartbeat(b);
    motors(b, NULL, HAL_TICK_NONE, why);
    hal_report(b);
}

/* --- input ------------------------------------------------------------------------------------- */

static uint32_t stamp_now(const board_t *b, uint32_t now_ms)
{
    return now_ms / b->cfg.period_ms * b->cfg.period_ms;
}

static void on_motor_command(board_t *b, const mavlink_message_t *msg, uint32_t now_ms)
{
    const uint32_t c0 = hal_cycles();
    board_counters_t *k = &b->counters;
    if (!b->armed) {
        k->disarmed++;
        return;
    }
    mavlink_actuator_output_status_t cmd;
    mavlink_msg_actuator_output_status_decode(msg, &cmd);
    if (cmd.active != BOARD_RX_ACTIVE_MASK) {
        k->reject_mask++;
        return;
    }
    if (cmd.time_usec % 1000u != 0u) {
        k->reject_time++;
        return;
    }
    switch (board_rx_check_speeds(cmd.actuator, b->cfg.omega_max_rad_s)) {
    case BOARD_RX_NONE: break;
    case BOARD_RX_REJECT_NONFINITE: k->reject_nonfinite++; return;
    case BOARD_RX_REJECT_NEGATIVE: k->reject_negative++; return;
    default: k->reject_above_max++; return;
    }
    const uint64_t stamp = cmd.time_usec / 1000u;
    /* Lockstep: only the first valid answer to the pending sample (a repeat that arrives before the
       plant's next sample does is stale, as it would be after it). */
    if (!b->have_pending || (b->cfg.lockstep ? stamp != b->pending_ms || b->answered : stamp > b->pending_ms)) {
        k->stale++;
        return;
    }
    b->answered = true;
    b->last_cmd_ms = now_ms;
    b->last_progress_ms = now_ms;
    k->applied++;
    const uint32_t tick = (uint32_t)((stamp - b->arm_stamp_ms) / b->cfg.period_ms);
    motors(b, cmd.actuator, stamp >= b->arm_stamp_ms ? tick : HAL_TICK_NONE, HAL_WHY_COMMAND);
    record(&b->cmd_cycles, &b->cmd_window, hal_cycles() - c0);
}

static void on_arm_disarm(board_t *b, const mavlink_command_long_t *cmd, uint32_t now_ms)
{
    if (cmd->param1 != 1.0f && cmd->param1 != 0.0f) {
        b->counters.arm_refused++;
        send_ack(b, cmd->command, MAV_RESULT_DENIED);
        return;
    }
    send_ack(b, cmd->command, MAV_RESULT_ACCEPTED);
    if (cmd->param1 == 1.0f && !b->armed && !b->ended) {
        b->armed = true;
        /* The first sample after the arm gets the next stamp after every sample already sent. */
        const uint32_t next = b->have_pending ? b->pending_ms + b->cfg.period_ms : b->cfg.period_ms - 1u;
        const uint32_t now_stamp = stamp_now(b, now_ms);
        b->arm_stamp_ms = now_stamp > next ? now_stamp : next;
        b->have_pending = false;
        b->have_prearm = false; /* from now on the samples are the navigation unit's, or none */
        b->last_cmd_ms = b->last_progress_ms = b->sent_pending_ms = now_ms;
        send_heartbeat(b);
        motors(b, b->hold_rad_s, HAL_TICK_NONE, HAL_WHY_ARM);
    } else if (cmd->param1 == 0.0f && b->armed) {
        stop(b, HAL_WHY_DISARM);
    }
}

static void on_frame(const mavlink_message_t *msg, uint32_t now_ms, void *ctx)
{
    board_t *b = ctx;
    b->frame_done = true;
    /* The checks in the order of the Python codec (fcstack/link/codec.py), so both count a frame alike. */
    if (msg->magic == MAVLINK_STX_MAVLINK1) {
        b->counters.mavlink1_rejected++;
        return;
    }
    if (msg->sysid != BOARD_PEER_SYSID || msg->compid != BOARD_PEER_COMPID) {
        b->counters.wrong_source++;
        return;
    }
    if ((msg->incompat_flags & MAVLINK_IFLAG_SIGNED) && b->signing_base == 0u) {
        b->counters.signed_unexpected++;
        return;
    }
    b->last_heard_ms = now_ms;
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
        on_motor_command(b, msg, now_ms);
        return;
    case MAVLINK_MSG_ID_COMMAND_LONG: {
        mavlink_command_long_t cmd;
        mavlink_msg_command_long_decode(msg, &cmd);
        if (cmd.target_system != BOARD_SYSID || cmd.target_component != BOARD_COMPID) {
            b->counters.misaddressed++;
        } else if (cmd.command == MAV_CMD_COMPONENT_ARM_DISARM) {
            on_arm_disarm(b, &cmd, now_ms);
        } else {
            send_ack(b, cmd.command, MAV_RESULT_UNSUPPORTED);
        }
        return;
    }
    case MAVLINK_MSG_ID_HEARTBEAT:
        if (!b->companion_seen) {
            /* Answered at once rather than at the next 1 Hz heartbeat. */
            b->companion_seen = true;
            b->counters.companions++;
            send_heartbeat(b);
        }
        return;
    default:
        b->rx.counters.ignored++;
        return;
    }
}

void board_companion_bytes(board_t *b, const uint8_t *data, uint32_t n, uint32_t now_ms)
{
    for (uint32_t i = 0; i < n; i++) {
        const uint32_t c0 = hal_cycles();
        (void)board_rx_push(&b->rx, data[i], now_ms);
        b->frame_acc += hal_cycles() - c0;
        if (b->frame_done) {
            record(&b->frame_cycles, &b->frame_window, b->frame_acc);
            b->frame_acc = 0;
            b->frame_done = false;
        }
    }
}

void board_nav(board_t *b, const board_nav_t *nav, uint32_t now_ms)
{
    if (nav->tick == HAL_TICK_NONE) {
        if (b->armed) {
            b->counters.nav_dropped++; /* sent before the arm, arrived after it */
            return;
        }
        /* The state before the arm, which board_poll streams at the control rate. */
        b->prearm = *nav;
        if (nav->has_rotors) {
            memcpy(b->hold_rad_s, nav->rotor_rad_s, sizeof b->hold_rad_s);
        }
        b->have_prearm = true;
        board_poll(b, now_ms);
        return;
    }
    if (!b->armed) {
        b->counters.nav_dropped++;
        return;
    }
    b->pending = *nav;
    b->pending_tick = nav->tick;
    b->answered = false;
    b->pending_ms = b->arm_stamp_ms + nav->tick * b->cfg.period_ms;
    b->have_pending = true;
    b->sent_pending_ms = now_ms;
    send_sample(b, b->pending_ms, nav);
    b->counters.samples_sent++;
    if (nav->has_rotors) {
        for (uint8_t i = 0; i < HAL_MOTORS; i++) {
            mavlink_message_t msg;
            mavlink_msg_raw_rpm_pack_chan(BOARD_SYSID, BOARD_COMPID, b->rx.chan, &msg, i,
                                          nav->rotor_rad_s[i] * RAD_S_TO_RPM);
            send(b, &msg);
        }
    }
}

void board_end(board_t *b, bool failed, uint32_t now_ms)
{
    (void)failed;
    (void)now_ms;
    b->ended = true;
    if (b->armed) {
        stop(b, HAL_WHY_END);
    }
}

/* --- time -------------------------------------------------------------------------------------- */

void board_set_signing(board_t *b, const uint8_t key[32], uint64_t now_10us, uint32_t now_ms)
{
    memcpy(b->signing.secret_key, key, sizeof b->signing.secret_key);
    b->signing.link_id = 0;
    b->signing.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
    b->signing.accept_unsigned_callback = NULL;
    b->signing_base = now_10us - (uint64_t)now_ms * 100u;
    b->signing.timestamp = now_10us;
    mavlink_status_t *status = mavlink_get_channel_status(b->rx.chan);
    status->signing = &b->signing;
    status->signing_streams = &b->signing_streams;
}

void board_poll(board_t *b, uint32_t now_ms)
{
    const uint32_t gap_ms = now_ms - b->last_poll_ms;
    b->last_poll_ms = now_ms;
    if (b->signing_base != 0u) {
        /* Signing time follows the clock (the library only counts it up per frame sent). */
        const uint64_t now_10us = b->signing_base + (uint64_t)now_ms * 100u;
        if (now_10us > b->signing.timestamp) {
            b->signing.timestamp = now_10us;
        }
    }
    if ((int32_t)(now_ms - b->next_hb_ms) >= 0) {
        send_heartbeat(b);
        send_cycles(b, "rx_cyc", &b->frame_window, now_ms);
        send_cycles(b, "cmd_cyc", &b->cmd_window, now_ms);
        hal_report(b);
        b->next_hb_ms += BOARD_HEARTBEAT_MS * ((now_ms - b->next_hb_ms) / BOARD_HEARTBEAT_MS + 1u);
    }
    if (!b->armed) {
        if (b->companion_seen && now_ms - b->last_heard_ms >= BOARD_COMPANION_QUIET_MS) {
            b->companion_seen = false;
        }
        if (b->have_prearm && (int32_t)(now_ms - b->next_prearm_ms) >= 0) {
            b->pending_ms = stamp_now(b, now_ms);
            b->have_pending = true;
            send_sample(b, b->pending_ms, &b->prearm);
            b->next_prearm_ms += b->cfg.period_ms * ((now_ms - b->next_prearm_ms) / b->cfg.period_ms + 1u);
        }
        return;
    }
    if (b->cfg.lockstep) {
        if (now_ms - b->last_progress_ms >= BOARD_LOCKSTEP_NO_PROGRESS_MS) {
            b->counters.no_progress++;
            send_text(b, NO_PROGRESS_TEXT);
            stop(b, HAL_WHY_NO_PROGRESS);
        } else if (b->have_pending && now_ms - b->sent_pending_ms >= BOARD_LOCKSTEP_RESEND_MS) {
            /* Framed anew (a new sequence number), never the same bytes. */
            send_sample(b, b->pending_ms, &b->pending);
            b->sent_pending_ms = now_ms;
            b->counters.resends++;
        }
        return;
    }
    if (now_ms - b->last_cmd_ms >= BOARD_COMMAND_WATCHDOG_MS) {
        b->counters.watchdogs++;
        b->watchdog_after_ms = now_ms - b->last_cmd_ms;
        b->watchdog_poll_gap_ms = gap_ms;
        send_text(b, WATCHDOG_TEXT);
        stop(b, HAL_WHY_WATCHDOG);
    }
}

void board_configure(board_t *b, const board_config_t *cfg)
{
    if (b->armed || cfg->period_ms == 0u) {
        return;
    }
    b->cfg = *cfg;
    b->rx.omega_max_rad_s = cfg->omega_max_rad_s;
}

void board_init(board_t *b, const board_config_t *cfg)
{
    memset(b, 0, sizeof *b);
    /* The parser only: the board checks and applies frames itself (on_frame), with its own watchdog. */
    board_rx_init(&b->rx, MAVLINK_COMM_0, cfg->omega_max_rad_s, BOARD_COMMAND_WATCHDOG_MS);
    b->rx.on_frame = on_frame;
    b->rx.frame_ctx = b;
    b->cfg = *cfg;
    b->next_hb_ms = 0;
}
