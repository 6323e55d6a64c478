"""The public API (rdip.api): each call is the command line's own path, so its results are the
ones `rdip run`, `rdip solve` and the studies write."""

from __future__ import annotations

import numpy as np
import pytest

import rdip
from rdip.design import load_design
from rdip.experiment.tour.run import run_tour
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.rig.plant import get_profile


@pytest.fixture(scope="module")
def plan(solve_cache):
    return rdip.plan(cache=solve_cache, workers=2)


def test_every_name_the_package_offers_is_there():
    for name in rdip.__all__:
        assert getattr(rdip, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'tour'"):
        rdip.tour  # noqa: B018


def test_fly_is_the_flight_of_rdip_run(plan, solve_cache):
    """rdip.fly(rdip.plan()) flies what `rdip run` flies: the same log to the last bit."""
    run = rdip.fly(plan, seed=1)
    cli = run_tour(
        rdip.Params(), load_catalogue(), get_profile("rig"), 1, SolverSettings(), solve_cache, 2,
        continuous_gains=False, progress=lambda m: None, design=load_design(),
    )  # fmt: skip
    np.testing.assert_array_equal(run.log.u, cli.log.u)
    np.testing.assert_array_equal(run.log.x_true, cli.log.x_true)
    assert run.success and run.n_succeeded == 12
    assert run.summary().startswith("65 s tour")


def test_a_plan_takes_a_design_with_sets(solve_cache):
    p = rdip.plan(cache=solve_cache, workers=2, sets=("controller.latency_max=0",))
    assert p.design.controller.latency_max == 0.0 and p.schedule.latency_max == 0


def test_solve_gives_the_cached_verified_trajectories(plan, solve_cache, tmp_path):
    sols = rdip.solve([11, 12], design="adaptive", cache=solve_cache, workers=2)
    for it, n in zip(sols.items, (11, 12), strict=True):
        assert it.from_cache and sols[n].meta["verification"]["passed"] is True
        np.testing.assert_array_equal(sols[n].knots.x, plan.trajectories[n].x)
    with pytest.raises(KeyError):
        sols[3]
    sols.write(tmp_path / "solve")
    assert {p.name for p in (tmp_path / "solve").iterdir()} >= {
        "transition_11.csv", "transition_12.json", "solve_summary.txt", "figure8_states.png",
    }  # fmt: skip


def test_a_hold_flown_alone_settles_after_a_push():
    """The upright hold from a 0.1 rad push on pendulum 1: back within the success band, the
    arm within 0.1 rad of the equilibrium, no fault."""
    h = rdip.hold("EP3", push=(0.0, 0.1, 0.0), seconds=4.0)
    assert h.settled and h.log.fault is None
    assert abs(h.log.x_true[-1, 0]) < 0.1
    assert abs(h.log.x_true[0, 1] - 0.1) < 1e-12  # it started pushed (EP3: alpha = 0 upright)
