/* rdip_link: the rig side of the rdip wire protocol in portable C99, for a microcontroller.
 *
 * Mirrors the Python reference frame for frame and sample for sample (rdip/link/cobs.py,
 * crc.py, messages.py, rig_side.py; tests/test_link_c.py holds it to them). Needs only the
 * C99 headers <stdint.h>, <stddef.h>, <limits.h>, <float.h> and memcpy/memset: no malloc, no
 * libm, no mutable globals, so any number of links and rigs can live side by side.
 * Multi-byte fields are packed byte by byte, little-endian, so the code is endian-neutral.
 * The limits travel as IEEE-754 binary32 (float), the arm command u and u_applied as binary64
 * (double, so that a lockstep run over the link reproduces a simulation bit for bit), each
 * copied through a uint32_t / uint64_t. The build stops on a target whose double is not
 * binary64 (e.g. avr-gcc's default 32-bit double: use -mdouble=64); C99 itself asks for more
 * than 32 bits (DBL_DIG >= 10).
 *
 * A frame on the wire is COBS(payload || CRC-16/CCITT-FALSE(payload), LE) followed by 0x00.
 *
 * Use on the rig, once per period of a 1 kHz timer interrupt (or a loop paced by it):
 *   1. read the three encoders: counts, theta [rad] and the arm rate w [rad/s];
 *   2. u = rdip_rig_control(&rig, now_us, theta, w, 1, seq, &status): the arm acceleration
 *      [rad/s^2] to apply over the period now starting, and the status of SAMPLE seq;
 *   3. send SAMPLE {seq, rig_time_us, counts, u_applied = the u applied over the period that
 *      just ended, status} (rdip_pack_sample into a buffer for the UART/DMA), then
 *      rdip_rig_sent(&rig, seq, now_us) and seq++;
 *   4. feed every received byte to rdip_deframer_feed; when it returns a frame length, call
 *      rdip_unpack on d.buf, and for a COMMAND rdip_rig_receive(&rig, &msg.body.command,
 *      now_us); a negative result from either (or an unexpected message type) goes to
 *      rdip_rig_bad_frame(&rig), which flags the next SAMPLE. A HELLO is answered with the
 *      rig's RIG_INFO, its verdict = rdip_judge_hello(&msg.body.hello, &own).
 * The rdip_rig_* calls are not reentrant: make them from one context (e.g. drain a UART ring
 * buffer filled by the receive ISR inside the 1 kHz handler), or mask the other interrupt.
 * The frame in d.buf is valid until the next byte is fed: unpack it before feeding more.
 *
 * The command is an arm acceleration. A drive that takes velocity setpoints (a servo
 * amplifier in velocity mode, a stepper's step rate) integrates it: v_cmd += u * dt every
 * period, with v_cmd reset to the measured arm rate w when the drive is enabled (status gains
 * RDIP_ST_DRIVE_ENABLED), so that enabling does not jerk the arm; while RDIP_ST_DRIVE_ENABLED
 * is clear the drive is off.
 *
 * The rig's law (clip of the command, the brake u = -clip(w / tau, +-u_max)) runs in float
 * (binary32), as on a microcontroller's single-precision FPU; only the clip of the received
 * command compares in double (a finite binary64 beyond the float range must not be converted
 * unclipped). The Python reference computes in double, so the two agree to float precision
 * (about 1e-7 relative): the tests compare u to 1e-6, and decisions (limit, rest) agree except
 * for inputs within a float ulp of a threshold.
 */
#ifndef RDIP_LINK_H
#define RDIP_LINK_H

#include <stddef.h>
#include <stdint.h>

/* The protocol's constants (RDIP_HELLO, RDIP_ST_*, ...), the error codes RDIP_E_*, the
 * messages' structs, the deframer and the rig state rdip_rig_t: generated from their one
 * description, rdip.link.c_interface, which the Python binding reads too. */
#include "rdip_link_types.h"

uint16_t rdip_crc16(const uint8_t *data, size_t n);

/* out: room for n + n / 254 + 1 bytes. Returns the encoded length (no delimiter added). */
size_t rdip_cobs_encode(const uint8_t *in, size_t n, uint8_t *out);
/* out: room for n bytes (decoding never lengthens). The decoded length, or RDIP_E_COBS
 * (RDIP_E_LONG past INT_MAX bytes). */
int rdip_cobs_decode(const uint8_t *in, size_t n, uint8_t *out);

/* A complete frame (COBS, CRC, 0x00) into out (room for RDIP_MAX_FRAME); returns its length. */
size_t rdip_pack_hello(const rdip_hello_t *msg, uint8_t *out);
size_t rdip_pack_rig_info(const rdip_rig_info_t *msg, uint8_t *out);
size_t rdip_pack_sample(const rdip_sample_t *msg, uint8_t *out);
size_t rdip_pack_command(const rdip_command_t *msg, uint8_t *out);

/* A frame without its delimiter -> *out; returns the message type or an RDIP_E_* code (then
 * *out is unspecified). Uses ~70 bytes of stack. */
int rdip_unpack(const uint8_t *frame, size_t n, rdip_message_t *out);

/* synced = 0 when the stream may start mid-frame (the bytes before the first 0x00 are
 * dropped), 1 on a fresh stream. */
void rdip_deframer_init(rdip_deframer_t *d, int synced);
/* One received byte -> 0 (no frame yet), a frame length > 0 (the frame is in d->buf), or
 * RDIP_E_LONG when a frame too long to hold has ended (count it as a bad frame). */
int rdip_deframer_feed(rdip_deframer_t *d, uint8_t byte);

/* The rig's verdict on a HELLO: 0, or the RDIP_BAD_* bits of what it refuses. */
uint8_t rdip_judge_hello(const rdip_hello_t *hello, const rdip_rig_info_t *own);

/* theta_limit [rad], u_max [rad/s^2], watchdog_ms, brake_tau [s], rest_rate [rad/s] and
 * rest_samples as RigSide's; start_us: the clock now (the watchdog runs from it until the
 * first valid command). */
void rdip_rig_init(rdip_rig_t *rig, float theta_limit, float u_max, uint16_t watchdog_ms,
                   float brake_tau, float rest_rate, uint32_t rest_samples, uint32_t start_us);
/* A SAMPLE with this seq has just been sent. */
void rdip_rig_sent(rdip_rig_t *rig, uint32_t seq, uint32_t now_us);
/* A frame that was corrupt, unexpected or not a valid COMMAND. */
void rdip_rig_bad_frame(rdip_rig_t *rig);
/* A decoded COMMAND; 1 if valid (answers the last SAMPLE sent, once), else 0. */
int rdip_rig_receive(rdip_rig_t *rig, const rdip_command_t *cmd, uint32_t now_us);
/* Once per sample: the arm command [rad/s^2] for the next period, *status for the next
 * SAMPLE. now_us: a free-running microsecond clock (wraps; intervals up to 35 min are
 * handled as Python's unbounded ints); theta [rad], w [rad/s]: the arm's angle and rate;
 * has_seq: a SAMPLE is about to be sent (seq is its number), so a missing answer to the
 * previous one counts as missed. */
float rdip_rig_control(rdip_rig_t *rig, uint32_t now_us, float theta, float w, int has_seq,
                       uint32_t seq, uint16_t *status);

#endif
