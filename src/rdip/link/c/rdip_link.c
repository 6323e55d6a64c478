/* rdip_link: the rig side of the rdip wire protocol (see rdip_link.h). */
#include "rdip_link.h"

#include <float.h>
#include <limits.h>
#include <string.h>

/* Floats travel as their IEEE bits: a float or double of another format cannot be copied so.
 * (A negative array size stops the build on such a target.) */
#if FLT_MANT_DIG != 24 || FLT_MAX_EXP != 128 || DBL_MANT_DIG != 53 || DBL_MAX_EXP != 1024
#error "rdip_link needs IEEE-754 binary32 float and binary64 double (avr-gcc: -mdouble=64)"
#endif
typedef char rdip_float_is_32_bits[(sizeof(float) == sizeof(uint32_t)) ? 1 : -1];
typedef char rdip_double_is_64_bits[(sizeof(double) == sizeof(uint64_t)) ? 1 : -1];

/* ---- little-endian fields, byte by byte so that the host's byte order never matters ---- */

static void put_le(uint8_t *p, uint64_t v, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; i++, v >>= 8)
        p[i] = (uint8_t)(v & 0xFFu);
}

static uint64_t get_le(const uint8_t *p, unsigned n)
{
    uint64_t v = 0;
    while (n-- > 0)
        v = (v << 8) | p[n];
    return v;
}

static uint32_t get_u32(const uint8_t *p) { return (uint32_t)get_le(p, 4); }

/* Two's complement by arithmetic, not by a cast, which C99 leaves implementation-defined
 * (the other way, int32 -> uint32, is defined: modulo 2^32). */
static int32_t get_i32(const uint8_t *p)
{
    uint32_t u = get_u32(p);
    return u <= 0x7FFFFFFFu ? (int32_t)u : (int32_t)(u - 0x80000000u) - 0x7FFFFFFF - 1;
}

/* Floats through their bits: memcpy is the conversion C99 defines without aliasing. */
static void put_f32(uint8_t *p, float f)
{
    uint32_t bits;
    memcpy(&bits, &f, sizeof bits);
    put_le(p, bits, 4);
}

static void put_f64(uint8_t *p, double d)
{
    uint64_t bits;
    memcpy(&bits, &d, sizeof bits);
    put_le(p, bits, 8);
}

