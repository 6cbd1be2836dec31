/*
 * The MAVLink C library as the firmware includes it. Its channel state (parser status, signing, the
 * receive buffer) lives in one place, defined in board_rx.c: by default each file that includes the
 * headers would get its own copy (static arrays inside static inline functions), and the signing set
 * up in one file would not be seen by the parser in another.
 */
#ifndef MAVLINK_PORT_H
#define MAVLINK_PORT_H

#define MAVLINK_EXTERNAL_RX_STATUS
#define MAVLINK_EXTERNAL_RX_BUFFER
#include <mavlink_types.h>
extern mavlink_status_t m_mavlink_status[MAVLINK_COMM_NUM_BUFFERS];
extern mavlink_message_t m_mavlink_buffer[MAVLINK_COMM_NUM_BUFFERS];
#include <common/mavlink.h>

#endif /* MAVLINK_PORT_H */
