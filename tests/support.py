"""Helpers several test modules share (the fixtures built on them are in conftest.py): the
short tour EP0 -> EP3 -> EP0 flown and written once per design, its plan and catalogue, a small
host of the link protocol, `rdip` commands in this process and as child processes, and the string
constants of a module."""

from __future__ import annotations

import ast
import dataclasses
import subprocess
import sys
import time
from pathlib import Path

from rdip.core.hardware import ENCODER_CPR
from rdip.core.params import Params
from rdip.design import load_design
from rdip.link import messages as m
from rdip.link.transport import LinkError, open_host_link

_RESULT: dict = {}


# A bound far inside what the rig's mismatch makes the estimate reach (|c| ~ 0.01-0.1), so
# that the projection acts on most steps of the flight.
TIGHT_BOUND = 0.002


def two_transition_result(tmp_path_factory, design: str = "tube"):
    """(RunResult, folder): a real run folder written by `runner.write_run`, with the result the
    runner held in memory: transitions 11 and 12 of the paper's catalogue (a closed tour, so
    `run_tour` accepts it), one quick solve each (~10 s in all), flown with `design`: a named
    design or 'adaptive-tight' (the adaptive design with its estimate bounded at
    |c| <= TIGHT_BOUND, projected on most steps).
    Built once per design and test session and shared through pytest's base temp folder."""
    suffix = "" if design == "tube" else f"_{design}"
    root = tmp_path_factory.getbasetemp() / f"rdip_two_transition_run{suffix}"
    if design in _RESULT:
        return _RESULT[design], root
    from rdip.experiment.tour import run as runner
    from rdip.feedforward.catalogue import Catalogue, load_catalogue
    from rdip.feedforward.pipeline import SolverSettings
    from rdip.feedforward.verify import Tolerances
    from rdip.rig.plant import get_profile

    cat = load_catalogue()
    tour = Catalogue("EP0-EP3-EP0", (cat.get(11), cat.get(12)), "test tour")
    # one start, one transcription and a loose mesh tolerance: N = 80, enough for these tests
    # (searched, not continued from the library's finer motions: the flights the tests measure)
    loose = Tolerances(dynamics_tol=2e-3, window_tol=2e-3)
    settings = SolverSettings(explore=("hermite-simpson",), starts=0, tol=loose, search="full")
    # The rig without its Coulomb friction and encoder offsets: the C controller's float32
    # tests compare fault steps against the Python controller within +-3 samples, measured
    # on this plant (with them, the two part by 4 samples at rest).
    rig = dataclasses.replace(get_profile("rig"), coulomb=(0.0, 0.0), encoder_offset=0.0)
    if design == "adaptive-tight":
        d = load_design("adaptive").with_values({"estimator.parameter_bound": TIGHT_BOUND})
    else:
        d = load_design(design)
    # Flown in the Python loop: the reference the compiled loop's tests compare against.
    res = runner.run_tour(
        Params(), tour, rig, 1, settings, None, 1, False, progress=lambda m: None, loop="python",
        design=d,
    )  # fmt: skip
    runner.write_run(root, res)
    _RESULT[design] = res
    return res, root


def two_transition_run(tmp_path_factory) -> Path:
    """The folder of `two_transition_result`."""
    return two_transition_result(tmp_path_factory)[1]


_PLAN: dict = {}


def two_transition_plan(solve_cache):
    """The plan (TourPlan) of the short tour, transitions 11 and 12, with the `tube` design:
    one quick solve each into the session's cache, planned once per process."""
    if "d" not in _PLAN:
        from rdip.design import load_design
        from rdip.experiment.tour.plan import plan_tour
        from rdip.feedforward.catalogue import Catalogue, load_catalogue
        from rdip.feedforward.pipeline import SolverSettings
        from rdip.feedforward.verify import Tolerances

        cat = load_catalogue()
        tour = Catalogue("EP0-EP3-EP0", (cat.get(11), cat.get(12)), "test tour")
        loose = Tolerances(dynamics_tol=2e-3, window_tol=2e-3)
        settings = SolverSettings(explore=("hermite-simpson",), starts=0, tol=loose, search="full")
        # A quicker design than the adaptive default (its loops: tests/test_fastloop.py).
        _PLAN["d"] = plan_tour(
            Params(), tour, settings, solve_cache, 1, quantised=True, continuous_gains=False,
            progress=lambda m: None, design=load_design("tube"),
        )  # fmt: skip
    return _PLAN["d"]


