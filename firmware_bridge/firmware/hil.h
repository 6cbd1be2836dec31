/*
 * The plant in the loop: the emulated board's second UART carries the navigation unit and the motors,
 * in a small framing of its own (firmware_bridge/plant_link.py is the other end):
 *
 *   0xA5 0x5A TYPE LEN PAYLOAD[LEN] CRC16   (CRC-16/MCRF4XX, as MAVLink's, over TYPE..PAYLOAD, LE)
 *
 *   plant -> board   0x01 CONFIG  u8 lockstep, u8 0, u16 period_ms, f32 omega_max_rad_s
 *                    0x02 NAV     u32 tick (0xFFFFFFFF: the state before the arm, which the board
 *                                 streams itself), f32 q[4] (w,x,y,z body to NED), f32 omega_body[3],
 *                                 f32 pos_ned[3], f32 vel_ned[3], and at the RAW_RPM rate only
 *                                 f32 rotor_rad_s[4] (measured motor speeds)
 *                    0x03 END     u8 failed: the run is over, stop and disarm
 *                    0x04 SIGNING u8 key[32], u64 time (10 us units since 2015-01-01): sign from now on
 *   board -> plant   0x81 MOTOR   u32 answers_tick, u8 armed, u8 why (hal_why_t), f32 omega_rad_s[4]
 *                    0x82 STATUS  u32 x HIL_STATUS_WORDS: the counters, in the order of hil.c's report
 *
 * All little-endian. Few bytes on purpose: QEMU's UART model takes about 50 us per received byte. hal_motor_output and hal_report of the emulated builds live here.
 */
#ifndef HIL_H
#define HIL_H

#include <stdbool.h>
#include <stdint.h>

#include "board.h"

#define HIL_SYNC0 0xA5u
#define HIL_SYNC1 0x5Au
#define HIL_CONFIG 0x01u
#define HIL_NAV 0x02u
#define HIL_END 0x03u
#define HIL_SIGNING 0x04u
#define HIL_MOTOR 0x81u
#define HIL_STATUS 0x82u

typedef struct {
    uint8_t state;
    uint8_t type;
    uint8_t len;
    uint8_t got;
    uint16_t crc;
    uint8_t payload[255];
    uint8_t crc_lo;
} hil_rx_t;

/* True once the plant sent its CONFIG: until then the board stays silent (its heartbeat must not
   announce the wrong timing mode). */
bool hil_configured(void);

/* Feed bytes from the plant UART; complete frames go to the board. */
void hil_plant_bytes(hil_rx_t *h, board_t *b, const uint8_t *data, uint32_t n, uint32_t now_ms);

#endif /* HIL_H */
