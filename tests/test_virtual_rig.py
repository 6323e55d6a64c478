"""The virtual rig (rdip.link.virtual_rig, `rdip virtual-rig`): the handshake accepted and
refused, a host flying the controller over the link in lockstep seeing exactly what
run_experiment sees (pty and UDP), the watchdog and the limit stop braking the arm to rest,
DISABLE, missed commands in real time, tampered frames. The command line:
tests/test_virtual_rig_cli.py."""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np
import pytest

from rdip.core.hardware import ENCODER_CPR, ENCODER_RESOLUTION
from rdip.core.params import Params
from rdip.experiment.flight.loop import run_experiment
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import build_schedule
from rdip.feedback.supervisor import REST_RATE
from rdip.feedforward.catalogue import Catalogue, load_catalogue
from rdip.feedforward.trajectory import Trajectory
from rdip.link import messages as m
from rdip.link.rig_clock import TickStats
from rdip.link.rig_record import write_log
from rdip.link.virtual_rig import start_virtual_rig
from rdip.rig.kinds import make_plant
from rdip.rig.plant import PROFILES, perturbed_params

PARAMS = Params()
CAT = load_catalogue()
RIG = PROFILES["rig"]
N = 3000  # samples flown over the link (3 s of rig time)
# Transition 4 starts at EP3 (both links up): its hold from an offset is the loop's hardest
# test of sameness: a tiny difference grows until an encoder count flips (a binary32 command
# did so after ~870 samples).
HOLD_TR = CAT.get(4)
HOLD_CAT = Catalogue("one", (HOLD_TR,), "test")


def hold_schedule(n: int):
    """The EP3 hold of a one-transition schedule (a straight-line placeholder trajectory: only
    the hold is flown), cut to n steps; and an x0 off the equilibrium."""
    tr = HOLD_TR
    t = np.linspace(0.0, tr.T, 11)
    x = tr.x0 + (t / tr.T)[:, None] * (tr.xT - tr.x0)
    traj = Trajectory.from_knots("hermite-simpson", t, x, np.zeros(11), PARAMS, u_mid=np.zeros(10))
    s = build_schedule(HOLD_CAT, {tr.number: traj}, PARAMS, quantised=True, first_start=n / 1000)
    s = dataclasses.replace(s, n_steps=n, _index=s._index[:n])
    x0 = tr.x0.copy()
    x0[1:3] += 0.05
    return s, x0


from support import Host  # noqa: E402


def rig(port="udp://127.0.0.1:0", lockstep=True, **kw):
    """(thread, Host, RigResult) of a virtual rig on `port`, serving the EP3 hold catalogue."""
    kw = {"params": PARAMS, "catalogue": HOLD_CAT, "profile": RIG, "seed": 0, **kw}
    thread, address, result = start_virtual_rig(port, lockstep=lockstep, **kw)
    return thread, Host(address), result


def finish(thread, host, result, timeout=10.0):
    thread.join(timeout)
    host.close()
    if thread.is_alive():
        result.rig.request_stop()
        thread.join(2.0)
        raise AssertionError("the rig did not exit")
    assert result.error is None, result.error
    return result.report


# ---- the handshake ----------------------------------------------------------------------------


def test_handshake_accepted_then_disable_exits_zero():
    thread, host, res = rig(watchdog_ms=30)
    info = host.hello()
    assert (info.verdict, info.period_us, info.cpr, info.watchdog_ms) == (0, 1000, ENCODER_CPR, 30)
    assert info.flags == m.FLAG_SIMULATED | m.FLAG_LOCKSTEP
    # The rig's own limits: the catalogue's theta limit + 1 rad, the profile's actuator limit.
    assert info.theta_limit == pytest.approx(HOLD_TR.limits.theta_max + 1.0)
    assert info.u_max == RIG.accel_limit
    s0 = host.sample()
    assert (s0.seq, s0.rig_time_us, s0.u_applied) == (0, 0, 0.0)
    assert s0.status == m.ST_DRIVE_ENABLED | m.ST_HOLDING
    host.command(0, mode=m.MODE_DISABLE)
    last = host.sample()
    assert last.seq == 1 and last.status & m.ST_DISABLED
    rep = finish(thread, host, res)
    assert (rep.exit_code, rep.samples, rep.commands, rep.missed, rep.bad_frames) == (0, 2, 1, 0, 0)
    assert "disabled" in rep.reason


