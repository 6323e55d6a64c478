"""The exported C controller (rdip_controller.c on the tables of `rdip export --format c`,
driven through rdip.export.c_controller) against the Python controller it ports
(rdip.feedback.controller.TransitionController), on the simulated rig (profile rig):

  replay       the Python flight's measured angles fed to the C controller: its commands and
               estimates agree to float precision (the bounds below)
  closed loop  the C controller flies the tour itself: every transition succeeds and the true
               state stays as close to the Python flight's as the Python controller's own
               flight stays when its command is merely rounded to float32
  faults       injected faults make the C supervisor fault on the same step, for the same
               reason, and brake the arm to rest within REST_SLACK samples of the Python one
  strict C99   the exported folder compiles with -std=c99 -pedantic -Wall -Wextra -Werror,
               and in one program with the link's rig side (no name defined twice)

On the shared two-transition run (tests/test_export_runfolder.py, a 15 s tour) by default; the
paper's 65 s, 12-transition tour (`rdip run`'s headline flight, seed 1) is marked slow: its cold
solve takes about a minute on 2 cores (shared with tests/test_headline_run.py through
`solve_cache`); the 33 MB rdip_tables.c then compiles in about 6 s.
"""

from __future__ import annotations

import collections
import ctypes
import dataclasses
import re
import shutil
import subprocess

import numpy as np
import pytest

from rdip.core.cbuild import STRICT_C99, compiler
from rdip.core.hardware import ENCODER_RESOLUTION
from rdip.experiment.flight.loop import MODES, run_experiment, transition_metrics
from rdip.export import export_run
from rdip.export.c_controller import CController, header_define
from rdip.export.c_interface import FLOAT
from rdip.feedback.controller import TransitionController
from rdip.rig import faults as F
from rdip.rig.kinds import make_plant
from rdip.rig.plant import perturbed_params
from support import TIGHT_BOUND, two_transition_result

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (cc or $CC)")


_Adaptive = FLOAT["rdip_adaptive_t"]  # the binding's class, from rdip.export.c_interface

# Replay bounds: float32 tables and arithmetic against float64. The angles are carried to
# float's 2^-24 relative resolution (up to 4.8e-7 rad near 2 pi); the filter turns that into
# rate errors of ~1e-4 rad/s which the rate gains (up to ~300 s) turn into ~0.03 rad/s^2.
# Measured on the 65 s tour: |du| <= 4.6e-4 u_max, angles 7.4e-7 rad, rates 1.1e-4 rad/s.
U_REL = 1e-3  # |u_C - u_Py| / u_max of the step's phase
ANGLE_TOL = 2e-6  # rad, x_est angles
RATE_TOL = 5e-4  # rad/s, x_est rates
# Closed loop: one float-level difference changes, some steps later, which side of an encoder
# count a reading falls on; from there the two flights differ by the quantisation's own noise,
# held by the feedback. The yardstick is the Python controller against itself with its command
# rounded to float32 (measured on the 65 s tour: theta 0.050, alpha 0.029, beta 0.012 rad,
# rates 0.30 rad/s; the C controller: 0.023, 0.0097, 0.0048 rad, 0.17 rad/s). Bound: SPREAD x
# that yardstick, per state.
SPREAD = 2.0
REST_SLACK = 3  # samples: the brake's at-rest step, C against Python


@dataclasses.dataclass
class Flight:
    """A Python flight and the exported C folder of its run."""

    res: object  # rdip.experiment.tour.run.RunResult
    folder: object  # the C export


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Flight:
    res, run_dir = two_transition_result(tmp_path_factory)
    out = tmp_path_factory.mktemp("c-small") / "c"
    export_run(run_dir, "c", out)
    return Flight(res, out)


