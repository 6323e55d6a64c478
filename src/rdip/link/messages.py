"""The wire protocol's messages and frames (docs/reference/protocol.md has the byte layouts).

A frame on the wire is COBS(payload || CRC-16(payload), little-endian) followed by one 0x00;
over UDP each datagram carries exactly one frame. Every integer and float is little-endian;
the arm command u and u_applied are IEEE-754 binary64 (so a lockstep run over the link
reproduces the simulation's commands exactly), the limits binary32. The first payload byte is
the message type:

    HELLO     0x01  host -> rig   protocol version and what the host expects (CPRs, period,
                                  limits, rig watchdog timeout)
    RIG_INFO  0x02  rig -> host   the rig's own values and its verdict on the HELLO
    SAMPLE    0x10  rig -> host   every sample: sequence number, rig time, encoder counts,
                                  the arm command applied over the last sample, status flags
    COMMAND   0x20  host -> rig   the answer to SAMPLE k: its sequence number, u, mode

The host answers SAMPLE k with COMMAND k; the rig applies it over its next sample period
[t_(k+1), t_(k+2)) -- the one-sample computation delay the controller compensates. This module
owns the formats: each payload's fields are declared once (WIRE), and the struct layouts here
and the C structs of rdip/link/c/rdip_link_types.h (rdip.link.c_interface) come from that
declaration; the C side (rdip/link/c/rdip_link.c) mirrors the frames byte for byte.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from rdip.core.cdecl import Field
from rdip.link.cobs import CobsError, cobs_decode, cobs_encode
from rdip.link.crc import crc16

PROTOCOL_VERSION = 1
MAX_PAYLOAD = 64  # bytes, the largest message with room to grow; longer frames are corrupt
MAX_FRAME = MAX_PAYLOAD + 2 + 2  # + CRC + COBS overhead (one code byte per 254), + delimiter

HELLO, RIG_INFO, SAMPLE, COMMAND = 0x01, 0x02, 0x10, 0x20

# COMMAND modes: what the rig does with the arm until the next command.
MODE_DISABLE, MODE_RUN, MODE_HOLD, MODE_BRAKE = 0, 1, 2, 3
MODE_NAMES = {MODE_DISABLE: "disable", MODE_RUN: "run", MODE_HOLD: "hold", MODE_BRAKE: "brake"}

# SAMPLE status flags (bits of a u16).
ST_DRIVE_ENABLED = 1 << 0  # the drive is powered and follows commands or the rig's brake
ST_RUNNING = 1 << 1  # the last sample applied a host RUN command
ST_HOLDING = 1 << 2  # the rig holds the arm at rest on its own (before RUN, or mode HOLD)
ST_BRAKING = 1 << 3  # a stop is latched: the rig brakes the arm to rest (mode BRAKE or watchdog)
ST_AT_REST = 1 << 4  # after a stop: the arm is at rest and the drive disabled
ST_WATCHDOG = 1 << 5  # the stop was the rig's watchdog (no valid command in time)
ST_LIMIT = 1 << 6  # the stop was the rig's own arm-angle limit
ST_MISSED = 1 << 7  # the command for the previous sample had not arrived in time
ST_BAD_FRAME = 1 << 8  # a corrupt or unexpected frame arrived since the last sample
ST_DISABLED = 1 << 9  # the host disabled the drive (mode DISABLE)
STATUS_NAMES = {
    ST_DRIVE_ENABLED: "drive enabled",
    ST_RUNNING: "running",
    ST_HOLDING: "holding",
    ST_BRAKING: "braking",
    ST_AT_REST: "at rest",
    ST_WATCHDOG: "watchdog",
    ST_LIMIT: "limit",
    ST_MISSED: "missed",
    ST_BAD_FRAME: "bad frame",
    ST_DISABLED: "disabled",
}

# RIG_INFO flags and verdict bits.
FLAG_LOCKSTEP = 1 << 0  # the rig waits for each command before the next sample (simulation)
FLAG_SIMULATED = 1 << 1  # a virtual rig, not hardware
BAD_VERSION, BAD_PERIOD, BAD_CPR, BAD_LIMITS = 1 << 0, 1 << 1, 1 << 2, 1 << 3
VERDICT_NAMES = {
    BAD_VERSION: "protocol version",
    BAD_PERIOD: "sample period",
    BAD_CPR: "encoder CPR",
    BAD_LIMITS: "limits",
}

# Each payload after its type byte, in wire order (little-endian, packed): the one declaration
# of the wire format. Names are the message classes' field names.
_LIMITS = (
    Field("version", "uint8_t"),
    Field("period_us", "uint32_t"),
    Field("cpr", "uint32_t", shape=(3,)),
    Field("theta_limit", "float"),
    Field("u_max", "float"),
    Field("watchdog_ms", "uint16_t"),
)
WIRE: dict[int, tuple[Field, ...]] = {
    HELLO: _LIMITS,
    RIG_INFO: (*_LIMITS, Field("flags", "uint8_t"), Field("verdict", "uint8_t")),
    SAMPLE: (
        Field("seq", "uint32_t"),
        Field("rig_time_us", "uint64_t"),
        Field("counts", "int32_t", shape=(3,)),
        Field("u_applied", "double"),
        Field("status", "uint16_t"),
    ),
    COMMAND: (Field("seq", "uint32_t"), Field("u", "double"), Field("mode", "uint8_t")),
}
_CODES = {"uint8_t": "B", "uint16_t": "H", "uint32_t": "I", "uint64_t": "Q", "int32_t": "i",
          "float": "f", "double": "d"}  # fmt: skip
LAYOUTS = {  # by type: the payload's struct, its type byte first
    kind: struct.Struct("<B" + "".join(f"{f.shape[0] if f.shape else ''}{_CODES[f.type]}"
                                       for f in fields))
    for kind, fields in WIRE.items()
}  # fmt: skip


class FrameError(ValueError):
    """A frame that is not a valid message: COBS, length, CRC, type or field."""


@dataclass(frozen=True)
class Hello:
    """host -> rig. period_us: the sample period [us]; cpr: counts per revolution of (theta,
    alpha, beta); theta_limit [rad]: |theta| at which the rig stops on its own; u_max
    [rad/s^2]: the largest arm command; watchdog_ms: the rig brakes when no valid command
    arrives for this long."""

    period_us: int
    cpr: tuple[int, int, int]
    theta_limit: float
    u_max: float
    watchdog_ms: int
    version: int = PROTOCOL_VERSION

    def pack(self) -> bytes:
        return _pack(HELLO, self)


@dataclass(frozen=True)
class RigInfo:
    """rig -> host: the rig's own values (as in `Hello`), its flags (FLAG_*) and its verdict on
    the host's HELLO (0 = accepted, else the BAD_* bits of what differs)."""

    period_us: int
    cpr: tuple[int, int, int]
    theta_limit: float
    u_max: float
    watchdog_ms: int
    flags: int = 0
    verdict: int = 0
    version: int = PROTOCOL_VERSION

    def pack(self) -> bytes:
        return _pack(RIG_INFO, self)

    @property
    def lockstep(self) -> bool:
        return bool(self.flags & FLAG_LOCKSTEP)


