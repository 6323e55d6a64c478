"""`rdip hil` against the virtual rig: the tour over UDP and a pseudo-terminal reproduces the
simulation bit for bit in lockstep, and every link failure ends in the documented safe stop
(docs/reference/protocol.md#safe-stop) with the reason recorded and the run folder complete.

Faults are injected on the rig's outgoing SAMPLE frames (`VirtualRig(tamper=...)`) during
transition 1 (it runs over t = 5..7 s): sample FAULT_AT = 6000 is 1 s into it.
"""

from __future__ import annotations

import json
import socket
import time

import numpy as np
import pytest

from rdip.core.errors import Terminated
from rdip.core.params import Params
from rdip.experiment.flight.loop import MODES, run_experiment
from rdip.experiment.records import layout as rf
from rdip.experiment.records.run import open_run
from rdip.experiment.tour.hil import plan_for_hil, run_hil, write_hil
from rdip.feedback.controller import TransitionController
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.link import messages as m
from rdip.link.handshake import HandshakeError
from rdip.link.host import HostTimeouts
from rdip.link.virtual_rig import start_virtual_rig
from rdip.rig.kinds import make_plant
from rdip.rig.plant import get_profile, perturbed_params

CAT = load_catalogue()
PARAMS = Params()
RIG = get_profile("rig")
SEED = 1
FAULT_AT = 6000


def quiet(*_a, **_k):
    pass


@pytest.fixture(autouse=True)
def loopback_only(monkeypatch):
    """Nothing in these tests may send to any address but the loopback."""
    real_connect, real_sendto = socket.socket.connect, socket.socket.sendto

    def check(addr):
        host = addr[0] if isinstance(addr, tuple) else None
        if host is not None and not host.startswith("127."):
            raise AssertionError(f"a test tried to reach {addr}")

    def connect(self, addr):
        check(addr)
        return real_connect(self, addr)

    def sendto(self, data, *args):
        check(args[-1])
        return real_sendto(self, data, *args)

    monkeypatch.setattr(socket.socket, "connect", connect)
    monkeypatch.setattr(socket.socket, "sendto", sendto)


@pytest.fixture(scope="module")
def design(solve_cache):
    return plan_for_hil(PARAMS, CAT, SolverSettings(), solve_cache, 2, progress=quiet)


def rig(port="udp://127.0.0.1:0", **kw):
    args = dict(params=PARAMS, catalogue=CAT, profile=RIG, seed=SEED, lockstep=True, idle_exit=1.0)
    args.update(kw)
    return start_virtual_rig(port, **args)


def finish(thread, result, timeout=30.0):
    thread.join(timeout)
    assert not thread.is_alive(), "the virtual rig did not exit"
    assert result.error is None, result.error
    return result.report


@pytest.fixture(scope="module")
def simulated(design):
    """The same tour in the simulation loop (rdip run's path), same plant and seed."""
    rng = np.random.default_rng(SEED)
    plant = make_plant(
        "builtin", perturbed_params(PARAMS, RIG.mismatch, rng), RIG, CAT.transitions[0].x0, rng
    )
    ctrl = TransitionController(design.schedule, delay_steps=RIG.delay_steps)
    return run_experiment(design.schedule, plant, ctrl, RIG)


# Marked slow over UDP (~40 s): the default run flies the pty link, which shares the protocol.
@pytest.mark.parametrize("port", [pytest.param("udp://127.0.0.1:0", marks=pytest.mark.slow), "pty"])
def test_lockstep_tour_reproduces_the_simulation_bit_for_bit(design, simulated, port, tmp_path):
    thread, address, result = rig(port)
    run = run_hil(address, design, progress=quiet)
    report = finish(thread, result)
    log = run.result.log
    assert run.flight.stop is None and report.exit_code == 0  # disabled after the tour
    assert run.result.n_succeeded == 12 and run.result.success
    n = design.schedule.n_steps
    assert len(log.t) == n
    # Measured angles, commands, modes and estimates: identical, not merely close.
    np.testing.assert_array_equal(log.y, simulated.y)
    np.testing.assert_array_equal(log.u, simulated.u)
    np.testing.assert_array_equal(log.mode, simulated.mode)
    np.testing.assert_array_equal(log.x_est, simulated.x_est)
    # The rig's truth (its own log) is the simulation's truth.
    np.testing.assert_array_equal(report.log.x_true[:n], simulated.x_true)
    stats = run.flight.stats
    assert (stats.lost, stats.corrupt, stats.out_of_order, stats.late) == (0, 0, 0, 0)
    assert stats.samples == n + 1 and stats.commands == n + 1  # + the DISABLE answer
    if port == "pty":
        return
    write_hil(tmp_path / "hil", run)
    rec = open_run(tmp_path / "hil")  # the manifest checks every file
    summary = json.loads((tmp_path / "hil" / rf.SUMMARY).read_text())
    assert summary["success"] and summary["plant"] == "hil" and summary["fault"] is None
    timing = json.loads((tmp_path / "hil" / rf.LINK_TIMING).read_text())
    assert timing["stop"] is None and timing["samples"] == n + 1
    assert sum(timing["latency_histogram"]["counts"]) == n  # one per answered sample
    assert rec.n_succeeded == 12
    html = (tmp_path / "hil" / rf.REPORT).read_text()
    assert 'id="sec-link"' in html and "over the link" in html