@pytest.fixture(scope="module", params=["adaptive", "adaptive-tight"])
def adaptive(request, tmp_path_factory) -> Flight:
    """The two-transition run flown with adaptive tracking (the default design; the same with
    the estimate projected onto a tight ball), exported."""
    res, run_dir = two_transition_result(tmp_path_factory, request.param)
    out = tmp_path_factory.mktemp(f"c-{request.param}") / "c"
    export_run(run_dir, "c", out)
    return Flight(res, out)


@pytest.fixture(scope="module")
def tour(tmp_path_factory, solve_cache) -> Flight:
    """The headline flight (`rdip run`: rig profile, seed 1, default solver settings)."""
    from rdip.cli.common import solve_inputs
    from rdip.cli.main import build_parser
    from rdip.design import load_design
    from rdip.experiment.tour.run import run_tour, write_run
    from rdip.rig.plant import get_profile

    root = tmp_path_factory.mktemp("c-tour")
    args = build_parser().parse_args(
        ["run", "--out", str(root / "run"), "--cache", str(solve_cache)]
    )
    inp = solve_inputs(args)
    res = run_tour(
        inp.params, inp.catalogue, get_profile("rig"), args.seed, inp.settings, inp.cache,
        inp.workers, continuous_gains=False, progress=lambda m: None,
        design=load_design("paper"),  # a quicker design than the default (adaptive: above)
    )  # fmt: skip
    write_run(root / "run", res)
    export_run(root / "run", "c", root / "c")
    return Flight(res, root / "c")


def replay(folder, y: np.ndarray, counts: bool = False):
    """(u (K,), x_est (K, 7), mode (K,)) of the C controller fed the angles y (K, 3)."""
    c = CController(folder, counts=counts)
    n = y.shape[0]
    u, xe, mode = np.empty(n), np.empty((n, 7)), np.empty(n, dtype=np.int8)
    for k in range(n):
        u[k] = c.step(k, y[k])
        xe[k] = c.x_est
        mode[k] = MODES.index(c.mode)
    return u, xe, mode


def fly(res, controller, wrap=None):
    """Fly res's schedule on its rig (the same seeded plant as the run), optionally behind a
    fault wrapper `wrap(plant)`."""
    rng = np.random.default_rng(res.seed)
    plant_params = perturbed_params(res.params, res.profile.mismatch, rng)
    assert plant_params.content_hash() == res.plant_params.content_hash()
    plant = make_plant("builtin", plant_params, res.profile, res.schedule.phases[0].x_ref[0], rng)
    if wrap is not None:
        plant = wrap(plant)
    return run_experiment(res.schedule, plant, controller, res.profile)


def check_replay(flight: Flight) -> None:
    log, sch = flight.res.log, flight.res.schedule
    u, xe, mode = replay(flight.folder, log.y)
    np.testing.assert_array_equal(mode, log.mode)
    u_max = np.array([sch.at(k + 1)[0].u_max for k in range(sch.n_steps)])  # u is for k + 1
    du = np.abs(u - log.u) / u_max
    de = np.abs(xe - log.x_est)
    assert du.max() <= U_REL, f"max |du| / u_max = {du.max():.2e} at step {du.argmax()}"
    assert de[:, [0, 1, 2, 6]].max() <= ANGLE_TOL
    assert de[:, 3:6].max() <= RATE_TOL
    # raw encoder counts give the same commands
    uc, _, _ = replay(flight.folder, log.y, counts=True)
    assert (np.abs(uc - log.u) / u_max).max() <= U_REL
    print(  # the figures docs/reference/deployment.md quotes (pytest -s)
        f"\nreplay of {sch.n_steps} steps: max |u_C - u_Py| = {np.abs(u - log.u).max():.3g} "
        f"rad/s^2 = {du.max():.2g} u_max (rms {np.sqrt(np.mean((u - log.u) ** 2)):.2g}); "
        f"counts: {np.abs(uc - log.u).max():.3g}; x_est: angles {de[:, :3].max():.2g} rad, "
        f"rates {de[:, 3:6].max():.2g} rad/s, int {de[:, 6].max():.2g} rad s"
    )