static float get_f32(const uint8_t *p)
{
    uint32_t bits = get_u32(p);
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

static double get_f64(const uint8_t *p)
{
    uint64_t bits = get_le(p, 8);
    double d;
    memcpy(&d, &bits, sizeof d);
    return d;
}

/* inf and NaN have all exponent bits set: no libm isfinite needed. */
static int finite32(const uint8_t *p) { return (get_u32(p) & 0x7F800000u) != 0x7F800000u; }
static int finite64(const uint8_t *p) { return (get_u32(p + 4) & 0x7FF00000u) != 0x7FF00000u; }

/* ---- CRC-16/CCITT-FALSE ---- */

uint16_t rdip_crc16(const uint8_t *data, size_t n)
{
    /* Bitwise rather than a 512-byte table: ~50 bytes per sample x 8 shifts is nothing at
     * 1 kHz, while flash on a small part is not. */
    uint16_t crc = 0xFFFFu;
    size_t i;
    int k;
    for (i = 0; i < n; i++) {
        crc = (uint16_t)(crc ^ (uint16_t)((uint16_t)data[i] << 8));
        for (k = 0; k < 8; k++)
            crc = (crc & 0x8000u) ? (uint16_t)((uint16_t)(crc << 1) ^ 0x1021u)
                                  : (uint16_t)(crc << 1);
    }
    return crc;
}

/* ---- COBS ---- */

size_t rdip_cobs_encode(const uint8_t *in, size_t n, uint8_t *out)
{
    size_t i, code_at = 0, o = 1;
    uint8_t code = 1;
    for (i = 0; i < n; i++) {
        if (in[i] != 0) {
            out[o++] = in[i];
            if (++code != 0xFFu)
                continue; /* else 254 bytes without a zero: a block of their own */
        }
        out[code_at] = code;
        code_at = o++;
        code = 1;
    }
    out[code_at] = code; /* an empty last block after 254 bytes too, as cobs.py writes it */
    return o;
}

int rdip_cobs_decode(const uint8_t *in, size_t n, uint8_t *out)
{
    size_t i = 0, o = 0, j, end;
    if (n > (size_t)INT_MAX) return RDIP_E_LONG;
    while (i < n) {
        uint8_t code = in[i];
        end = i + code;
        if (code == 0 || end > n) return RDIP_E_COBS;
        for (j = i + 1; j < end; j++) {
            if (in[j] == 0) return RDIP_E_COBS;
            out[o++] = in[j];
        }
        i = end;
        if (code != 0xFFu && i < n) out[o++] = 0;
    }
    return (int)o;
}

/* ---- frames ---- */

/* p holds n payload bytes and room for 2 more (the CRC). */
static size_t finish_frame(uint8_t *p, size_t n, uint8_t *out)
{
    size_t len;
    put_le(p + n, rdip_crc16(p, n), 2);
    len = rdip_cobs_encode(p, n + 2u, out);
    out[len] = 0;
    return len + 1u;
}

/* HELLO and RIG_INFO share their first 28 bytes but the type. */
static void put_info(uint8_t *p, uint8_t type, uint8_t version, uint32_t period_us,
                     const uint32_t cpr[3], float theta_limit, float u_max, uint16_t wd_ms)
{
    p[0] = type;
    p[1] = version;
    put_le(p + 2, period_us, 4);
    put_le(p + 6, cpr[0], 4);
    put_le(p + 10, cpr[1], 4);
    put_le(p + 14, cpr[2], 4);
    put_f32(p + 18, theta_limit);
    put_f32(p + 22, u_max);
    put_le(p + 26, wd_ms, 2);
}

static void get_info(const uint8_t *p, uint8_t *version, uint32_t *period_us, uint32_t cpr[3],
                     float *theta_limit, float *u_max, uint16_t *wd_ms)
{
    *version = p[1];
    *period_us = get_u32(p + 2);
    cpr[0] = get_u32(p + 6);
    cpr[1] = get_u32(p + 10);
    cpr[2] = get_u32(p + 14);
    *theta_limit = get_f32(p + 18);
    *u_max = get_f32(p + 22);
    *wd_ms = (uint16_t)get_le(p + 26, 2);
}

size_t rdip_pack_hello(const rdip_hello_t *msg, uint8_t *out)
{
    uint8_t p[RDIP_HELLO_SIZE + 2u];
    put_info(p, RDIP_HELLO, msg->version, msg->period_us, msg->cpr, msg->theta_limit,
             msg->u_max, msg->watchdog_ms);
    return finish_frame(p, RDIP_HELLO_SIZE, out);
}

size_t rdip_pack_rig_info(const rdip_rig_info_t *msg, uint8_t *out)
{
    uint8_t p[RDIP_RIG_INFO_SIZE + 2u];
    put_info(p, RDIP_RIG_INFO, msg->version, msg->period_us, msg->cpr, msg->theta_limit,
             msg->u_max, msg->watchdog_ms);
    p[28] = msg->flags;
    p[29] = msg->verdict;
    return finish_frame(p, RDIP_RIG_INFO_SIZE, out);
}

size_t rdip_pack_sample(const rdip_sample_t *msg, uint8_t *out)
{
    uint8_t p[RDIP_SAMPLE_SIZE + 2u];
    p[0] = RDIP_SAMPLE;
    put_le(p + 1, msg->seq, 4);
    put_le(p + 5, msg->rig_time_us, 8);
    put_le(p + 13, (uint32_t)msg->counts[0], 4);
    put_le(p + 17, (uint32_t)msg->counts[1], 4);
    put_le(p + 21, (uint32_t)msg->counts[2], 4);
    put_f64(p + 25, msg->u_applied);
    put_le(p + 33, msg->status, 2);
    return finish_frame(p, RDIP_SAMPLE_SIZE, out);
}

size_t rdip_pack_command(const rdip_command_t *msg, uint8_t *out)
{
    uint8_t p[RDIP_COMMAND_SIZE + 2u];
    p[0] = RDIP_COMMAND;
    put_le(p + 1, msg->seq, 4);
    put_f64(p + 5, msg->u);
    p[13] = msg->mode;
    return finish_frame(p, RDIP_COMMAND_SIZE, out);
}

int rdip_unpack(const uint8_t *frame, size_t n, rdip_message_t *out)
{
    uint8_t p[RDIP_MAX_FRAME];
    size_t m;
    int len;
    if (n > RDIP_MAX_FRAME) return RDIP_E_LONG;
    len = rdip_cobs_decode(frame, n, p);
    if (len < 0) return len;
    if (len < 3) return RDIP_E_SHORT;
    m = (size_t)len - 2u;
    if (rdip_crc16(p, m) != get_le(p + m, 2)) return RDIP_E_CRC;
    out->type = p[0];
    switch (p[0]) {
    case RDIP_HELLO: {
        rdip_hello_t *h = &out->body.hello;
        if (m != RDIP_HELLO_SIZE) return RDIP_E_LENGTH;
        if (!finite32(p + 18) || !finite32(p + 22)) return RDIP_E_NONFINITE;
        get_info(p, &h->version, &h->period_us, h->cpr, &h->theta_limit, &h->u_max,
                 &h->watchdog_ms);
        return RDIP_HELLO;
    }
    case RDIP_RIG_INFO: {
        rdip_rig_info_t *r = &out->body.rig_info;
        if (m != RDIP_RIG_INFO_SIZE) return RDIP_E_LENGTH;
        if (!finite32(p + 18) || !finite32(p + 22)) return RDIP_E_NONFINITE;
        get_info(p, &r->version, &r->period_us, r->cpr, &r->theta_limit, &r->u_max,
                 &r->watchdog_ms);
        r->flags = p[28];
        r->verdict = p[29];
        return RDIP_RIG_INFO;
    }
    case RDIP_SAMPLE: {
        rdip_sample_t *s = &out->body.sample;
        if (m != RDIP_SAMPLE_SIZE) return RDIP_E_LENGTH;
        if (!finite64(p + 25)) return RDIP_E_NONFINITE;
        s->seq = get_u32(p + 1);
        s->rig_time_us = get_le(p + 5, 8);
        s->counts[0] = get_i32(p + 13);
        s->counts[1] = get_i32(p + 17);
        s->counts[2] = get_i32(p + 21);
        s->u_applied = get_f64(p + 25);
        s->status = (uint16_t)get_le(p + 33, 2);
        return RDIP_SAMPLE;
    }
    case RDIP_COMMAND: {
        rdip_command_t *c = &out->body.command;
        if (m != RDIP_COMMAND_SIZE) return RDIP_E_LENGTH;
        if (p[13] > RDIP_CMD_BRAKE) return RDIP_E_MODE; /* before u: messages.unpack's order */
        if (!finite64(p + 5)) return RDIP_E_NONFINITE;
        c->seq = get_u32(p + 1);
        c->u = get_f64(p + 5);
        c->mode = p[13];
        return RDIP_COMMAND;
    }
    default:
        return RDIP_E_TYPE;
    }
}

/* ---- the byte-stream deframer ---- */

void rdip_deframer_init(rdip_deframer_t *d, int synced)
{
    d->count = 0;
    d->synced = (uint8_t)(synced != 0);
}

int rdip_deframer_feed(rdip_deframer_t *d, uint8_t byte)
{
    uint16_t n = d->count;
    uint8_t was_synced = d->synced;
    if (byte != 0) {
        if (n < RDIP_MAX_FRAME) d->buf[n] = byte;
        /* transport._Deframer drops a run of more than 4 frames without a delimiter as
         * garbage and starts afresh; doing the same keeps the two equal byte for byte. */
        d->count = (uint16_t)(n + 1u > 4u * RDIP_MAX_FRAME ? 0u : n + 1u);
        return 0;
    }
    d->count = 0;
    d->synced = 1;
    if (!was_synced || n == 0) return 0; /* a partial frame before the first 0x00, or none */
    return n > RDIP_MAX_FRAME ? RDIP_E_LONG : (int)n;
}

/* ---- the handshake ---- */

uint8_t rdip_judge_hello(const rdip_hello_t *hello, const rdip_rig_info_t *own)
{
    unsigned bad = 0;
    if (hello->version != own->version) bad |= RDIP_BAD_VERSION;
    if (hello->period_us != own->period_us) bad |= RDIP_BAD_PERIOD;
    if (hello->cpr[0] != own->cpr[0] || hello->cpr[1] != own->cpr[1] ||
        hello->cpr[2] != own->cpr[2])
        bad |= RDIP_BAD_CPR;
    /* `>` as in Python: a NaN would pass (unpack never yields one). */
    if (hello->theta_limit > own->theta_limit || hello->u_max > own->u_max)
        bad |= RDIP_BAD_LIMITS;
    return (uint8_t)bad;
}

/* ---- the rig state machine ---- */

/* min(max(v, lo), hi) with Python's semantics, NaN and signed zeros included. */
static float clip(float v, float lo, float hi)
{
    float a = (lo > v) ? lo : v;
    return (hi < a) ? hi : a;
}

static double clip_d(double v, double lo, double hi)
{
    double a = (lo > v) ? lo : v;
    return (hi < a) ? hi : a;
}

static float brake(const rdip_rig_t *rig, float w)
{
    return -clip(w / rig->brake_tau, -rig->u_max, rig->u_max);
}

static int latched(uint8_t state)
{
    return state == RDIP_RIG_BRAKE || state == RDIP_RIG_REST || state == RDIP_RIG_DISABLED;
}

static void latch(rdip_rig_t *rig, uint16_t flag)
{
    rig->state = RDIP_RIG_BRAKE;
    rig->stop_flags = (uint16_t)(rig->stop_flags | flag);
    rig->rest = 0;
}

void rdip_rig_init(rdip_rig_t *rig, float theta_limit, float u_max, uint16_t watchdog_ms,
                   float brake_tau, float rest_rate, uint32_t rest_samples, uint32_t start_us)
{
    memset(rig, 0, sizeof *rig);
    rig->theta_limit = theta_limit;
    rig->u_max = u_max;
    rig->watchdog_us = (uint32_t)watchdog_ms * 1000u;
    rig->brake_tau = brake_tau;
    rig->rest_rate = rest_rate;
    rig->rest_samples = rest_samples;
    rig->last_valid_us = start_us;
    rig->state = RDIP_RIG_IDLE;
}

void rdip_rig_sent(rdip_rig_t *rig, uint32_t seq, uint32_t now_us)
{
    (void)now_us; /* the watchdog runs from the last valid command, not from sending */
    rig->last_sent = seq;
    rig->has_sent = 1;
}

void rdip_rig_bad_frame(rdip_rig_t *rig)
{
    rig->bad = 1;
    rig->bad_frames++;
}

int rdip_rig_receive(rdip_rig_t *rig, const rdip_command_t *cmd, uint32_t now_us)
{
    /* DISABLE is obeyed whenever it comes: switching the drive off is always safe, and a
     * host that answers late must still be able to end the run. */
    if (cmd->mode == RDIP_CMD_DISABLE && rig->has_sent) {
        rig->state = RDIP_RIG_DISABLED;
        return 1;
    }
    /* Otherwise only the answer to the last SAMPLE, once: a late or repeated command must not
     * keep a rig running whose host has fallen behind. */
    if (!rig->has_sent || cmd->seq != rig->last_sent ||
        (rig->has_answered && cmd->seq == rig->answered)) {
        rdip_rig_bad_frame(rig);
        return 0;
    }
    rig->answered = cmd->seq;
    rig->has_answered = 1;
    rig->last_valid_us = now_us;
    if (cmd->mode == RDIP_CMD_DISABLE) {
        rig->state = RDIP_RIG_DISABLED;
    } else if (latched(rig->state)) {
        /* a latched stop ends only with DISABLE */
    } else if (cmd->mode == RDIP_CMD_RUN) {
        rig->state = RDIP_RIG_RUN;
        /* Clipped in double: converting a finite binary64 beyond the float range is undefined
         * behaviour in C; within +-u_max it is a plain rounding. */
        rig->u_cmd = (float)clip_d(cmd->u, -(double)rig->u_max, (double)rig->u_max);
    } else if (cmd->mode == RDIP_CMD_HOLD) {
        rig->state = RDIP_RIG_HOLD;
    } else {
        latch(rig, 0);
    }
    return 1;
}

float rdip_rig_control(rdip_rig_t *rig, uint32_t now_us, float theta, float w, int has_seq,
                       uint32_t seq, uint16_t *status)
{
    unsigned st;
    float u = 0.0f;
    int missed = 0;
    (void)seq; /* whether the last SAMPLE was answered is known from last_sent */
    if (has_seq && rig->has_sent && !(rig->has_answered && rig->answered == rig->last_sent)) {
        missed = !latched(rig->state);
        rig->missed += (uint32_t)missed;
    }
    if (!latched(rig->state)) {
        /* Unsigned difference: right across a wrap of the clock; above 2^31 it is a clock
         * that went backwards (negative in Python), which never trips. */
        uint32_t since = now_us - rig->last_valid_us;
        if (since <= 0x7FFFFFFFu && since > rig->watchdog_us)
            latch(rig, RDIP_ST_WATCHDOG);
        else if ((theta < 0.0f ? -theta : theta) > rig->theta_limit)
            latch(rig, RDIP_ST_LIMIT);
    }
    st = rig->stop_flags;
    switch (rig->state) {
    case RDIP_RIG_RUN:
        u = rig->u_cmd;
        st |= RDIP_ST_DRIVE_ENABLED | RDIP_ST_RUNNING;
        break;
    case RDIP_RIG_IDLE:
    case RDIP_RIG_HOLD:
        u = brake(rig, w);
        st |= RDIP_ST_DRIVE_ENABLED | RDIP_ST_HOLDING;
        break;
    case RDIP_RIG_BRAKE:
        rig->rest = ((w < 0.0f ? -w : w) < rig->rest_rate) ? rig->rest + 1u : 0u;
        if (rig->rest < rig->rest_samples) {
            u = brake(rig, w);
            st |= RDIP_ST_DRIVE_ENABLED | RDIP_ST_BRAKING;
            break;
        }
        rig->state = RDIP_RIG_REST; /* rest_samples at rest: the drive goes off */
        /* fall through */
    case RDIP_RIG_REST:
        st |= RDIP_ST_AT_REST;
        break;
    default:
        st |= RDIP_ST_DISABLED;
        break;
    }
    if (missed) st |= RDIP_ST_MISSED;
    if (rig->bad) st |= RDIP_ST_BAD_FRAME;
    rig->bad = 0;
    *status = (uint16_t)st;
    return u;
}