# The short tour EP0 -> EP3 -> EP0 (the paper's transitions 11 and 12) as a catalogue file.
TWO = """schema = 1
name = "EP0-EP3-EP0"

[[transition]]
number = 11
start = "EP0"
end = "EP3"
T = 2.5
theta_max = 1.5
theta_dot_max = 7.0
u_max = 50.0

[[transition]]
number = 12
start = "EP3"
end = "EP0"
T = 2.5
theta_max = 1.5
theta_dot_max = 8.0
u_max = 50.0
"""


# The paper's pendulum 1 as `rdip record` / `rdip identify` are told of it: its mass [kg] and
# centre-of-mass distance [m].
PENDULUM_1 = ("--pendulum", "1", "--mass", "0.187", "--com", "0.072")


def rdip_command(*argv: str) -> int:
    """`rdip ARGV` in this process through the full parser; returns the command's exit code.
    Errors propagate (RdipError; SystemExit for a bad option) instead of becoming exit codes."""
    from rdip.cli.main import build_parser

    args = build_parser().parse_args(list(argv))
    return int(args.func(args) or 0)


def as_from_a_terminal() -> None:
    """`preexec_fn` of a child that a test signals: SIGINT, SIGTERM and SIGHUP at their
    defaults, as a shell in a terminal starts a command. A test session started in the
    background (`cmd &`: SIGINT ignored) or under nohup (SIGHUP ignored) would otherwise hand
    its children those signals ignored, and rdip keeps an ignored signal ignored."""
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


def rdip_process(*args, **kw):
    """`rdip ARGS` as a child process (its stdout and stderr piped, text)."""
    exe = Path(sys.executable).with_name("rdip")
    return subprocess.Popen(
        [str(exe), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
    )


def wait_for_file(path: Path, proc, timeout: float = 30.0) -> str:
    """The text of `path` once the process `proc` has written it (AssertionError if it exits
    or `timeout` [s] passes first)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            return path.read_text().strip()
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    proc.kill()
    raise AssertionError(f"no link file: {proc.communicate()}")


class Host:
    """A small host: HELLO, then SAMPLE in, COMMAND out, by hand."""

    def __init__(self, address: str):
        self.link = open_host_link(address)
        self.samples: list[m.Sample] = []

    def hello(self, cpr=ENCODER_CPR, theta_limit=2.0, u_max=50.0, watchdog_ms=20) -> m.RigInfo:
        hello = m.Hello(1000, tuple(cpr), theta_limit, u_max, watchdog_ms)
        for _ in range(25):
            self.link.send(hello)
            msg = self.link.recv(0.2)
            if isinstance(msg, m.RigInfo):
                return msg
        raise AssertionError("no RIG_INFO")

    def sample(self, timeout: float = 2.0) -> m.Sample | None:
        try:
            msg = self.link.recv(timeout)
        except LinkError:  # the rig closed the link
            return None
        if msg is not None:
            assert isinstance(msg, m.Sample), msg
            self.samples.append(msg)
        return msg

    def command(self, seq: int, u: float = 0.0, mode: int = m.MODE_RUN) -> None:
        self.link.send(m.Command(seq, u, mode))

    def close(self):
        self.link.close()


def record_estimates(ctl) -> list:
    """Make the TransitionController `ctl` record its parameter estimate c (a copy, (n_dir,))
    at every transition step it tracks; returns the list it appends to."""
    estimates: list = []
    track = ctl._track

    def spy(k, y):
        u = track(k, y)
        if ctl._c is not None and ctl.mode == "transition":
            estimates.append(ctl._c.copy())
        return u

    ctl._track = spy
    return estimates


def string_constants(path: Path):
    """(line, text) of every string constant of the Python file `path` but its docstrings."""
    tree = ast.parse(path.read_text())
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            if id(node) not in docstrings:
                yield node.lineno, node.value