class RoundedCommand(TransitionController):
    """The Python controller with its command rounded to float32 (`ulps` float32 steps up from
    there): the yardstick of how far a float-level difference moves a closed-loop flight."""

    ulps = 0

    def step(self, k, y):
        u = np.float32(super().step(k, y))
        for _ in range(self.ulps):
            u = np.nextafter(u, np.float32(np.inf))
        return float(u)


class RoundedUp(RoundedCommand):
    ulps = 1


def check_closed_loop(flight: Flight, yardsticks=(RoundedCommand,)) -> None:
    """`yardsticks`: the float-level perturbations of the Python controller whose largest
    deviation per state is the yardstick (one sample of it is a noisy measure: after the
    first encoder count apart the flights differ by the quantisation's noise)."""
    res = flight.res
    log = fly(res, CController(flight.folder))
    metrics = transition_metrics(log, res.schedule)
    assert all(m["success"] for m in metrics) and log.fault is None
    assert [m["success"] for m in res.metrics] == [m["success"] for m in metrics]
    # The six physical states: the plant's seventh, the integral of theta over the whole
    # tour, sums every small difference and is no measure of how alike the flights are.
    dev = np.abs(log.x_true - res.log.x_true)[:, :6].max(axis=0)
    yardstick = np.zeros(6)
    for kind in yardsticks:
        ref = fly(res, kind(res.schedule, delay_steps=res.profile.delay_steps))
        yardstick = np.maximum(yardstick, np.abs(ref.x_true - res.log.x_true)[:, :6].max(axis=0))
    differ = np.flatnonzero(np.any(log.y != res.log.y, axis=1))
    print(
        f"\nclosed loop: {sum(m['success'] for m in metrics)}/{len(metrics)} succeeded; first "
        f"reading apart at t = {differ[0] * res.schedule.dt if differ.size else None} s; "
        f"max |x_C - x_Py| = {np.array2string(dev, precision=3)}; Python with u rounded to "
        f"float32: {np.array2string(yardstick, precision=3)}"
    )
    assert np.all(dev <= SPREAD * yardstick), (dev, yardstick)


def test_replay_of_the_python_flight_agrees_to_float_precision(small):
    check_replay(small)


def test_the_c_controller_flies_the_tour_like_the_python_one(small):
    check_closed_loop(small)


def test_the_export_carries_the_adaptive_tables(adaptive):
    """Every transition's G (the non-zero rows), K_c, L_c and bound, in float;
    the holds none; the lead of the drive's lag in the controller's u_ref."""
    sch, folder = adaptive.res.schedule, adaptive.folder
    assert header_define(folder, "RDIP_ADAPTIVE") == "1"
    assert header_define(folder, "RDIP_MAX_DIR") == "12"
    # the default design's latency estimate: up to 20 samples, less the drive lag's 3
    assert header_define(folder, "RDIP_LATENCY_MAX") == str(sch.latency_max) == "20"
    assert header_define(folder, "RDIP_LATENCY_OFFSET") == str(sch.latency_offset) == "3"
    ctl = CController(folder)
    # the binding's view of rdip_ctrl_t's settings is where rdip_ctrl_init put them (the fault
    # sentences read the margin and neighbourhood from it)
    pub = ctl._pub
    assert (pub.theta_margin, pub.neighbourhood) == (0.5, 1.0)
    assert (pub.latency_max, pub.latency_offset) == (20, 3)
    f32 = ctypes.POINTER(ctypes.c_float)
    for i, ph in enumerate(sch.phases):
        p = ctl._phases[i]
        if ph.adaptive is None:
            assert ph.kind == "hold" and not p.adaptive
            continue
        ad, n, nd = ph.adaptive, ph.n, ph.adaptive.n_dir
        c = ctypes.cast(p.adaptive, ctypes.POINTER(_Adaptive)).contents
        assert c.n_dir == nd
        assert c.bound == np.float32(ad.bound)
        rows = [ctypes.cast(c.g_row, ctypes.POINTER(ctypes.c_int32))[r] for r in range(c.g_rows)]
        assert rows == [4, 5]  # the pendulums' accelerations: the others are zero
        np.testing.assert_array_equal(np.delete(ad.G, rows, axis=1), 0.0)
        for got, want in ((c.G, ad.G[:, rows]), (c.K_c, ad.K_c), (c.L_c, ad.L_c)):
            a = np.ctypeslib.as_array(ctypes.cast(got, f32), shape=want.shape)
            np.testing.assert_array_equal(a, want.astype(np.float32))
        u = np.ctypeslib.as_array(ctypes.cast(p.u_ref, f32), shape=(n,))
        np.testing.assert_array_equal(u, ph.u_ref[:n].astype(np.float32))  # with the lead