def _tampered(kind: str):
    """A tamper function injecting one fault at FAULT_AT (or from it on, for 'drop')."""

    def tamper(seq, frame):
        if kind == "drop" and seq >= FAULT_AT:
            return []
        if seq != FAULT_AT:
            return [frame]
        if kind == "corrupt":
            bad = bytearray(frame)
            bad[6] ^= 0x10  # one bit of the encoder counts: the CRC must catch it
            return [bytes(bad)]
        if kind == "duplicate":
            return [frame, frame]
        if kind == "missing":
            return []
        if kind == "late":
            time.sleep(0.6)
            return [frame]
        raise AssertionError(kind)

    return tamper


LOCKSTEP = HostTimeouts.lockstep()
CASES = {
    # kind: (what the stop reason says, host timeouts, who stopped the rig, its exit code).
    # A sample the host never got cannot be answered: the lockstep rig waits lockstep_timeout,
    # then runs in real time; the host answers the samples that follow with BRAKE (the rig's
    # watchdog brakes first if those answers take longer than it) and, once the rig reports
    # the arm at rest, disables it (exit 0). With the link gone for good the host can send
    # nothing: the rig's watchdog stops the arm and the rig exits on its own (code 4).
    "corrupt": ("corrupt frame", LOCKSTEP, {"brake", "watchdog"}, 0),
    "duplicate": ("duplicated or out of order", LOCKSTEP, {"brake"}, 0),
    "late": ("late", HostTimeouts(late_s=0.3, lost_s=5.0, stop_s=5.0), {"brake"}, 0),
    "missing": (
        "were lost",
        HostTimeouts(late_s=30.0, lost_s=10.0, stop_s=5.0),
        {"brake", "watchdog"},
        0,
    ),
    "drop": (
        "the link is lost",
        HostTimeouts(late_s=30.0, lost_s=0.5, stop_s=5.0),
        {"watchdog"},
        4,
    ),
}


@pytest.mark.parametrize("kind", list(CASES))
def test_link_faults_end_in_the_safe_stop_with_a_complete_record(design, kind, tmp_path):
    says, timeouts, rig_stop, rig_exit = CASES[kind]
    thread, address, result = rig(tamper=_tampered(kind), lockstep_timeout=1.0)
    run = run_hil(address, design, timeouts=timeouts, progress=quiet)
    report = finish(thread, result)
    stop = run.flight.stop
    assert stop is not None and stop["by"] == "link" and says in stop["reason"], stop
    assert FAULT_AT <= stop["sample"] <= FAULT_AT + 1  # found at the injected sample
    log = run.result.log
    assert len(log.t) == FAULT_AT or kind in ("duplicate", "late")
    assert not run.result.success
    assert run.result.metrics[0]["success"] is False  # transition 1 was cut short
    assert all(mm.get("flown") is False for mm in run.result.metrics[1:])
    # The arm really came to rest (the rig's truth) without running away.
    truth = report.log
    assert abs(truth.x_true[-1, 3]) < 0.05
    assert np.abs(truth.x_true[:, 0]).max() < CAT.transitions[0].limits.theta_max + 0.5
    assert report.exit_code == rig_exit
    assert report.stop is not None and report.stop["kind"] in rig_stop, report.stop
    if rig_exit == 0:  # the host saw the rig report the arm at rest, then disabled it
        assert log.fault["at_rest_s"] is not None
        assert MODES[log.mode[-1]] == "stopped" or len(log.t) == FAULT_AT
    out = tmp_path / kind
    write_hil(out, run)
    open_run(out)  # complete and consistent: the manifest checks every file
    summary = json.loads((out / rf.SUMMARY).read_text())
    assert says in summary["fault"]["reason"] and summary["success"] is False
    assert "FAULT: link:" in (out / rf.SUMMARY_TEXT).read_text()
    timing = json.loads((out / rf.LINK_TIMING).read_text())
    assert timing["stop"]["by"] == "link" and says in timing["stop"]["reason"]
    counter = {
        "corrupt": "frames_corrupt",
        "duplicate": "frames_out_of_order",
        "late": "frames_late",
        "missing": "frames_lost",
    }
    if kind in counter:
        assert timing[counter[kind]] == 1


def test_a_handshake_with_the_wrong_cpr_is_refused_before_anything_moves(design):
    thread, address, result = rig(cpr=(20000, 8192, 2048), refuse_linger=0.5)
    with pytest.raises(HandshakeError, match=r"encoder CPR: the rig counts \(20000, 8192, 2048\)"):
        run_hil(address, design, progress=quiet)
    report = finish(thread, result)
    assert report.exit_code == 3 and report.samples == 0
    assert report.verdict & m.BAD_CPR


@pytest.mark.parametrize("signal", [KeyboardInterrupt, Terminated], ids=["INT", "TERM"])
def test_an_interrupted_host_brakes_the_arm_to_rest_before_it_leaves(design, signal):
    """Ctrl-C (or SIGTERM) in the host at t = 5 s, as transition 1 starts: the host answers with
    BRAKE until the rig reports the arm at rest, disables it, then lets the interrupt go on."""

    def interrupt(line):
        if line.startswith("  t =    5 s"):
            raise signal(15) if signal is Terminated else signal()

    thread, address, result = rig()
    with pytest.raises(signal):
        run_hil(address, design, progress=interrupt)
    report = finish(thread, result)
    assert report.stop is not None and report.stop["kind"] == "brake", report.stop
    assert report.exit_code == 0  # the host disabled the drive, with the arm at rest
    assert abs(report.log.x_true[-1, 3]) < 0.05
    assert 5.0 <= report.log.t[-1] < 5.0 + HostTimeouts().stop_s
