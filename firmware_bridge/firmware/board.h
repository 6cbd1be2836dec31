/*
 * The board side of the fcstack wire contract (PROTOCOL.md) as firmware: MAVLink from the companion
 * in (board_rx's resynchronizing parser), navigation samples from the navigation unit in, MAVLink to
 * the companion and commands to the motors out, through hal.h only. C99, fixed-size state, no heap.
 *
 * Before the arm it streams the navigation unit's latest sample (the frozen initial state) at the
 * control rate, stamped by its own clock, and ignores motor commands (counted). At the arm the motors hold the rotors' speeds until the first command; the
 * samples after it are stamped arm_stamp + tick * period. Real time: the latest valid command is
 * applied (zero-order hold), and no valid command for 200 ms stops the motors and disarms. Lockstep
 * (announced in the heartbeat's custom_mode bit 0): only the answer to the pending sample is applied,
 * the pending sample is sent again after 100 ms, and 2 s without progress stops the motors and disarms.
 */
#ifndef BOARD_H
#define BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "board_rx.h"
#include "hal.h"

#define BOARD_SYSID 1u
#define BOARD_COMPID 1u            /* MAV_COMP_ID_AUTOPILOT1 */
#define BOARD_PEER_SYSID 1u
#define BOARD_PEER_COMPID 191u     /* MAV_COMP_ID_ONBOARD_COMPUTER */
#define BOARD_COMMAND_WATCHDOG_MS 200u
#define BOARD_LOCKSTEP_RESEND_MS 100u
#define BOARD_LOCKSTEP_NO_PROGRESS_MS 2000u
#define BOARD_HEARTBEAT_MS 1000u
/* Disarmed, the board lets a companion go after three missed heartbeats (answering the next one's first
   heartbeat at once again). */
#define BOARD_COMPANION_QUIET_MS 3000u
#define BOARD_CUSTOM_MODE_LOCKSTEP 1u

typedef struct {
    bool lockstep;
    uint32_t period_ms;       /* control period, whole milliseconds */
    float omega_max_rad_s;
} board_config_t;

typedef struct {
    uint32_t tick;            /* sample index since the arm; HAL_TICK_NONE before the arm */
    float q_body_to_ned[4];   /* w, x, y, z */
    float omega_body_rad_s[3];
    float pos_ned_m[3];
    float vel_ned_m_s[3];
    float rotor_rad_s[HAL_MOTORS]; /* measured motor speeds, when has_rotors (at the RAW_RPM rate) */
    bool has_rotors;
} board_nav_t;

typedef struct {
    uint32_t n;
    uint32_t max;
    uint64_t sum;
} board_cycles_t;

typedef struct {
    uint32_t samples_sent;    /* after the arm */
    uint32_t resends;
    uint32_t applied;
    uint32_t reject_mask;
    uint32_t reject_time;     /* time_usec not a whole number of milliseconds */
    uint32_t reject_nonfinite;
    uint32_t reject_negative;
    uint32_t reject_above_max;
    uint32_t stale;           /* valid, but answers no pending sample (lockstep) or one never sent */
    uint32_t disarmed;        /* motor commands while disarmed (ignored) */
    uint32_t wrong_source;    /* good frames from another sysid/compid than the companion's */
    uint32_t arm_refused;     /* ARM_DISARM with param1 neither 1 nor 0 (denied) */
    uint32_t misaddressed;    /* COMMAND_LONG for another system or component (ignored, not answered) */
    uint32_t mavlink1_rejected; /* good MAVLink 1 frames (the contract's link is MAVLink 2 only) */
    uint32_t signed_unexpected; /* signed frames while signing is off (dropped, as unsigned ones are when on) */
    uint32_t companions;      /* companions that completed the handshake (their first heartbeat) */
    uint32_t watchdogs;
    uint32_t no_progress;
    uint32_t nav_dropped;     /* samples from before the arm that arrived after it, or after the disarm */
} board_counters_t;

typedef struct board {
    board_rx_t rx;
    board_config_t cfg;
    bool armed;
    bool companion_seen;
    uint32_t last_heard_ms;   /* the last frame from the companion that passed every check */
    bool ended;               /* the plant ended the run: no more arming */
    bool have_pending;
    bool have_prearm;
    bool answered;            /* lockstep: the pending sample's answer was applied */
    uint32_t arm_stamp_ms;    /* time_boot_ms of the first sample after the arm */
    uint32_t pending_ms;      /* stamp of the last sample sent */
    uint32_t pending_tick;
    board_nav_t pending;      /* the last sample after the arm, for lockstep re-sends */
    float hold_rad_s[HAL_MOTORS]; /* the rotors' speeds before the arm */
    uint32_t sent_pending_ms;
    uint32_t last_progress_ms;
    uint32_t last_cmd_ms;
    uint32_t next_hb_ms;
    uint32_t next_prearm_ms;
    board_nav_t prearm;       /* the sample streamed before the arm */
    uint32_t watchdog_after_ms; /* time from the last applied command to the watchdog, when it fired */
    uint32_t watchdog_poll_gap_ms; /* ... and the time since the poll before (1 unless the CPU stalled) */
    uint32_t last_poll_ms;
    uint8_t last_why;         /* hal_why_t of the last disarm */
    board_counters_t counters;
    /* Timing, in hal_cycles() counts: every byte's parse cost is summed into the frame it ends. */
    uint32_t frame_acc;
    bool frame_done;
    board_cycles_t frame_cycles, frame_window;
    board_cycles_t cmd_cycles, cmd_window;
    /* MAVLink 2 signing (off until board_set_signing): every frame sent is signed, and frames that are
       unsigned, wrongly signed or replayed fail in the parser (counted as parse errors). */
    mavlink_signing_t signing;
    mavlink_signing_streams_t signing_streams;
    uint64_t signing_base;    /* signing time at boot, 10 us units since 2015-01-01 */
} board_t;

void board_init(board_t *b, const board_config_t *cfg);
void board_configure(board_t *b, const board_config_t *cfg); /* before the arm only */

/* Bytes from the companion's UART at now_ms. */
void board_companion_bytes(board_t *b, const uint8_t *data, uint32_t n, uint32_t now_ms);

/* A navigation sample at now_ms. */
void board_nav(board_t *b, const board_nav_t *nav, uint32_t now_ms);

/* The plant (or the vehicle's power) ended the run: stop and disarm. */
void board_end(board_t *b, bool failed, uint32_t now_ms);

/* Turn on MAVLink 2 signing with a 32-byte key; now_10us: the time (10 us units since 2015-01-01, from
   GPS, a real-time clock or the plant) at now_ms, so that the first timestamps are accepted. */
void board_set_signing(board_t *b, const uint8_t key[32], uint64_t now_10us, uint32_t now_ms);

/* Heartbeats, watchdogs, lockstep re-sends, reports: call at least once per millisecond. */
void board_poll(board_t *b, uint32_t now_ms);

#endif /* BOARD_H */
