"""The rig side in C (rdip/link/c/rdip_link.c, through rdip.link.c_link) against the Python
reference: it builds as strict C99 and for a small target, packs the same frame bytes, decodes
Python's frames to the same fields, accepts and refuses the same corrupt frames for the same
reason, deframes a byte stream as transport._Deframer does, judges HELLOs alike, and runs the
rig state machine sample for sample as rig_side.RigSide (u to float precision)."""

from __future__ import annotations

import math
import random
import shutil
import struct
import subprocess

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from rdip.core import cbuild
from rdip.link import c_link as cl
from rdip.link import messages as m
from rdip.link.cobs import CobsError, cobs_decode, cobs_encode
from rdip.link.crc import crc16
from rdip.link.rig_side import RigSide
from rdip.link.transport import _Deframer

if cbuild.compiler() is None:
    pytest.skip("no C compiler (set CC or install cc)", allow_module_level=True)

SETTINGS = settings(max_examples=200, deadline=None, derandomize=True)
SMALL_TARGET = (
    *("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-DNDEBUG", "-Os"),
    *("-Wconversion", "-Wshadow", "-Wdouble-promotion", "-Wstrict-prototypes"),
)


@pytest.fixture(scope="module", autouse=True)
def lib():
    return cl.load()  # a compiler that rejects the sources is a failure, not a skip


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def test_builds_for_a_small_target(tmp_path):
    small = cl.load(SMALL_TARGET)
    assert small.rdip_crc16(b"123456789", 9) == 0x29B1
    frame = m.pack(m.Command(7, -1.25, m.MODE_HOLD))[:-1]
    assert small.rdip_unpack(frame, len(frame), cl.C.byref(cl._Message())) == m.COMMAND
    nm = shutil.which("nm")
    if nm is None:
        return
    obj = tmp_path / "rdip_link.o"
    cmd = [cbuild.compiler(), *SMALL_TARGET, "-c", str(cl.SOURCES[0]), "-o", str(obj)]
    subprocess.run(cmd, check=True, capture_output=True)
    undefined = subprocess.run([nm, "-u", str(obj)], check=True, capture_output=True, text=True)
    names = {line.split()[-1].lstrip("_") for line in undefined.stdout.splitlines() if line}
    assert names <= {"memcpy", "memset"}  # no libm, no malloc, no stdio


_runs = st.builds(
    lambda n, b: bytes([b]) * n, st.sampled_from([253, 254, 255, 509]), st.integers(1, 255)
)
_data = st.lists(st.one_of(st.binary(max_size=40), _runs, st.just(b"\x00")), max_size=5).map(
    b"".join
)


@SETTINGS
@given(_data, st.binary(max_size=80))
def test_crc_and_cobs_agree(data, junk):
    assert cl.c_crc16(data) == crc16(data)
    enc = cobs_encode(data)
    assert cl.c_cobs_encode(data) == enc and cl.c_cobs_decode(enc) == data
    try:
        expected = cobs_decode(junk)
    except CobsError:
        with pytest.raises(CobsError):
            cl.c_cobs_decode(junk)
    else:
        assert cl.c_cobs_decode(junk) == expected


