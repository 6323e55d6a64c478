"""The C interface of the link's rig side (rdip/link/c/rdip_link.{h,c}), declared once: the
protocol's constants (their values from rdip.link.messages), the C API's error codes and
states, and the structs the binding rdip.link.c_link passes to the C (messages, deframer, rig
state). c/rdip_link_types.h is generated from it (checked in: `python -m
rdip.export.c_headers --write`; tests/test_c_interface.py fails while it is not current), and
so are the ctypes classes (CLASSES, by C name).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

from rdip.core.cdecl import (
    Bit,
    Field,
    Hex,
    Struct,
    Text,
    Uint,
    c_defines,
    c_struct,
    ctypes_structs,
    generated_header,
)
from rdip.link import messages as m

GENERATOR = __name__
HEADER = Path(__file__).parent / "c" / "rdip_link_types.h"
STATES = ("idle", "run", "hold", "brake", "rest", "disabled")  # rdip_rig_t.state: RDIP_RIG_IDLE, ...
# rdip_unpack's negative results (RDIP_E_*: -1, -2, ...), one per FrameError case of
# messages.decode_frame and messages.unpack, in the order Python checks them: (what the
# binding calls it, what the header says).
ERRORS = {
    "cobs": ("bad COBS", "a 0x00 inside, or a code running past the end"),
    "short": ("too short", "fewer than 3 decoded bytes"),
    "long": ("too long", "more than RDIP_MAX_FRAME bytes"),
    "crc": ("CRC mismatch", "CRC mismatch"),
    "type": ("unknown type", "unknown message type"),
    "length": ("wrong length", "wrong payload length for its type"),
    "nonfinite": ("non-finite float", "a float field is inf or NaN"),
    "mode": ("bad mode", "a COMMAND mode outside RDIP_CMD_*"),
}
ERROR_CODES = {name: -1 - i for i, name in enumerate(ERRORS)}

_STATUS = ("DRIVE_ENABLED", "RUNNING", "HOLDING", "BRAKING", "AT_REST", "WATCHDOG", "LIMIT",
           "MISSED", "BAD_FRAME", "DISABLED")  # fmt: skip
DEFINES = (
    Uint("RDIP_PROTOCOL_VERSION", m.PROTOCOL_VERSION),
    Uint("RDIP_MAX_PAYLOAD", m.MAX_PAYLOAD, "bytes"),
    Uint("RDIP_MAX_FRAME", m.MAX_FRAME, "messages.MAX_FRAME: payload + CRC + COBS overhead + "
         "delimiter. Frames given to rdip_unpack (without the delimiter) longer than this are "
         "rejected, exactly as in Python."),
    "Message types (the first payload byte) and payload sizes [bytes].",
    *(Hex(f"RDIP_{n}", getattr(m, n)) for n in ("HELLO", "RIG_INFO", "SAMPLE", "COMMAND")),
    *(Uint(f"RDIP_{n}_SIZE", m.LAYOUTS[getattr(m, n)].size) for n in ("HELLO", "RIG_INFO", "SAMPLE", "COMMAND")),
    "COMMAND modes (the exported controller's own modes are RDIP_MODE_*).",
    *(Uint(f"RDIP_CMD_{n}", getattr(m, f"MODE_{n}")) for n in ("DISABLE", "RUN", "HOLD", "BRAKE")),
    "SAMPLE status bits (messages.ST_*).",
    *(Bit(f"RDIP_ST_{n}", getattr(m, f"ST_{n}")) for n in _STATUS),
    "RIG_INFO flags and verdict bits.",
    Bit("RDIP_FLAG_LOCKSTEP", m.FLAG_LOCKSTEP),
    Bit("RDIP_FLAG_SIMULATED", m.FLAG_SIMULATED),
    *(Bit(f"RDIP_{n}", getattr(m, n)) for n in ("BAD_VERSION", "BAD_PERIOD", "BAD_CPR", "BAD_LIMITS")),
    "Errors of rdip_unpack / rdip_cobs_decode / rdip_deframer_feed: one per FrameError case of "
    "messages.decode_frame and messages.unpack, in the order Python checks them.",
    *(Text(f"RDIP_E_{n.upper()}", f"({ERROR_CODES[n]})", doc) for n, (_, doc) in ERRORS.items()),
)  # fmt: skip

# The messages' structs: their fields as rdip.link.messages.WIRE declares them (the payload
# after its type byte).
HELLO = Struct("rdip_hello_t", "host -> rig. period_us [us]; cpr: counts per revolution of "
               "(theta, alpha, beta); theta_limit [rad]; u_max [rad/s^2]; watchdog_ms [ms].",
               m.WIRE[m.HELLO])  # fmt: skip
RIG_INFO = Struct("rdip_rig_info_t", "rig -> host: the rig's own values, RDIP_FLAG_* and its "
                  "verdict (RDIP_BAD_* bits, 0 = ok).", m.WIRE[m.RIG_INFO])  # fmt: skip
SAMPLE = Struct("rdip_sample_t", "rig -> host every sample: seq = k (wraps), rig_time_us, "
                "encoder counts, u_applied [rad/s^2] (binary64 on the wire), status (RDIP_ST_* "
                "bits).", m.WIRE[m.SAMPLE])  # fmt: skip
COMMAND = Struct("rdip_command_t", "host -> rig, the answer to SAMPLE seq: u [rad/s^2] "
                 "(binary64), mode (RDIP_CMD_*).", m.WIRE[m.COMMAND])  # fmt: skip
BODY = Struct("rdip_message_body_t", "One decoded message's fields (rdip_message_t.type says "
              "which).", (
    Field("hello", "rdip_hello_t"),
    Field("rig_info", "rdip_rig_info_t"),
    Field("sample", "rdip_sample_t"),
    Field("command", "rdip_command_t"),
), union=True)  # fmt: skip
MESSAGE = Struct("rdip_message_t", "", (
    Field("type", "uint8_t", "RDIP_HELLO, ... : which member of body is valid"),
    Field("body", "rdip_message_body_t"),
))  # fmt: skip
DEFRAMER = Struct("rdip_deframer_t", "Splits a byte stream at 0x00 delimiters, as "
                  "transport._Deframer fed byte by byte.", (
    Field("buf", "uint8_t", "the frame's first bytes (all of any frame worth decoding)",
          ("RDIP_MAX_FRAME",)),
    Field("count", "uint16_t", "bytes since the last delimiter"),
    Field("synced", "uint8_t", "a delimiter has been seen: frame starts are known"),
))  # fmt: skip
RIG = Struct("rdip_rig_t", "The rig state machine (rig_side.RigSide); fields are read-only to "
             "callers.", (
    Field("theta_limit", "float", "rad"),
    Field("u_max", "float", "rad/s^2"),
    Field("brake_tau", "float", "s"),
    Field("rest_rate", "float", "rad/s"),
    Field("u_cmd", "float", "the last valid RUN command, clipped [rad/s^2]"),
    Field("watchdog_us", "uint32_t"),
    Field("rest_samples", "uint32_t"),
    Field("last_valid_us", "uint32_t", "when the last valid command arrived"),
    Field("last_sent", "uint32_t", "seq of the last SAMPLE sent (if has_sent)"),
    Field("answered", "uint32_t", "seq of the last valid command (if has_answered)"),
    Field("rest", "uint32_t", "consecutive braking samples with |w| < rest_rate"),
    Field("missed", "uint32_t", "samples whose command had not arrived in time"),
    Field("bad_frames", "uint32_t"),
    Field("stop_flags", "uint16_t", "RDIP_ST_WATCHDOG / RDIP_ST_LIMIT once the rig latched a "
          "stop"),
    Field("state", "uint8_t", "RDIP_RIG_IDLE, ..."),
    Field("has_sent", "uint8_t"),
    Field("has_answered", "uint8_t"),
    Field("bad", "uint8_t", "a bad frame since the last sample"),
))  # fmt: skip
STRUCTS = (HELLO, RIG_INFO, SAMPLE, COMMAND, BODY, MESSAGE, DEFRAMER, RIG)
# The link has no floating type of its own (float and double are spelled out).
CLASSES = ctypes_structs(STRUCTS, ctypes.c_float, {"RDIP_MAX_FRAME": m.MAX_FRAME})


def header() -> str:
    """c/rdip_link_types.h."""
    states = ", ".join(f"RDIP_RIG_{s.upper()}" for s in STATES)
    body = "\n\n".join(
        [
            c_defines(DEFINES, "float"),
            *(c_struct(s, "float") for s in STRUCTS[:-1]),
            f"/* The rig's states (rdip_rig_t.state). */\nenum {{ {states} }};",
            c_struct(RIG, "float"),
        ]
    )
    doc = (
        "The link's constants and structs (rdip_link.h says how to use them), as "
        f"{GENERATOR} declares them for C and for the ctypes binding rdip.link.c_link. "
        "rdip_link.h includes it."
    )
    return generated_header(HEADER.name, GENERATOR, doc, f"#include <stdint.h>\n\n{body}")


def generated() -> dict[Path, str]:
    """The checked-in header made from this description: path -> text."""
    return {HEADER: header()}