def test_replay_of_an_adaptive_flight_agrees_to_float_precision(adaptive):
    check_replay(adaptive)


def test_the_c_controller_flies_an_adaptive_tour_like_the_python_one(adaptive):
    # Two samples of the yardstick: the adaptive filter's flights part by a quantisation step
    # earlier, and one sample of how far they then drift is a noisy measure.
    check_closed_loop(adaptive, (RoundedCommand, RoundedUp))


def test_the_adaptive_export_is_strict_c99(adaptive, tmp_path):
    compile_strict(adaptive.folder, tmp_path)


def test_the_rebuilt_adaptive_tables_are_checked_against_the_design(tmp_path_factory):
    """A design whose adaptive tracking is not the rebuilt schedule's is refused in one line."""
    from rdip.design.file import design_of_summary
    from rdip.experiment.records.layout import RunFolderError
    from rdip.experiment.records.run import open_run
    from rdip.export.estimator import _check_adaptive, load_estimator
    from rdip.export.tables import load_run_folder

    _, run_dir = two_transition_result(tmp_path_factory, "adaptive")
    est = load_estimator(load_run_folder(run_dir))
    assert est.n_dir == 12 and est.g_rows == (4, 5)
    design = design_of_summary(open_run(run_dir).summary, "summary.json")
    for change, words in (
        ({"estimator.parameter_directions": 6}, "transition 11: adaptive tables rebuilt with 12 directions, design 'adaptive' estimates 6"),
        ({"estimator.parameter_bound": 0.3}, "transition 11: the estimate is not bounded, design 'adaptive' has parameter_bound = 0.3"),
        ({"estimator.parameter_directions": 0}, "transition 11 has adaptive tables design 'adaptive' has not"),
    ):  # fmt: skip
        bad = design.with_values(change)
        with pytest.raises(RunFolderError, match=re.escape(words)):
            _check_adaptive(est.schedule, bad, "summary.json")
    # a bounded estimate says its bound
    _, tight_dir = two_transition_result(tmp_path_factory, "adaptive-tight")
    tight = load_estimator(load_run_folder(tight_dir))
    with pytest.raises(RunFolderError, match=re.escape(f"the estimate is bounded at {TIGHT_BOUND:g}, design 'adaptive' has parameter_bound = 0")):  # fmt: skip
        _check_adaptive(tight.schedule, design, "summary.json")


def test_the_export_clips_where_the_run_clipped(tmp_path_factory):
    """Every exported phase saturates at the |u| limit the run's controller flew with: the
    design's multiple of the catalogue's limit, capped at its drive's (above the catalogue's
    50 rad/s^2 for the default design), not the catalogue's own."""
    from rdip.export.tables import load_run_folder
    from rdip.feedforward.catalogue import load_catalogue

    res, run_dir = two_transition_result(tmp_path_factory, "adaptive")
    tables = load_run_folder(run_dir)
    flown = [p.u_max for p in res.schedule.phases]
    assert [e.u_max for e in tables.phases] == flown
    assert [tr.limits["u_max"] for tr in tables.transitions] == flown[1::2]
    # transitions 11 and 12 are limited to 50 rad/s^2 in the catalogue
    assert min(flown) > max(t.limits.u_max for t in load_catalogue() if t.number in (11, 12))


