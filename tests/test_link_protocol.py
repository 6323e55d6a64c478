"""The wire protocol's Python reference (rdip.link.crc, cobs, messages, rig_side): the CRC's
check value, COBS round trips, every message through its frame, every single-bit error caught,
malformed frames refused, the HELLO verdict, and the rig state machine's maths and physics
(command clip, watchdog timing, the brake law on a simulated arm, stale commands, latched
stops, missed samples, the angle limit)."""

from __future__ import annotations

import math
import random
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rdip.link import messages as m
from rdip.link.cobs import CobsError, cobs_decode, cobs_encode
from rdip.link.crc import crc16
from rdip.link.rig_side import RigSide

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True)
DT_US = 1000  # the sample period [us]

MESSAGES = [
    m.Hello(period_us=1000, cpr=(4096, 2048, 2048), theta_limit=1.5, u_max=50.0, watchdog_ms=50),
    m.RigInfo(1000, (4096, 2048, 2048), 1.5, 50.0, 50, flags=m.FLAG_LOCKSTEP, verdict=m.BAD_CPR),
    m.Sample(
        seq=2**32 - 1,
        rig_time_us=2**40 + 7,
        counts=(-5, 0, 2**31 - 1),
        u_applied=-2.5,
        status=0x3FF,
    ),
    m.Command(seq=0, u=-0.0, mode=m.MODE_RUN),
]


def _frame(payload: bytes) -> bytes:
    """A frame (no delimiter) around any payload, with a valid CRC: to test what lies beyond."""
    return cobs_encode(payload + struct.pack("<H", crc16(payload)))


def _decode(frame: bytes) -> m.Message:
    return m.unpack(m.decode_frame(frame))


def test_crc_check_value():
    assert crc16(b"123456789") == 0x29B1
    assert crc16(b"") == 0xFFFF


_runs = st.builds(
    lambda n, b: bytes([b]) * n, st.sampled_from([1, 253, 254, 255, 508, 509]), st.integers(1, 255)
)
_data = st.lists(st.one_of(st.binary(max_size=40), _runs, st.just(b"\x00")), max_size=6).map(
    b"".join
)


@SETTINGS
@given(_data)
def test_cobs_round_trip_without_zeros(data):
    enc = cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= len(data) + len(data) // 254 + 1
    assert cobs_decode(enc) == data


@pytest.mark.parametrize("n, encoded", [(253, 254), (254, 256), (255, 257)])
def test_cobs_block_boundaries(n, encoded):
    data = bytes(range(1, 256))[:n]
    enc = cobs_encode(data)
    assert len(enc) == encoded
    assert cobs_decode(enc) == data


@pytest.mark.parametrize("enc", [b"\x00", b"\x05ab", b"\x03a\x00", b"\x02a\x00\x01"])
def test_cobs_refuses_invalid(enc):
    with pytest.raises(CobsError):
        cobs_decode(enc)


_f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)  # the limits
_f64 = st.floats(allow_nan=False, allow_infinity=False)  # u and u_applied
_u32 = st.integers(0, 2**32 - 1)
_i32 = st.integers(-(2**31), 2**31 - 1)
_cpr = st.tuples(_u32, _u32, _u32)
_info = dict(
    period_us=_u32, cpr=_cpr, theta_limit=_f32, u_max=_f32, watchdog_ms=st.integers(0, 0xFFFF)
)
_message = st.one_of(
    st.builds(m.Hello, version=st.integers(0, 255), **_info),
    st.builds(m.RigInfo, flags=st.integers(0, 255), verdict=st.integers(0, 255), **_info),
    st.builds(
        m.Sample,
        _u32,
        st.integers(0, 2**64 - 1),
        st.tuples(_i32, _i32, _i32),
        _f64,
        st.integers(0, 0xFFFF),
    ),
    st.builds(m.Command, _u32, _f64, st.sampled_from(sorted(m.MODE_NAMES))),
)