@pytest.mark.parametrize(
    "rig_kw, host_kw, bit, words",
    [
        ({"cpr": (20000, 8192, 2048)}, {}, m.BAD_CPR, ["encoder CPR", "8192,4096", "8192,2048"]),
        ({}, {"u_max": 200.0}, m.BAD_LIMITS, ["limits", "200"]),
    ],
    ids=["cpr", "limits"],
)
def test_handshake_refused_exits_3_naming_what(rig_kw, host_kw, bit, words):
    thread, host, res = rig(refuse_linger=0.3, **rig_kw)
    info = host.hello(**host_kw)
    assert info.verdict == bit
    assert host.hello(**host_kw).verdict == bit  # it keeps answering, and does not start
    assert host.hello(cpr=(20000, 8192, 2048), u_max=1.0).verdict & bit  # never a yes after
    assert host.sample(0.1) is None
    rep = finish(thread, host, res)
    assert rep.exit_code == 3 and rep.samples == 0 and rep.verdict == bit
    for w in words:
        assert w in rep.reason
    assert "\n" not in rep.reason


# ---- the same flight as run_experiment --------------------------------------------------------


@pytest.mark.parametrize(
    "port, plant_kind, n",
    [("pty", "builtin", N), ("udp://127.0.0.1:0", "builtin", N), ("pty", "mujoco", 500)],
)
def test_lockstep_flight_is_bit_identical_to_run_experiment(port, plant_kind, n):
    """A host flying TransitionController over the link sees the angles run_experiment
    measures and computes its commands, bit for bit; the rig's true state is the plant's."""
    if plant_kind == "mujoco":
        pytest.importorskip("mujoco")
    N = n
    schedule, x0 = hold_schedule(N)
    rng = np.random.default_rng(0)
    plant = make_plant(plant_kind, perturbed_params(PARAMS, RIG.mismatch, rng), RIG, x0, rng)
    ref = run_experiment(schedule, plant, TransitionController(schedule, delay_steps=1), RIG)
    assert np.abs(ref.u).max() > 10  # the hold works hard: a real test

    thread, host, res = rig(port, x0=x0, plant_kind=plant_kind)
    host.hello()
    ctl = TransitionController(schedule, delay_steps=1)
    y, u = np.empty((N, 3)), np.empty(N)
    for k in range(N):
        s = host.sample()
        assert s.seq == k and s.rig_time_us == 1000 * k
        y[k] = np.asarray(s.counts, dtype=float) * ENCODER_RESOLUTION
        u[k] = ctl.step(k, y[k])
        host.command(k, u[k], m.MODE_RUN if k < N - 1 else m.MODE_DISABLE)
    assert host.sample().seq == N  # the last SAMPLE, after DISABLE
    rep = finish(thread, host, res)
    np.testing.assert_array_equal(y, ref.y)
    np.testing.assert_array_equal(u, ref.u)
    np.testing.assert_array_equal(rep.log.x_true[:N], ref.x_true)
    np.testing.assert_array_equal(rep.log.u_actual[:N], ref.u_actual)
    # u_applied of SAMPLE k: what drove the arm over [t_(k-1), t_k), the answer to SAMPLE k - 2
    # (0 before: the rig held the arm, at rest)
    np.testing.assert_array_equal(rep.log.u_applied, np.concatenate([[0.0, 0.0], u[:-1]]))
    assert [s.u_applied for s in host.samples[2:]] == list(u[:-1])
    assert (rep.exit_code, rep.samples, rep.commands, rep.missed, rep.bad_frames) == (
        0,
        N + 1,
        N,
        0,
        0,
    )