@pytest.mark.slow
def test_replay_of_the_65_s_tour(tour):
    check_replay(tour)


@pytest.mark.slow
def test_the_c_controller_flies_the_65_s_tour(tour):
    # Two samples of the yardstick, as for the adaptive flights: over 65 s one sample of how far
    # a float-level difference moves the flight is a noisy measure (numpy 2.4.6's OpenBLAS:
    # theta 0.052 rad for the C flight against 0.024 for the rounded command alone).
    assert len(tour.res.metrics) == 12
    check_closed_loop(tour, (RoundedCommand, RoundedUp))


# ---- faults -------------------------------------------------------------------------------------


class DriveFault:
    """A plant whose drive turns command u into `drive(u)` from step `at` on."""

    def __init__(self, plant, at: int, drive):
        self.plant, self.at, self.drive, self.k = plant, at, drive, 0

    state = property(lambda self: self.plant.state)
    u_actual = property(lambda self: self.plant.u_actual)

    def measure(self):
        return self.plant.measure()

    def step(self, u):
        self.plant.step(self.drive(u, self.k - self.at) if self.k >= self.at else u)
        self.k += 1


def drive_gain(gain: float):
    """A wrongly scaled drive: it delivers `gain` x the command."""
    return lambda r, p, at: DriveFault(p, at, lambda u, j: gain * u)


def push(accel: float, n: int):
    """The arm pushed: `accel` [rad/s^2] on top of the command for n steps."""
    return lambda r, p, at: DriveFault(p, at, lambda u, j: u + accel if j < n else u)


def late_weak_drive(steps: int, limit: float):
    """The drive applies each command `steps` samples late and at most `limit` [rad/s^2]."""

    def wrap(r, p, at):
        late = collections.deque([0.0] * steps)

        def drive(u, j):
            late.append(u)
            return float(np.clip(late.popleft(), -limit, limit))

        return DriveFault(p, 0, drive)

    return wrap


class NoisyTheta:
    """The theta encoder with Gaussian noise of `counts` counts std (seeded: both controllers'
    flights read the same noise) before step `until`. Quiet from there: the brake's at-rest
    rule (0.05 rad/s) is below the arm-rate noise of 10 counts (0.22 rad/s)."""

    def __init__(self, plant, counts: float, until: int):
        self.plant, self.until, self.k = plant, until, 0
        self.std, self.rng = counts * ENCODER_RESOLUTION[0], np.random.default_rng(5)

    state = property(lambda self: self.plant.state)
    u_actual = property(lambda self: self.plant.u_actual)

    def measure(self):
        y = self.plant.measure().copy()
        if self.k < self.until:
            y[0] += self.rng.normal(0.0, self.std)
        return y

    def step(self, u):
        self.plant.step(u)
        self.k += 1


def theta_reading_at(target: float):
    """A theta encoder jump that puts the reading at `target` [rad] at the injection step."""

    def wrap(res, p, at):
        counts = round((target(res) - res.log.y[at, 0]) / ENCODER_RESOLUTION[0])
        return F.EncoderJump(p, at, "theta", counts)

    return wrap


def _limit(res) -> float:
    """The first transition's theta limit + the supervisor's margin [rad]."""
    return res.schedule.phases[1].theta_max + TransitionController(res.schedule).theta_margin