_u32 = st.one_of(st.sampled_from([0, 1, 2**31, 2**32 - 1]), st.integers(0, 2**32 - 1))
_i32 = st.one_of(st.sampled_from([0, -1, -(2**31), 2**31 - 1]), st.integers(-(2**31), 2**31 - 1))
_limit = st.one_of(  # travels as binary32: any double in its range (rounded alike) or a float32
    st.floats(width=32, allow_nan=False, allow_infinity=False),
    st.floats(min_value=-3.4e38, max_value=3.4e38),
    st.sampled_from([0.0, -0.0, 0.1, 3.4028234663852886e38, 1e-45]),
)
_u = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, -0.0, 1.7976931348623157e308, -5e-324, 0.1, 1e300]),
)
_info = dict(
    period_us=_u32,
    cpr=st.tuples(_u32, _u32, _u32),
    theta_limit=_limit,
    u_max=_limit,
    watchdog_ms=st.integers(0, 0xFFFF),
    version=st.integers(0, 255),
)
_counts = st.tuples(_i32, _i32, _i32)
_time = st.one_of(st.sampled_from([0, 2**64 - 1]), st.integers(0, 2**64 - 1))
_modes = st.sampled_from(sorted(m.MODE_NAMES))
_message = st.one_of(
    st.builds(m.Hello, **_info),
    st.builds(m.RigInfo, flags=st.integers(0, 255), verdict=st.integers(0, 255), **_info),
    st.builds(m.Sample, _u32, _time, _counts, _u, st.integers(0, 0xFFFF)),
    st.builds(m.Command, _u32, _u, _modes),
)


@settings(max_examples=600, deadline=None, derandomize=True)
@given(_message)
@example(m.Sample(2**32 - 1, 2**64 - 1, (-(2**31), -1, 2**31 - 1), -0.0, 0xFFFF))
@example(m.Command(0, -0.0, m.MODE_DISABLE))
@example(m.Hello(2**32 - 1, (0, 0, 2**32 - 1), -0.0, 3.4028234663852886e38, 0xFFFF, 255))
def test_c_packs_and_unpacks_the_python_frames(msg):
    frame = m.pack(msg)
    assert cl.c_pack(msg) == frame
    py = m.unpack(m.decode_frame(frame[:-1]))
    c = cl.c_unpack(frame[:-1])
    assert c == py and m.pack(c) == frame  # the same fields, bit for bit (signed zeros too)


def _random_message(rng: random.Random) -> m.Message:
    f32 = lambda: _f32(rng.uniform(-1e3, 1e3))  # noqa: E731
    cpr = tuple(rng.getrandbits(32) for _ in range(3))
    return rng.choice(
        [
            m.Hello(rng.getrandbits(32), cpr, f32(), f32(), rng.getrandbits(16)),
            m.RigInfo(rng.getrandbits(32), cpr, f32(), f32(), 50, rng.getrandbits(8), 0),
            m.Sample(rng.getrandbits(32), rng.getrandbits(64), (-3, 0, 7), rng.gauss(0, 50), 3),
            m.Command(rng.getrandbits(32), rng.gauss(0, 50), rng.randrange(4)),
        ]
    )


_FLOATS = {m.HELLO: (18, 22), m.RIG_INFO: (18, 22), m.SAMPLE: (25,), m.COMMAND: (5,)}