# ---- stops ------------------------------------------------------------------------------------


def _spin_up_then_silence(host, n_run: int, u: float):
    """RUN u for samples 0..n_run-1, then read every sample without answering until the rig
    closes the link."""
    host.hello()
    for k in range(n_run):
        assert host.sample().seq == k
        host.command(k, u)
    while host.sample(0.5) is not None:
        pass


def test_watchdog_latches_brakes_to_rest_and_exits_4(tmp_path):
    thread, host, res = rig(lockstep_timeout=0.1, idle_exit=0.3, watchdog_ms=20)
    t0 = time.monotonic()
    _spin_up_then_silence(host, 150, 30.0)  # the arm at ~4.5 rad/s when the host falls silent
    rep = finish(thread, host, res)
    assert rep.exit_code == 4 and "watchdog" in rep.reason
    assert rep.realtime_from == 151  # no COMMAND 150 in time: real time from sample 151
    st = np.array([s.status for s in host.samples])
    seq = np.array([s.seq for s in host.samples])
    assert np.array_equal(seq, np.arange(len(seq)))
    k_wd = int(np.flatnonzero(st & m.ST_WATCHDOG)[0])
    # The last valid command (for sample 149) came at rig time 149 ms: the watchdog latches
    # within watchdog_ms + 1 sample of it.
    assert 149 + 20 <= k_wd <= 149 + 20 + 1
    assert host.samples[k_wd].rig_time_us - 149_000 <= 21_000
    assert rep.stop["kind"] == "watchdog" and rep.stop["sample"] == k_wd
    assert st[k_wd] & m.ST_BRAKING
    k_rest = rep.stop["rest_sample"]
    assert st[k_rest] & m.ST_AT_REST and not st[k_rest] & m.ST_DRIVE_ENABLED
    w = rep.log.x_true[:, 3]
    assert abs(w[k_wd]) > 4.0  # moving when the stop latched ...
    assert np.all(np.abs(w[k_rest:]) < REST_RATE)  # ... at rest from the rest sample on
    assert k_rest - k_wd < 200  # within 0.2 s: ~4.5 rad/s at 120 rad/s^2, then tau = 20 ms
    theta = rep.log.x_true[:, 0]
    assert np.abs(theta[k_wd:]).max() - abs(theta[k_wd]) < 0.25  # braking distance ~0.2 rad
    # At rest it kept sampling for idle_exit (0.3 s) without any command, then exited.
    assert len(host.samples) - k_rest >= 290
    assert rep.missed >= 1 and rep.commands == 150
    write_log(tmp_path / "log.npz", rep.log)
    with np.load(tmp_path / "log.npz") as z:
        np.testing.assert_array_equal(z["x_true"], rep.log.x_true)
        np.testing.assert_array_equal(z["status"], st)
    assert time.monotonic() - t0 < 5.0


def test_theta_limit_stops_the_rig_on_its_own():
    thread, host, res = rig(theta_limit=0.3, idle_exit=0.2, lockstep_timeout=0.1)
    assert host.hello(theta_limit=0.2).verdict == 0
    k = 0
    while True:  # RUN 50 rad/s^2 and keep answering until the rig reports the arm at rest
        s = host.sample()
        host.command(s.seq, 50.0)
        if s.status & m.ST_AT_REST:
            break
        k += 1
    while host.sample(0.5) is not None:  # then silence: the rig idles out
        pass
    rep = finish(thread, host, res)
    assert rep.exit_code == 4 and rep.stop["kind"] == "limit" and "limit" in rep.reason
    k_lim = rep.stop["sample"]
    assert abs(rep.log.x_true[k_lim, 0]) > 0.3 >= abs(rep.log.x_true[k_lim - 1, 0])
    assert all(s.status & m.ST_LIMIT for s in host.samples[k_lim:])