# name: (where, the Python reason's words (the check), the fault). 'transition': where the
# first transition turns the arm fastest, before the C and Python flights part (the first
# reading they differ on comes ~0.8 s later); 'hold': 1 s into the hold after it.
FAULTS = {
    "theta-beyond": ("transition", "exceeds the limit", theta_reading_at(lambda r: _limit(r) + 0.2)),
    "theta-look-ahead": ("transition", "could not be braked", theta_reading_at(lambda r: _limit(r) - 0.1)),
    "alpha-far": ("transition", "from its reference", lambda r, p, at: F.EncoderJump(p, at, "alpha", 1500)),
    "beta-jump": ("transition", "encoder reads", lambda r, p, at: F.EncoderJump(p, at, "beta", 200)),
    "theta-jump": ("transition", "encoder reads", lambda r, p, at: F.EncoderJump(p, at, "theta", 200)),
    "push": ("transition", "does not deliver", push(80.0, 200)),
    "drive-gain": ("transition", "does not deliver", drive_gain(2.5)),
    "saturation": ("transition", "does not deliver", lambda r, p, at: F.ActuatorSaturation(p, at, 20.0)),
    # the drive 12 ms late (the latency search lets it fly) and at 25 % of 120 rad/s^2 (found)
    "late-weak-drive": ("transition", "does not deliver", late_weak_drive(12, 30.0)),
    # a jump in 10 counts of theta noise: found through the widened gate
    "theta-jump-in-noise": ("transition", "theta encoder reads", lambda r, p, at: F.EncoderJump(NoisyTheta(p, 10.0, at), at, "theta", 200)),
    "theta-frozen-hold": ("hold", "frozen encoder", lambda r, p, at: F.FrozenEncoder(p, at, "theta")),
}  # fmt: skip


def _injection(sch, where: str) -> int:
    tr = sch.phases[1]
    if where == "hold":
        return sch.phases[2].start + int(round(1.0 / sch.dt))
    return tr.start + int(np.argmax(np.abs(tr.x_ref[: tr.n, 3])))


def _same_stop(fc: dict, fp: dict, dt: float) -> None:
    assert fc["time_s"] == fp["time_s"], (fc["reason"], fp["reason"])
    assert fc["reason"].split(":")[0] == fp["reason"].split(":")[0]  # the phase
    assert _kind(fc["reason"]) == _kind(fp["reason"]), (fc["reason"], fp["reason"])
    assert fc["arm_rate_source"] == fp["arm_rate_source"]
    assert fp["at_rest_s"] is not None and fc["at_rest_s"] is not None
    off = round((fc["at_rest_s"] - fp["at_rest_s"]) / dt)
    print(f"\n{fp['reason'][:60]}...: at t = {fp['time_s']} s, at rest {off:+d} samples off")
    assert abs(off) <= REST_SLACK


@pytest.mark.parametrize("name", FAULTS)
def test_faults_stop_the_c_controller_like_the_python_one(small, name):
    """Closed loop (faults in the first transition): both controllers fly the faulty rig.
    Open loop (every fault): the C controller replays the Python flight's readings."""
    res = small.res
    where, words, fault = FAULTS[name]
    sch = res.schedule
    at = _injection(sch, where)
    py = fly(res, TransitionController(sch, delay_steps=res.profile.delay_steps), lambda p: fault(res, p, at))  # fmt: skip
    fp = py.fault
    assert fp is not None and words in fp["reason"], fp
    k = int(round(fp["time_s"] / sch.dt))
    if where == "transition":
        c = fly(res, CController(small.folder), lambda p: fault(res, p, at))
        assert c.fault is not None
        _same_stop(c.fault, fp, sch.dt)
        np.testing.assert_array_equal(c.mode[: k + 1], py.mode[: k + 1])
        assert c.fault["peak_abs_theta_after_fault_rad"] <= c.fault["theta_limit_rad"]
        assert not c.u[int(round(c.fault["at_rest_s"] / sch.dt)) :].any()  # stopped: u = 0
    ctl = CController(small.folder)
    u = np.array([ctl.step(j, py.y[j]) for j in range(sch.n_steps)])
    fc = dataclasses.asdict(ctl.fault)
    fc = {"time_s": round(fc["step"] * sch.dt, 9), "reason": fc["reason"], "arm_rate_source": fc["arm_rate"], "at_rest_s": round(fc["at_rest"] * sch.dt, 9)}  # fmt: skip
    _same_stop(fc, fp, sch.dt)
    assert ctl.fault_reason == ctl.fault.reason
    u_max = max(p.u_max for p in sch.phases)
    assert np.abs(u - py.u).max() <= U_REL * u_max  # the brake's commands too


