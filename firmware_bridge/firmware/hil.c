/*
 * The plant in the loop: see hil.h.
 */
#include "hil.h"

#include <string.h>

#include <checksum.h>

enum { WAIT_SYNC0, WAIT_SYNC1, WAIT_TYPE, WAIT_LEN, IN_PAYLOAD, WAIT_CRC0, WAIT_CRC1 };

static uint32_t plant_bad_frames;
static bool configured;

bool hil_configured(void)
{
    return configured;
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static float get_f32(const uint8_t *p)
{
    const uint32_t u = get_u32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static uint8_t *put_u32(uint8_t *p, uint32_t u)
{
    p[0] = (uint8_t)u;
    p[1] = (uint8_t)(u >> 8);
    p[2] = (uint8_t)(u >> 16);
    p[3] = (uint8_t)(u >> 24);
    return p + 4;
}

static uint8_t *put_f32(uint8_t *p, float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return put_u32(p, u);
}

static void send_frame(uint8_t type, const uint8_t *payload, uint8_t len)
{
    uint8_t buf[4 + 255 + 2];
    buf[0] = HIL_SYNC0;
    buf[1] = HIL_SYNC1;
    buf[2] = type;
    buf[3] = len;
    memcpy(buf + 4, payload, len);
    uint16_t crc = X25_INIT_CRC;
    crc_accumulate_buffer(&crc, (const char *)buf + 2, (uint16_t)(len + 2u));
    buf[4 + len] = (uint8_t)crc;
    buf[5 + len] = (uint8_t)(crc >> 8);
    hal_uart_write(HAL_UART_PLANT, buf, (size_t)len + 6u);
}

void hal_motor_output(const hal_motor_cmd_t *cmd)
{
    uint8_t p[22];
    uint8_t *q = put_u32(p, cmd->answers_tick);
    *q++ = cmd->armed ? 1u : 0u;
    *q++ = cmd->why;
    for (unsigned i = 0; i < HAL_MOTORS; i++) {
        q = put_f32(q, cmd->omega_rad_s[i]);
    }
    send_frame(HIL_MOTOR, p, (uint8_t)(q - p));
}

static uint32_t mean(const board_cycles_t *c)
{
    return c->n ? (uint32_t)(c->sum / c->n) : 0u;
}

/* The STATUS words, in this order (firmware_bridge/plant_link.py names them). */
void hal_report(const struct board *b)
{
    const board_counters_t *k = &b->counters;
    const uint32_t words[] = {
        k->samples_sent, k->resends, k->applied, k->reject_mask, k->reject_time, k->reject_nonfinite,
        k->reject_negative, k->reject_above_max, k->stale, k->disarmed, k->wrong_source, k->arm_refused,
        k->watchdogs, k->no_progress, k->nav_dropped,
        b->rx.counters.frames, b->rx.counters.parse_errors, b->rx.counters.ignored, plant_bad_frames,
        b->frame_cycles.n, b->frame_cycles.max, mean(&b->frame_cycles),
        b->cmd_cycles.n, b->cmd_cycles.max, mean(&b->cmd_cycles), hal_cycles_hz(), hal_cycles_kind(),
        b->watchdog_after_ms, b->watchdog_poll_gap_ms, b->last_why, b->armed ? 1u : 0u,
        k->misaddressed, k->mavlink1_rejected, k->signed_unexpected, k->companions,
    };
    uint8_t p[sizeof words];
    uint8_t *q = p;
    for (unsigned i = 0; i < sizeof words / sizeof words[0]; i++) {
        q = put_u32(q, words[i]);
    }
    send_frame(HIL_STATUS, p, (uint8_t)sizeof p);
}

static void on_plant_frame(const hil_rx_t *h, board_t *b, uint32_t now_ms)
{
    const uint8_t *p = h->payload;
    if (h->type == HIL_NAV && (h->len == 56u || h->len == 72u)) {
        board_nav_t nav;
        nav.tick = get_u32(p);
        nav.has_rotors = h->len == 72u;
        float *dst[] = {nav.q_body_to_ned, nav.omega_body_rad_s, nav.pos_ned_m, nav.vel_ned_m_s, nav.rotor_rad_s};
        const unsigned count[] = {4, 3, 3, 3, 4};
        p += 4;
        for (unsigned v = 0; v < (nav.has_rotors ? 5u : 4u); v++) {
            for (unsigned i = 0; i < count[v]; i++, p += 4) {
                dst[v][i] = get_f32(p);
            }
        }
        board_nav(b, &nav, now_ms);
    } else if (h->type == HIL_CONFIG && h->len == 8u) {
        board_config_t cfg;
        cfg.lockstep = p[0] != 0u;
        cfg.period_ms = (uint32_t)p[2] | (uint32_t)p[3] << 8;
        cfg.omega_max_rad_s = get_f32(p + 4);
        board_configure(b, &cfg);
        configured = true;
    } else if (h->type == HIL_SIGNING && h->len == 40u) {
        const uint64_t now_10us = (uint64_t)get_u32(p + 32) | (uint64_t)get_u32(p + 36) << 32;
        board_set_signing(b, p, now_10us, now_ms);
    } else if (h->type == HIL_END && h->len == 1u) {
        board_end(b, p[0] != 0u, now_ms);
    } else {
        plant_bad_frames++;
    }
}

void hil_plant_bytes(hil_rx_t *h, board_t *b, const uint8_t *data, uint32_t n, uint32_t now_ms)
{
    for (uint32_t i = 0; i < n; i++) {
        const uint8_t c = data[i];
        switch (h->state) {
        case WAIT_SYNC0:
            h->state = c == HIL_SYNC0 ? WAIT_SYNC1 : WAIT_SYNC0;
            break;
        case WAIT_SYNC1:
            h->state = c == HIL_SYNC1 ? WAIT_TYPE : (c == HIL_SYNC0 ? WAIT_SYNC1 : WAIT_SYNC0);
            break;
        case WAIT_TYPE:
            h->type = c;
            h->crc = X25_INIT_CRC;
            crc_accumulate(c, &h->crc);
            h->state = WAIT_LEN;
            break;
        case WAIT_LEN:
            h->len = c;
            h->got = 0;
            crc_accumulate(c, &h->crc);
            h->state = c ? IN_PAYLOAD : WAIT_CRC0;
            break;
        case IN_PAYLOAD:
            h->payload[h->got++] = c;
            crc_accumulate(c, &h->crc);
            if (h->got == h->len) {
                h->state = WAIT_CRC0;
            }
            break;
        case WAIT_CRC0:
            h->crc_lo = c;
            h->state = WAIT_CRC1;
            break;
        default:
            h->state = WAIT_SYNC0;
            if ((uint16_t)(h->crc_lo | c << 8) == h->crc) {
                on_plant_frame(h, b, now_ms);
            } else {
                plant_bad_frames++;
            }
            break;
        }
    }
}