@SETTINGS
@given(_message)
def test_every_message_round_trips(msg):
    frame = m.pack(msg)
    assert frame.endswith(b"\x00") and 0 not in frame[:-1] and len(frame) <= m.MAX_FRAME
    back = _decode(frame[:-1])
    assert back == msg and back.pack() == msg.pack()  # the bytes too: -0.0 keeps its sign


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda x: type(x).__name__)
def test_every_single_bit_error_is_detected(msg):
    """CRC-16 detects every single-bit error: flip each bit of payload + CRC, re-stuff."""
    raw = msg.pack() + struct.pack("<H", crc16(msg.pack()))
    for i in range(len(raw) * 8):
        bad = bytearray(raw)
        bad[i // 8] ^= 1 << (i % 8)
        with pytest.raises(m.FrameError, match="CRC mismatch"):
            m.decode_frame(cobs_encode(bytes(bad)))
    # and a flip of the stuffed bytes themselves (code bytes included), in these frames
    frame = m.pack(msg)[:-1]
    for i in range(len(frame) * 8):
        bad = bytearray(frame)
        bad[i // 8] ^= 1 << (i % 8)
        with pytest.raises(m.FrameError):
            _decode(bytes(bad))


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda x: type(x).__name__)
def test_truncated_and_extended_frames_are_refused(msg):
    frame = m.pack(msg)[:-1]
    for k in range(len(frame)):
        with pytest.raises(m.FrameError):
            _decode(frame[:k])
    with pytest.raises(m.FrameError, match=r"expected \d+\)"):
        _decode(_frame(msg.pack() + b"\x01"))
    with pytest.raises(m.FrameError, match=r"expected \d+\)"):
        _decode(_frame(msg.pack()[:-1]))


def test_malformed_frames_are_refused():
    with pytest.raises(m.FrameError, match="at most"):
        m.decode_frame(b"\x01" * (m.MAX_FRAME + 1))
    with pytest.raises(ValueError):
        m.encode_frame(bytes(m.MAX_PAYLOAD + 1))
    with pytest.raises(m.FrameError, match="too short"):
        m.decode_frame(_frame(b""))
    with pytest.raises(m.FrameError, match="unknown message type"):
        _decode(_frame(b"\x03" + bytes(9)))
    for mode in (4, 17, 255):
        with pytest.raises(m.FrameError, match="mode"):
            _decode(_frame(struct.pack("<BIdB", m.COMMAND, 1, 0.5, mode)))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_fields_are_refused(bad):
    info = dict(period_us=1000, cpr=(1, 2, 3), watchdog_ms=5)
    for msg in (
        m.Command(1, bad, m.MODE_RUN),
        m.Sample(1, 2, (3, 4, 5), bad, 0),
        m.Hello(theta_limit=bad, u_max=1.0, **info),
        m.Hello(theta_limit=1.0, u_max=bad, **info),
        m.RigInfo(theta_limit=bad, u_max=1.0, **info),
        m.RigInfo(theta_limit=1.0, u_max=bad, **info),
    ):
        with pytest.raises(m.FrameError, match="not finite"):
            _decode(m.pack(msg)[:-1])


OWN = m.RigInfo(period_us=1000, cpr=(4096, 2048, 2048), theta_limit=1.5, u_max=50.0, watchdog_ms=50)


def _hello(**kw) -> m.Hello:
    base = dict(period_us=1000, cpr=(4096, 2048, 2048), theta_limit=1.5, u_max=50.0, watchdog_ms=50)
    return m.Hello(**{**base, **kw})


@pytest.mark.parametrize(
    "kw, verdict",
    [
        ({}, 0),
        ({"theta_limit": 1.0, "u_max": 20.0}, 0),  # asking less than the rig allows
        ({"theta_limit": 1.5 + 1e-9}, 0),  # equal as the float32 it travels as
        ({"cpr": (4096, 2048, 1024)}, m.BAD_CPR),
        ({"version": m.PROTOCOL_VERSION + 1}, m.BAD_VERSION),
        ({"period_us": 500}, m.BAD_PERIOD),
        ({"theta_limit": 1.6}, m.BAD_LIMITS),
        ({"u_max": 50.01}, m.BAD_LIMITS),
        ({"period_us": 2000, "u_max": 60.0}, m.BAD_PERIOD | m.BAD_LIMITS),
    ],
)
def test_judge_hello(kw, verdict):
    assert m.judge_hello(_hello(**kw), OWN) == verdict


def test_judge_hello_after_the_wire():
    own = m.RigInfo(1000, (4096, 2048, 2048), theta_limit=0.1, u_max=0.3, watchdog_ms=50)
    hello = _decode(m.pack(_hello(theta_limit=0.1, u_max=0.3))[:-1])
    assert hello.theta_limit != 0.1 and m.judge_hello(hello, own) == 0


# ---- the rig state machine ----

RIG = dict(
    theta_limit=2.0, u_max=45.0, watchdog_ms=20, brake_tau=0.02, rest_rate=0.05, rest_samples=20
)


def _sample(rig, k, theta=0.0, w=0.0, t=None):
    """One rig period at t_k: control, then SAMPLE k sent. -> (u, status)."""
    t = k * DT_US if t is None else t
    out = rig.control(t, theta, w, seq=k)
    rig.sent(k, t)
    return out


def test_run_applies_the_clipped_command():
    rig, rng = RigSide(**RIG), random.Random(1)
    _sample(rig, 0)
    for k in range(1, 200):
        u_cmd = rng.uniform(-3, 3) * RIG["u_max"]
        assert rig.receive(m.Command(k - 1, u_cmd, m.MODE_RUN), (k - 1) * DT_US + 300)
        u, status = _sample(rig, k)
        assert u == min(max(u_cmd, -45.0), 45.0)
        assert status == m.ST_DRIVE_ENABLED | m.ST_RUNNING


@pytest.mark.parametrize("latency_us", [0, 300, 999])
def test_watchdog_trips_exactly_past_its_timeout(latency_us):
    rig = RigSide(**RIG)
    wd = RIG["watchdog_ms"] * 1000
    _sample(rig, 0)
    for k in range(1, 10):
        rig.receive(m.Command(k - 1, 1.0, m.MODE_RUN), (k - 1) * DT_US + latency_us)
        _sample(rig, k)
    last = 8 * DT_US + latency_us  # the host falls silent after answering SAMPLE 8
    k = 10
    while (k * DT_US) - last <= wd:
        u, status = _sample(rig, k)
        assert rig.state == "run" and u == 1.0 and status & m.ST_MISSED
        assert not status & m.ST_WATCHDOG
        k += 1
    u, status = _sample(rig, k)
    assert k * DT_US - last == wd + DT_US - latency_us
    assert status & m.ST_WATCHDOG and status & m.ST_BRAKING and rig.state == "brake"
    assert u == 0.0  # the brake law on an arm at rest


def test_watchdog_boundary_to_the_microsecond():
    for start, offset, tripped in [
        (0, 0, False),
        (0, 1, True),
        (12345, 0, False),
        (12345, 1, True),
    ]:
        rig = RigSide(**RIG, start_us=start)  # no command ever: the watchdog runs from start
        _, status = rig.control(start + 20_000 + offset, 0.0, 0.0)
        assert bool(status & m.ST_WATCHDOG) == tripped
        assert rig.state == ("brake" if tripped else "idle")


def test_brake_law_on_a_simulated_arm():
    """w' = u from w0 = 3 rad/s: saturated at -u_max, then w_(k+1) = w_k (1 - dt/tau), at rest
    after rest_samples samples below rest_rate, then u = 0 and the drive off."""
    dt, tau, u_max = DT_US * 1e-6, RIG["brake_tau"], RIG["u_max"]
    rig = RigSide(**RIG)
    _sample(rig, 0)
    assert rig.receive(m.Command(0, 0.0, m.MODE_BRAKE), 300) and rig.state == "brake"
    w, ws, us, statuses = 3.0, [], [], []
    for k in range(1, 400):
        u, status = _sample(rig, k, w=w)
        ws.append(w)
        us.append(u)
        statuses.append(status)
        w += u * dt
    sat = [k for k, w_k in enumerate(ws) if abs(w_k) / tau > u_max]
    assert sat == list(range(len(sat))) and 40 < len(sat) < 50  # (3 - 0.9) / (45 dt) = 46.7
    for k in sat:
        assert us[k] == -u_max
        assert ws[k + 1] - ws[k] == pytest.approx(-u_max * dt, rel=1e-12)  # decelerates at u_max
    j = len(sat)  # the first unsaturated sample
    rest_at = statuses.index(next(s for s in statuses if s & m.ST_AT_REST))
    below = [k for k in range(j, rest_at + 1) if abs(ws[k]) < RIG["rest_rate"]]
    assert below == list(range(below[0], rest_at + 1)) and len(below) == RIG["rest_samples"]
    for k in range(j, below[0] + RIG["rest_samples"] - 1):
        n = k - j
        assert us[k] == pytest.approx(-ws[k] / tau, rel=1e-12)
        assert ws[k] == pytest.approx(ws[j] * (1 - dt / tau) ** n, rel=1e-9)  # the discrete law
        # ... which is the exponential w_j exp(-t/tau) to O(dt/tau) per time constant
        assert abs(math.log(ws[k] / ws[j]) + n * dt / tau) <= n * (dt / tau) ** 2
        assert statuses[k] == m.ST_DRIVE_ENABLED | m.ST_BRAKING
    assert all(s == m.ST_AT_REST for s in statuses[rest_at:]) and rig.state == "rest"
    assert all(u == 0.0 for u in us[rest_at:])


def test_stale_and_duplicated_commands_are_refused():
    rig = RigSide(**RIG)
    assert not rig.receive(m.Command(0, 1.0, m.MODE_RUN), 0)  # nothing sent yet
    assert rig.bad_frames == 1
    _, status = _sample(rig, 0)
    assert status & m.ST_BAD_FRAME
    assert rig.receive(m.Command(0, 1.0, m.MODE_RUN), 300)
    assert not rig.receive(m.Command(0, 1.0, m.MODE_RUN), 400)  # duplicated
    assert rig.bad_frames == 2 and rig.last_valid_us == 300
    _, status = _sample(rig, 1)
    assert status & m.ST_BAD_FRAME
    _, status = _sample(rig, 2)  # set once: cleared by the sample that reported it
    assert not status & m.ST_BAD_FRAME
    for k in range(3, 40):  # answering the sample before, or the one after: never valid
        seq = k - 2 if k % 2 else k
        assert not rig.receive(m.Command(seq, 2.0, m.MODE_RUN), (k - 1) * DT_US + 300)
        _, status = _sample(rig, k)
        if rig.state == "run":
            assert status & m.ST_BAD_FRAME and status & m.ST_MISSED
    assert rig.last_valid_us == 300 and rig.bad_frames == 39
    assert rig.state in ("brake", "rest") and rig.stop_flags == m.ST_WATCHDOG  # not fed


@pytest.mark.parametrize("how", ["brake", "watchdog", "limit", "rest"])
def test_latched_stop_ends_only_with_disable(how):
    rig = RigSide(**RIG)
    _sample(rig, 0)
    rig.receive(m.Command(0, 5.0, m.MODE_BRAKE if how in ("brake", "rest") else m.MODE_RUN), 300)
    t = DT_US
    if how == "watchdog":
        t = 300 + 20_001
    u, status = _sample(rig, 1, theta=2.5 if how == "limit" else 0.0, w=1.0, t=t)
    assert rig.state == "brake" and u == -45.0
    k = 2
    if how == "rest":
        while rig.state != "rest":
            _sample(rig, k, t=t + k * DT_US)
            k += 1
    latched = rig.state
    for mode in (m.MODE_RUN, m.MODE_HOLD, m.MODE_BRAKE):
        assert rig.receive(m.Command(k - 1, 9.0, mode), t + (k - 1) * DT_US + 300)  # valid ...
        u, status = _sample(rig, k, w=1.0, t=t + k * DT_US)
        assert rig.state == latched and not status & m.ST_RUNNING  # ... and ignored
        assert u == (0.0 if latched == "rest" else -45.0)
        k += 1
    assert rig.receive(m.Command(k - 1, 9.0, m.MODE_DISABLE), t + (k - 1) * DT_US + 300)
    u, status = _sample(rig, k, w=1.0, t=t + k * DT_US)
    assert rig.state == "disabled" and u == 0.0
    assert status == m.ST_DISABLED | rig.stop_flags
    assert rig.stop_flags == {"watchdog": m.ST_WATCHDOG, "limit": m.ST_LIMIT}.get(how, 0)


def test_missed_when_the_previous_command_did_not_come():
    rig = RigSide(**RIG)
    _sample(rig, 0)
    for k in range(1, 30):
        if k % 5:  # the host skips answering every 5th sample
            rig.receive(m.Command(k - 1, float(k), m.MODE_RUN), (k - 1) * DT_US + 300)
        u, status = _sample(rig, k)
        assert bool(status & m.ST_MISSED) == (k % 5 == 0) and rig.state == "run"
        assert u == (float(k - 1) if k % 5 == 0 else float(k))  # a miss keeps the last command
    assert rig.missed == 5
    _, status = rig.control(30 * DT_US, 0.0, 0.0)  # no seq: nothing to judge
    assert not status & m.ST_MISSED and rig.missed == 5


def test_theta_limit_latches():
    for theta, tripped in [(2.0, False), (-2.0, False), (2.0001, True), (-2.0001, True)]:
        rig = RigSide(**RIG)
        _sample(rig, 0)
        rig.receive(m.Command(0, 10.0, m.MODE_RUN), 300)
        u, status = _sample(rig, 1, theta=theta, w=0.5)
        if tripped:
            assert rig.state == "brake" and rig.stop_flags == m.ST_LIMIT
            assert status == m.ST_LIMIT | m.ST_DRIVE_ENABLED | m.ST_BRAKING and u == -25.0
        else:
            assert rig.state == "run" and status == m.ST_DRIVE_ENABLED | m.ST_RUNNING and u == 10.0


def test_hold_and_idle_hold_the_arm_with_the_brake_law():
    rig = RigSide(**RIG)
    u, status = _sample(rig, 0, w=0.4)
    assert status == m.ST_DRIVE_ENABLED | m.ST_HOLDING and u == pytest.approx(-20.0)
    rig.receive(m.Command(0, 10.0, m.MODE_HOLD), 300)
    u, status = _sample(rig, 1, w=-2.0)
    assert rig.state == "hold" and status == m.ST_DRIVE_ENABLED | m.ST_HOLDING and u == 45.0


def test_a_late_disable_is_still_obeyed():
    """A host that answers late must still be able to switch the drive off: DISABLE for an
    older sample is obeyed, where a late RUN is refused."""
    rig = RigSide(**RIG)
    for k in range(3):
        _sample(rig, k)
    assert not rig.receive(m.Command(0, 1.0, m.MODE_RUN), 2500)  # late RUN: refused
    assert rig.receive(m.Command(0, 0.0, m.MODE_DISABLE), 2600)  # late DISABLE: obeyed
    u, status = _sample(rig, 3)
    assert rig.state == "disabled" and u == 0.0 and status & m.ST_DISABLED