@dataclass(frozen=True)
class Sample:
    """rig -> host, every sample k: seq = k (u32, wraps), rig_time_us = k * period on the rig's
    clock, the three encoder counts (i32), u_applied [rad/s^2] the arm command the drive
    applied over the last sample, status (ST_* bits)."""

    seq: int
    rig_time_us: int
    counts: tuple[int, int, int]
    u_applied: float
    status: int

    def pack(self) -> bytes:
        return _pack(SAMPLE, self)


@dataclass(frozen=True)
class Command:
    """host -> rig, the answer to SAMPLE seq: u [rad/s^2] (binary64) and mode (MODE_*)."""

    seq: int
    u: float
    mode: int

    def pack(self) -> bytes:
        return _pack(COMMAND, self)


Message = Hello | RigInfo | Sample | Command


def encode_frame(payload: bytes) -> bytes:
    """payload -> the bytes on the wire: COBS(payload || CRC-16 LE) + b'\\x00'."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    return cobs_encode(payload + struct.pack("<H", crc16(payload))) + b"\x00"


def decode_frame(frame: bytes) -> bytes:
    """The bytes between two delimiters (without them) -> the payload; FrameError if not a
    valid frame."""
    if len(frame) > MAX_FRAME:
        raise FrameError(f"frame of {len(frame)} bytes (at most {MAX_FRAME})")
    try:
        raw = cobs_decode(frame)
    except CobsError as e:
        raise FrameError(str(e)) from None
    if len(raw) < 3:
        raise FrameError(f"frame of {len(raw)} decoded bytes is too short")
    payload, (crc,) = raw[:-2], struct.unpack("<H", raw[-2:])
    if crc16(payload) != crc:
        raise FrameError(f"CRC mismatch: frame says {crc:#06x}, payload has {crc16(payload):#06x}")
    return payload


def pack(msg: Message) -> bytes:
    """A message -> its frame on the wire."""
    return encode_frame(msg.pack())


def _finite(name: str, v: float) -> float:
    if not math.isfinite(v):
        raise FrameError(f"{name} is not finite ({v})")
    return v


def unpack(payload: bytes) -> Message:
    """A payload (from `decode_frame`) -> its message; FrameError on an unknown type, a wrong
    length or a field out of range."""
    kind = payload[0]
    if kind not in LAYOUTS:
        raise FrameError(f"unknown message type {kind:#04x}")
    layout = LAYOUTS[kind]
    if len(payload) != layout.size:
        raise FrameError(
            f"message type {kind:#04x} of {len(payload)} bytes (expected {layout.size})"
        )
    values = iter(layout.unpack(payload)[1:])
    fields = {
        f.name: tuple(next(values) for _ in range(f.shape[0])) if f.shape else next(values)
        for f in WIRE[kind]
    }
    if kind == COMMAND and fields["mode"] not in MODE_NAMES:  # checked first, as the C does
        raise FrameError(f"COMMAND mode {fields['mode']} (expected one of {sorted(MODE_NAMES)})")
    for f in WIRE[kind]:
        if f.type in ("float", "double"):
            _finite(f.name, fields[f.name])
    return _CLASSES[kind](**fields)


_CLASSES = {HELLO: Hello, RIG_INFO: RigInfo, SAMPLE: Sample, COMMAND: Command}


def _pack(kind: int, msg) -> bytes:
    values = []
    for f in WIRE[kind]:
        v = getattr(msg, f.name)
        values += list(v) if f.shape else [v]
    return LAYOUTS[kind].pack(kind, *values)


def status_text(status: int) -> str:
    """The status flags as words, e.g. 'drive enabled, running'."""
    return ", ".join(name for bit, name in STATUS_NAMES.items() if status & bit) or "none"


def verdict_text(verdict: int) -> str:
    return ", ".join(name for bit, name in VERDICT_NAMES.items() if verdict & bit)


def judge_hello(hello: Hello, own: RigInfo) -> int:
    """The rig's verdict on a HELLO against its own values: 0, or the BAD_* bits of what is
    refused. Version, period and CPRs must be equal; the limits the host asks for must lie
    within the rig's (compared as the float32 values they travel as)."""
    bad = 0
    if hello.version != own.version:
        bad |= BAD_VERSION
    if hello.period_us != own.period_us:
        bad |= BAD_PERIOD
    if tuple(hello.cpr) != tuple(own.cpr):
        bad |= BAD_CPR
    if _f32(hello.theta_limit) > _f32(own.theta_limit) or _f32(hello.u_max) > _f32(own.u_max):
        bad |= BAD_LIMITS
    return bad


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]
