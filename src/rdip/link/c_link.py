"""ctypes binding of the rig side in C (rdip/link/c/rdip_link.c): build it with the machine's
compiler (rdip.core.cbuild, cached) and call it with the Python message dataclasses, so the
tests can hold the C to the Python reference frame for frame and sample for sample."""

from __future__ import annotations

import ctypes as C
import functools
from pathlib import Path

from rdip.core.cbuild import STRICT_C99, build_library
from rdip.feedback.supervisor import BRAKE_TAU, REST_RATE, REST_SAMPLES
from rdip.link import messages as m
from rdip.link.c_interface import CLASSES, ERROR_CODES, HEADER, STATES
from rdip.link.c_interface import ERRORS as C_ERRORS
from rdip.link.cobs import CobsError

_DIR = Path(__file__).parent / "c"
SOURCES = (_DIR / "rdip_link.c",)  # what a compiler is given
HEADERS = (_DIR / "rdip_link.h", HEADER)  # HEADER: generated (rdip.link.c_interface)
FILES = SOURCES + HEADERS  # what a firmware project copies

# rdip_unpack's negative results, as the FrameError cases of messages.decode_frame / unpack.
ERRORS = {ERROR_CODES[name]: what for name, (what, _) in C_ERRORS.items()}  # code -> what
E_COBS, E_SHORT, E_LONG, E_CRC, E_TYPE, E_LENGTH, E_NONFINITE, E_MODE = ERRORS

_u8, _u16, _u32, _f = C.c_uint8, C.c_uint16, C.c_uint32, C.c_float
_Hello, _RigInfo = CLASSES["rdip_hello_t"], CLASSES["rdip_rig_info_t"]
_Sample, _Command = CLASSES["rdip_sample_t"], CLASSES["rdip_command_t"]
_Body, _Message = CLASSES["rdip_message_body_t"], CLASSES["rdip_message_t"]
_Deframer, _Rig = CLASSES["rdip_deframer_t"], CLASSES["rdip_rig_t"]

_KINDS = {
    m.Hello: (_Hello, "rdip_pack_hello"),
    m.RigInfo: (_RigInfo, "rdip_pack_rig_info"),
    m.Sample: (_Sample, "rdip_pack_sample"),
    m.Command: (_Command, "rdip_pack_command"),
}


@functools.cache
def load(flags: tuple[str, ...] = STRICT_C99) -> C.CDLL:
    """The compiled library (built once per flags and cached on disk); BuildError when there
    is no C compiler or it rejects the sources."""
    lib = build_library(list(SOURCES), "rdip_link", flags)
    P, bp = C.POINTER, C.c_char_p
    sigs = {
        "rdip_crc16": (_u16, [bp, C.c_size_t]),
        "rdip_cobs_encode": (C.c_size_t, [bp, C.c_size_t, bp]),
        "rdip_cobs_decode": (C.c_int, [bp, C.c_size_t, bp]),
        "rdip_unpack": (C.c_int, [bp, C.c_size_t, P(_Message)]),
        "rdip_deframer_init": (None, [P(_Deframer), C.c_int]),
        "rdip_deframer_feed": (C.c_int, [P(_Deframer), _u8]),
        "rdip_judge_hello": (_u8, [P(_Hello), P(_RigInfo)]),
        "rdip_rig_init": (None, [P(_Rig), _f, _f, _u16, _f, _f, _u32, _u32]),
        "rdip_rig_sent": (None, [P(_Rig), _u32, _u32]),
        "rdip_rig_bad_frame": (None, [P(_Rig)]),
        "rdip_rig_receive": (C.c_int, [P(_Rig), P(_Command), _u32]),
        "rdip_rig_control": (_f, [P(_Rig), _u32, _f, _f, C.c_int, _u32, P(_u16)]),
    }
    for struct, name in _KINDS.values():
        sigs[name] = (C.c_size_t, [P(struct), bp])
    for name, (res, args) in sigs.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    return lib


def _to_c(msg: m.Message) -> C.Structure:
    struct, _ = _KINDS[type(msg)]
    s = struct()
    for name, ctype in struct._fields_:
        v = getattr(msg, name)
        setattr(s, name, ctype(*v) if isinstance(v, tuple) else v)
    return s


def _from_c(kind: int, body: _Body) -> m.Message:
    cls, s = {
        m.HELLO: (m.Hello, body.hello),
        m.RIG_INFO: (m.RigInfo, body.rig_info),
        m.SAMPLE: (m.Sample, body.sample),
        m.COMMAND: (m.Command, body.command),
    }[kind]
    fields = {}
    for name, _t in s._fields_:
        v = getattr(s, name)
        fields[name] = tuple(v) if isinstance(v, C.Array) else v
    return cls(**fields)


def c_pack(msg: m.Message) -> bytes:
    """The frame the C writes for `msg` (with its 0x00 delimiter). Fields are converted as
    ctypes does (integers modulo their width, limits rounded to float32) where Python's
    struct would raise on a value out of range."""
    _, fn = _KINDS[type(msg)]
    out = C.create_string_buffer(m.MAX_FRAME)
    n = getattr(load(), fn)(C.byref(_to_c(msg)), out)
    return out.raw[:n]