# ---- real time --------------------------------------------------------------------------------


@pytest.fixture
def fast_thread_switching():
    """The host and the rig are threads of one process: a 5 ms GIL switch interval would
    delay the rig's wake-ups by whole periods."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    yield
    sys.setswitchinterval(old)


def test_real_time_counts_the_commands_a_slow_host_misses(fast_thread_switching):
    """Every 50th sample the host answers 4 ms late: the rig does not wait, counts the
    command as missed (ST_MISSED on the next sample) and the late answer as a bad frame."""
    thread, host, res = rig(lockstep=False, watchdog_ms=200)
    host.hello()
    slow, answered, n = 0, 0, 1000
    while True:
        s = host.sample()
        while (newer := host.sample(0.0)) is not None:  # answer only the newest
            s = newer
        if s.seq >= n:
            break
        if s.seq >= 50 * slow + 25:
            time.sleep(0.004)
            slow += 1
        host.command(s.seq)
        answered += 1
    while not s.status & m.ST_DISABLED:  # DISABLE the newest sample until the rig says so
        host.command(s.seq, mode=m.MODE_DISABLE)
        s = host.sample()
        while (newer := host.sample(0.0)) is not None:
            s = newer
    rep = finish(thread, host, res)
    assert rep.exit_code == 0 and rep.stop is None
    assert rep.ticks["ticks"] == rep.samples and rep.samples >= n
    assert sum(bool(s.status & m.ST_MISSED) for s in host.samples) == rep.missed
    assert rep.commands + rep.bad_frames >= answered + 1  # + DISABLE
    # A rig thread itself stalled through the host's 4 ms (a loaded machine) would still
    # take the late answer: a little slack.
    assert slow == 20 and rep.missed >= slow - 2 and rep.bad_frames >= slow - 2


def test_tampered_frames_reach_the_host(fast_thread_switching):
    def tamper(seq, frame):
        if seq == 3:
            return [frame, frame]  # duplicated
        if seq == 4:
            return [frame, frame[:2] + bytes([frame[2] ^ 0xFF]) + frame[3:]]  # + a corrupt one
        return [frame]

    thread, host, res = rig(tamper=tamper)
    host.hello()
    seen, corrupt = [], 0
    while len(seen) < 7:
        try:
            s = host.link.recv(2.0)
        except m.FrameError:
            corrupt += 1
            continue
        if s.seq not in seen:
            host.command(s.seq, mode=m.MODE_RUN if s.seq < 5 else m.MODE_DISABLE)
        seen.append(s.seq)
    rep = finish(thread, host, res)
    assert seen == [0, 1, 2, 3, 3, 4, 5] and corrupt == 1
    assert rep.exit_code == 0 and rep.bad_frames == 0


def test_tick_stats_count_overruns_and_percentiles():
    st = TickStats(1e-3)
    for late in [0.0] * 97 + [1e-4, 6e-4, 3e-2]:
        st.add(late)
    d = st.as_dict()
    assert (d["ticks"], d["overruns"], d["overrun_threshold_us"]) == (100, 2, 500)
    assert d["late_max_us"] == 30000.0 and d["late_p99_us"] == pytest.approx(610, abs=10)


def _ipv6_loopback() -> bool:
    import socket

    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as s:
            s.bind(("::1", 0))
        return True
    except OSError:
        return False


@pytest.mark.skipif(not _ipv6_loopback(), reason="no IPv6 loopback on this host")
def test_the_ipv6_loopback_is_a_loopback():
    """`udp://[::1]:0` is the loopback (the rig listens there without --allow-remote) and the
    host reaches it."""
    thread, host, res = rig("udp://[::1]:0", watchdog_ms=30)
    assert host.hello().verdict == 0
    host.command(0, mode=m.MODE_DISABLE)
    while host.sample() is not None:
        pass
    assert finish(thread, host, res).exit_code == 0
