"""Fixtures and settings shared across test modules."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

try:
    import fcntl
except ImportError:  # no POSIX locks: workers may solve the same tour side by side
    fcntl = None

# The suite multiplies small matrices (7 x 7, stacks of them) in long loops. OpenBLAS worker
# threads do not speed that up; on a loaded 2-core machine they contend and made single tests
# 5-30x slower (the finite-horizon Riccati test: 33 s with the default threads, 0.8 s with one).
# Set before NumPy is first imported (by the test modules); an explicit setting is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def solve_cache(tmp_path_factory):
    """A trajectory cache under pytest's basetemp (never the user's ~/.cache/rdip; under
    $RDIP_TEST_CACHE when set), shared by the session's runs and, under pytest-xdist, by every
    worker: the default design's tour is solved into it once, under a lock, and later runs load
    it instead of solving it again beside another worker (the cache swaps its entries in
    atomically, so two writers of other keys are safe)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the root every worker's basetemp lies in
    if os.environ.get("RDIP_TEST_CACHE"):  # one cache for several sessions (.ci/run's two)
        base = Path(os.environ["RDIP_TEST_CACHE"])
    root = base / "rdip-solve-cache"
    root.mkdir(parents=True, exist_ok=True)
    with _locked(base / "rdip-solve-cache.lock"):
        done = root / ".default-tour-solved"
        if not done.exists():
            _solve_default_tour(root)
            done.touch()
    return root


@contextlib.contextmanager
def _locked(path):
    with open(path, "w") as f:
        if fcntl is not None:
            fcntl.flock(f, fcntl.LOCK_EX)
        yield


def _solve_default_tour(cache):
    """What `rdip run` solves for the default design on the paper's rig, stored in `cache`."""
    from rdip.core.params import Params
    from rdip.design import load_design
    from rdip.experiment.tour.plan import solve_feedforward
    from rdip.feedforward.catalogue import load_catalogue
    from rdip.feedforward.pipeline import SolverSettings

    quiet = lambda m: None  # noqa: E731
    solve_feedforward(Params(), load_catalogue(), SolverSettings(), cache, 2, quiet, load_design())


@pytest.fixture(scope="session")
def two_transition(tmp_path_factory):
    """`two_transition(design="tube")` -> (RunResult, run folder) of the short tour EP0 -> EP3 ->
    EP0 flown with `design` and written once per session (tests/support.py)."""
    from support import two_transition_result

    return lambda design="tube": two_transition_result(tmp_path_factory, design)


@pytest.fixture(scope="session")
def two_transition_plan(solve_cache):
    """The TourPlan of the short tour with the `tube` design (tests/support.py)."""
    from support import two_transition_plan as plan

    return plan(solve_cache)


@pytest.fixture
def two_transition_catalogue(tmp_path, two_transition_plan, monkeypatch) -> Path:
    """The catalogue file of the short tour, its quick solves served to the command (the
    command's own solver replaced by the plan's trajectories)."""
    import rdip.experiment.tour.plan
    from support import TWO

    items = two_transition_plan.items
    monkeypatch.setattr(rdip.experiment.tour.plan, "solve_transitions", lambda *a, **k: items)
    path = tmp_path / "two.toml"
    path.write_text(TWO)
    return path