def c_unpack(frame: bytes) -> m.Message | int:
    """A frame without its delimiter -> the message the C decodes, or its E_* error code."""
    out = _Message()
    r = load().rdip_unpack(bytes(frame), len(frame), C.byref(out))
    return r if r < 0 else _from_c(r, out.body)


def c_crc16(data: bytes) -> int:
    return load().rdip_crc16(bytes(data), len(data))


def c_cobs_encode(data: bytes) -> bytes:
    out = C.create_string_buffer(len(data) + len(data) // 254 + 1)
    n = load().rdip_cobs_encode(bytes(data), len(data), out)
    return out.raw[:n]


def c_cobs_decode(enc: bytes) -> bytes:
    """CobsError when the C finds `enc` is no COBS encoding."""
    out = C.create_string_buffer(max(len(enc), 1))
    n = load().rdip_cobs_decode(bytes(enc), len(enc), out)
    if n < 0:
        raise CobsError(f"rdip_cobs_decode: {ERRORS.get(n, n)}")
    return out.raw[:n]


def c_judge_hello(hello: m.Hello, own: m.RigInfo) -> int:
    return load().rdip_judge_hello(C.byref(_to_c(hello)), C.byref(_to_c(own)))


class CDeframer:
    """The C deframer: `feed(data)` pushes the bytes one at a time, as a UART ISR would, and
    returns what completed: frames (bytes, no delimiter) and E_LONG for an overlong one."""

    def __init__(self, synced: bool = False):
        self._d = _Deframer()
        load().rdip_deframer_init(C.byref(self._d), int(synced))

    def feed(self, data: bytes) -> list[bytes | int]:
        feed, out = load().rdip_deframer_feed, []
        for b in data:
            r = feed(C.byref(self._d), b)
            if r:
                out.append(bytes(self._d.buf[:r]) if r > 0 else r)
        return out


class CRigSide:
    """rig_side.RigSide computed by the C (float arithmetic): the same constructor, methods
    and state names. Times are passed modulo 2^32 as the rig's microsecond clock wraps."""

    def __init__(
        self,
        theta_limit: float,
        u_max: float,
        watchdog_ms: int,
        brake_tau: float = BRAKE_TAU,
        rest_rate: float = REST_RATE,
        rest_samples: int = REST_SAMPLES,
        start_us: int = 0,
    ):
        if not 0 <= int(watchdog_ms) <= 0xFFFF:
            raise ValueError(f"watchdog_ms = {watchdog_ms}: the protocol carries a u16")
        self._lib, self._r, self._status = load(), _Rig(), _u16()
        self._lib.rdip_rig_init(
            C.byref(self._r),
            theta_limit,
            u_max,
            int(watchdog_ms),
            brake_tau,
            rest_rate,
            rest_samples,
            start_us & 0xFFFFFFFF,
        )

    def sent(self, seq: int, now_us: int) -> None:
        self._lib.rdip_rig_sent(C.byref(self._r), seq, now_us & 0xFFFFFFFF)

    def bad_frame(self) -> None:
        self._lib.rdip_rig_bad_frame(C.byref(self._r))

    def receive(self, cmd: m.Command, now_us: int) -> bool:
        c = _Command(cmd.seq, cmd.u, cmd.mode)
        return bool(self._lib.rdip_rig_receive(C.byref(self._r), C.byref(c), now_us & 0xFFFFFFFF))

    def control(self, now_us: int, theta: float, w: float, seq: int | None = None):
        """-> (u [rad/s^2], status), as RigSide.control (u is a float32 value)."""
        u = self._lib.rdip_rig_control(
            C.byref(self._r),
            now_us & 0xFFFFFFFF,
            theta,
            w,
            seq is not None,
            0 if seq is None else seq,
            C.byref(self._status),
        )
        return u, self._status.value

    @property
    def state(self) -> str:
        return STATES[self._r.state]

    @property
    def missed(self) -> int:
        return self._r.missed

    @property
    def bad_frames(self) -> int:
        return self._r.bad_frames

    @property
    def stop_flags(self) -> int:
        return self._r.stop_flags

    @property
    def u_cmd(self) -> float:
        return self._r.u_cmd

    @property
    def last_valid_us(self) -> int:
        """When the last valid command came, on the C's 32-bit clock [us]."""
        return self._r.last_valid_us

    @property
    def last_sent(self) -> int | None:
        return self._r.last_sent if self._r.has_sent else None

    @property
    def answered(self) -> int | None:
        return self._r.answered if self._r.has_answered else None

    @property
    def stop_reason(self) -> str | None:
        """A short cause (the C keeps no text): the rig's watchdog or limit, or the host."""
        if self._r.stop_flags & m.ST_WATCHDOG:
            return f"no valid command within the watchdog ({self._r.watchdog_us // 1000} ms)"
        if self._r.stop_flags & m.ST_LIMIT:
            return f"|theta| beyond {self._r.theta_limit:g} rad"
        return "the host commanded BRAKE" if self.state in ("brake", "rest") else None