def _mutant(rng: random.Random) -> bytes:
    """A frame (no delimiter) that is wrong in one way: flipped bits, cut, random bytes, or
    valid COBS and CRC around a payload with a bad type, length, float or mode."""
    msg = _random_message(rng)
    frame, p = bytearray(m.pack(msg)[:-1]), bytearray(msg.pack())
    kind = rng.randrange(8)
    if kind == 0:
        for _ in range(rng.randint(1, 3)):
            i = rng.randrange(len(frame) * 8)
            frame[i // 8] ^= 1 << (i % 8)
        return bytes(frame)
    if kind == 1:
        return bytes(frame[: rng.randrange(len(frame))])
    if kind == 2:
        return rng.randbytes(rng.randint(0, 80))
    if kind == 3:
        return bytes(rng.randint(1, 255) for _ in range(rng.randint(0, 75)))
    if kind == 4:
        p[0] = rng.choice([rng.randrange(256), m.HELLO, m.RIG_INFO, m.SAMPLE, m.COMMAND])
    elif kind == 5:
        n = rng.randint(0, m.MAX_PAYLOAD + 2)
        p = (p + rng.randbytes(80))[:n]
    elif kind == 6:
        at = rng.choice(_FLOATS[p[0]])
        size = 4 if p[0] in (m.HELLO, m.RIG_INFO) else 8
        mant = 23 if size == 4 else 52  # all exponent bits set: inf (mantissa 0) or NaN
        bits = ((1 << (8 * size - 1 - mant)) - 1) << mant | rng.choice(
            [0, 1, rng.getrandbits(mant)]
        )
        bits |= rng.getrandbits(1) << (8 * size - 1)
        p[at : at + size] = bits.to_bytes(size, "little")
        if p[0] == m.COMMAND and rng.random() < 0.5:
            p[13] = rng.randrange(4, 256)
    elif p[0] == m.COMMAND:
        p[13] = rng.randrange(256)
    return cobs_encode(bytes(p) + struct.pack("<H", crc16(bytes(p))))


_CODES = [
    ("at most", cl.E_LONG),
    ("COBS", cl.E_COBS),
    ("too short", cl.E_SHORT),
    ("CRC mismatch", cl.E_CRC),
    ("unknown message type", cl.E_TYPE),
    ("COMMAND mode", cl.E_MODE),
    ("not finite", cl.E_NONFINITE),
    ("bytes (expected", cl.E_LENGTH),
]


def _python(frame: bytes) -> m.Message | int:
    """Python's verdict on a frame: the message, or the C error code of its FrameError."""
    try:
        return m.unpack(m.decode_frame(frame))
    except m.FrameError as e:
        return next(code for text, code in _CODES if text in str(e))


def test_corrupt_frames_agree():
    rng, seen = random.Random(20240611), set()
    for _ in range(4000):
        frame = _mutant(rng)
        py, c = _python(frame), cl.c_unpack(frame)
        assert c == py, frame.hex()
        if isinstance(py, int):
            seen.add(py)
        else:
            seen.add("accepted")
            assert m.pack(c) == m.pack(py)
    assert seen == {*cl.ERRORS, "accepted"}  # every refusal was exercised


def test_judge_hello_agrees():
    rng = random.Random(5)
    for _ in range(500):
        own = m.RigInfo(1000, (4096, 2048, 2048), rng.uniform(0, 3), rng.uniform(0, 80), 50)

        def near(v):
            return rng.choice(
                [v, _f32(v), v * (1 + rng.uniform(-1e-7, 1e-7)), v * rng.uniform(0.5, 2)]
            )

        hello = m.Hello(
            rng.choice([1000, 500]),
            rng.choice([(4096, 2048, 2048), (4096, 2048, 1024)]),
            near(own.theta_limit),
            near(own.u_max),
            50,
            version=rng.choice([m.PROTOCOL_VERSION, 2]),
        )
        assert cl.c_judge_hello(hello, own) == m.judge_hello(hello, own)


def _stream(rng: random.Random, long_runs: bool) -> bytes:
    parts = []
    for _ in range(40):
        r = rng.random()
        if r < 0.5:
            parts.append(m.pack(_random_message(rng)))
        elif r < 0.65:
            parts.append(rng.randbytes(rng.randint(0, 40)))  # zeros in it: short bad frames
        elif r < 0.8:  # no zero: merges with what follows (runs past 4 frames are dropped)
            n = rng.randint(1, 600 if long_runs else 4 * m.MAX_FRAME - 40)
            parts.append(bytes(rng.randint(1, 255) for _ in range(n)))
        elif r < 0.9:
            parts.append(b"\x00" * rng.randint(1, 3))
        else:
            parts.append(m.pack(_random_message(rng))[: rng.randint(1, 20)])  # cut short
    return b"".join(parts)


@pytest.mark.parametrize("synced", [False, True])
def test_deframer_agrees(synced):
    rng, good, chunks = random.Random(int(synced)), 0, 0
    for trial in range(30):
        stream = _stream(rng, long_runs=trial % 2 == 0)
        py = _Deframer()
        py._synced = synced
        for b in stream:  # one byte at a time, as a UART ISR
            py.feed(bytes([b]))
        expected = [f if len(f) <= m.MAX_FRAME else cl.E_LONG for f in py.frames]
        got = cl.CDeframer(synced).feed(stream)
        assert got == expected
        good += sum(isinstance(f, bytes) and not isinstance(_python(f), int) for f in got)
        if max(map(len, stream.split(b"\x00"))) <= 4 * m.MAX_FRAME:
            # no run of more than 4 frames without a delimiter: Python's chunking is moot
            chunks += 1
            chunked, i = _Deframer(), 0
            chunked._synced = synced
            while i < len(stream):
                n = rng.randint(1, 64)
                chunked.feed(stream[i : i + n])
                i += n
            assert [f if len(f) <= m.MAX_FRAME else cl.E_LONG for f in chunked.frames] == got
    assert good > 250 and chunks > 5  # whole frames came through, and the check ran


# ---- the rig state machine, sample for sample ----

RIG = dict(
    theta_limit=50.0, u_max=45.0, watchdog_ms=20, brake_tau=0.02, rest_rate=0.05, rest_samples=20
)
BAD = "bad frame"
DT_US, LATENCY_US = 1000, 300


def _lockstep(script, n, rig=RIG, w0=0.0, start_us=0, seq0=0, no_seq=frozenset()):
    """Both rigs sample for sample on one simulated arm (w' = u, the Python rig's u): at t_k,
    control -> SAMPLE seq -> the host's replies script(k, seq, status) (Commands or BAD) at
    t_k + latency. -> the (state, status) trace."""
    py, c = RigSide(**rig, start_us=start_us), cl.CRigSide(**rig, start_us=start_us)
    theta, w, trace = 0.0, w0, []
    for k in range(n):
        t, seq = start_us + k * DT_US, (seq0 + k) % 2**32
        th, ww, s = _f32(theta), _f32(w), None if k in no_seq else seq
        up, sp = py.control(t, th, ww, seq=s)
        uc, sc = c.control(t, th, ww, seq=s)
        assert (c.state, sc) == (py.state, sp), f"sample {k}: {m.status_text(sc)}"
        assert uc == pytest.approx(up, rel=1e-6, abs=1e-6), f"sample {k}"
        trace.append((py.state, sp))
        py.sent(seq, t)
        c.sent(seq, t)
        for reply in script(k, seq, sp):
            if reply == BAD:
                py.bad_frame()
                c.bad_frame()
            else:
                assert c.receive(reply, t + LATENCY_US) == py.receive(reply, t + LATENCY_US)
        got = (c.state, c.missed, c.bad_frames, c.stop_flags, c.answered, c.last_sent)
        assert got == (py.state, py.missed, py.bad_frames, py.stop_flags, py.answered, py.last_sent)
        assert c.u_cmd == pytest.approx(py.u_cmd, rel=1e-6, abs=1e-6)
        theta, w = theta + w * DT_US * 1e-6, w + up * DT_US * 1e-6
    return trace


def _bits(trace) -> int:
    out = 0
    for _, status in trace:
        out |= status
    return out


def _states(trace) -> set[str]:
    return {state for state, _ in trace}


def _run(u):
    return lambda k, seq, status: [m.Command(seq, u(k), m.MODE_RUN)]


def test_rig_run():
    trace = _lockstep(_run(lambda k: 60 * math.sin(k / 7)), 300)
    assert _states(trace) == {"idle", "run"} and _bits(trace) & m.ST_RUNNING


def test_rig_run_across_clock_and_seq_wraps():
    trace = _lockstep(
        _run(lambda k: 1e300 if k % 3 else -7.5), 120, start_us=2**32 - 37_000, seq0=2**32 - 50
    )
    assert _states(trace) == {"idle", "run"}


def test_rig_watchdog_trip_and_brake_to_rest():
    script = lambda k, seq, st: [m.Command(seq, 20.0, m.MODE_RUN)] if k < 50 else []  # noqa: E731
    trace = _lockstep(script, 250)
    assert {"run", "brake", "rest"} <= _states(trace) and _bits(trace) & m.ST_WATCHDOG


def test_rig_idle_watchdog():
    trace = _lockstep(lambda k, seq, st: [], 60, w0=0.5)
    assert trace[20][0] == "idle" and trace[21][0] == "brake" and _bits(trace) & m.ST_WATCHDOG


def test_rig_brake_to_rest_then_disable():
    def script(k, seq, status):
        return (
            [m.Command(seq, 0.0, m.MODE_BRAKE if k == 0 else m.MODE_DISABLE)]
            if k in (0, 250)
            else []
        )

    trace = _lockstep(script, 260, w0=3.0)
    assert _states(trace) == {"idle", "brake", "rest", "disabled"}


def test_rig_limit():
    def script(k, seq, status):
        return [m.Command(seq, 30.0, m.MODE_DISABLE if k == 390 else m.MODE_RUN)]

    trace = _lockstep(script, 400, rig={**RIG, "theta_limit": 0.5})
    assert {"run", "brake", "rest", "disabled"} <= _states(trace) and _bits(trace) & m.ST_LIMIT


def test_rig_disable_is_final():
    def script(k, seq, status):
        return [m.Command(seq, 5.0, m.MODE_DISABLE if k == 30 else m.MODE_RUN)]

    trace = _lockstep(script, 60)
    assert [s for s, _ in trace[31:]] == ["disabled"] * 29


def test_rig_missed_and_hold():
    def script(k, seq, status):
        if k % 5 == 4:
            return []
        return [m.Command(seq, -3.0, m.MODE_HOLD if (k // 40) % 2 else m.MODE_RUN)]

    trace = _lockstep(script, 200, w0=2.0, no_seq={7, 8, 33})
    assert {"run", "hold"} <= _states(trace) and _bits(trace) & m.ST_MISSED


@pytest.mark.parametrize("seed", range(6))
def test_rig_stale_commands_and_fuzz(seed):
    """A host that answers late, twice, ahead, with corrupt frames or not at all, and now and
    then with HOLD, BRAKE or DISABLE."""
    rng = random.Random(seed)

    def script(k, seq, status):
        r, u = rng.random(), rng.choice([rng.gauss(0, 40), 1e300, -1e-300, -0.0])
        weights = [93, 5, k > 150, k > 350]  # DISABLE only late: it ends the run
        mode = rng.choices([m.MODE_RUN, m.MODE_HOLD, m.MODE_BRAKE, m.MODE_DISABLE], weights)[0]
        cmd = m.Command(seq, u, mode)
        if r < 0.55:
            return [cmd]
        if r < 0.65:
            return [cmd, cmd]  # duplicated
        if r < 0.72:
            return [m.Command((seq - 1) % 2**32, u, m.MODE_RUN), cmd]  # stale, then valid
        if r < 0.78:
            return [m.Command((seq + 1) % 2**32, u, m.MODE_RUN)]  # ahead
        if r < 0.85:
            return [BAD, cmd]
        return []

    n = 500
    trace = _lockstep(script, n, w0=rng.uniform(-3, 3), no_seq=set(rng.sample(range(n), 20)))
    assert _bits(trace) & m.ST_BAD_FRAME


def test_rig_late_disable_agrees():
    """DISABLE answering an older sample is obeyed by both (a late RUN refused by both)."""

    def script(k, seq, status):
        if k == 5:
            return [m.Command((seq - 2) % 2**32, 3.0, m.MODE_RUN)]
        if k == 8:
            return [m.Command((seq - 3) % 2**32, 0.0, m.MODE_DISABLE)]
        return [m.Command(seq, 2.0, m.MODE_RUN)]

    trace = _lockstep(script, 12)
    assert trace[-1][0] == "disabled" and _bits(trace) & m.ST_DISABLED