def _kind(reason: str) -> str:
    for words in ("exceeds the limit", "could not be braked", "from its reference", "encoder reads", "frozen encoder", "does not deliver"):  # fmt: skip
        if words in reason:
            return words
    return reason


class StopAt:
    """A controller stopped from outside (`stop`, as a link's watchdog would) at step k."""

    def __init__(self, controller, k: int):
        self.controller, self.k = controller, k

    def step(self, k, y):
        if k == self.k:
            self.controller.stop(k, "the link to the rig timed out")
        return self.controller.step(k, y)

    def __getattr__(self, name):
        return getattr(self.controller, name)


@pytest.mark.skipif(
    not hasattr(TransitionController, "stop"), reason="no TransitionController.stop"
)
def test_an_outside_stop_brakes_like_the_python_one(small):
    res = small.res
    k_stop = res.schedule.phases[1].start + 500
    py = fly(res, StopAt(TransitionController(res.schedule, delay_steps=1), k_stop))
    c = fly(res, StopAt(CController(small.folder), k_stop))
    _same_stop(c.fault, py.fault, res.schedule.dt)
    assert c.fault["reason"] == py.fault["reason"] == "the link to the rig timed out"


# ---- strict C99 ---------------------------------------------------------------------------------


def compile_strict(folder, tmp_path) -> list[str]:
    """Compile the export in `folder` as strict C99, and its tables without the estimator's
    (the law still builds); the flags used."""
    cc = compiler()
    flags = [f for f in STRICT_C99 if f != "-O2"]
    for src in ("rdip_tables.c", "rdip_controller.c"):
        subprocess.run([cc, *flags, "-c", str(folder / src), "-o", str(tmp_path / "x.o")], check=True, capture_output=True)  # fmt: skip
    subprocess.run([cc, *flags, "-DRDIP_NO_ESTIMATOR", "-c", str(folder / "rdip_tables.c"), "-o", str(tmp_path / "y.o")], check=True, capture_output=True)  # fmt: skip
    return flags


def test_the_export_is_strict_c99(small, tmp_path):
    cc = compiler()
    flags = compile_strict(small.folder, tmp_path)
    # without the estimator tables the controller refuses, saying why
    p = subprocess.run([cc, *flags, "-DRDIP_NO_ESTIMATOR", "-c", str(small.folder / "rdip_controller.c"), "-o", str(tmp_path / "z.o")], capture_output=True, text=True)  # fmt: skip
    assert p.returncode != 0 and "needs the estimator tables" in p.stderr
    assert shutil.which(cc)


@pytest.mark.parametrize("first", ["controller", "link"])
def test_a_target_includes_the_controller_and_the_link_together(small, tmp_path, first):
    """A rig's firmware runs the exported controller behind the link: their headers share no
    macro or enumerator name (the controller's modes RDIP_MODE_*, the link's COMMAND modes
    RDIP_CMD_* and rig states RDIP_RIG_*), in either order of inclusion."""
    from rdip.link.c_link import HEADERS

    includes = ['#include "rdip_controller.h"', '#include "rdip_link.h"']
    if first == "link":
        includes.reverse()
    src = tmp_path / "firmware.c"
    src.write_text("\n".join([*includes, "int main(void) { return RDIP_MODE_HOLD + RDIP_CMD_RUN; }", ""]))
    flags = [f for f in STRICT_C99 if f != "-O2"]
    inc = ["-I", str(small.folder), "-I", str(HEADERS[0].parent)]
    p = subprocess.run([compiler(), *flags, *inc, "-c", str(src), "-o", str(tmp_path / "f.o")], capture_output=True, text=True)  # fmt: skip
    assert p.returncode == 0, p.stderr
