"""Fixtures and settings shared across test modules."""

from __future__ import annotations

import os

# The suite multiplies small matrices (7 x 7, stacks of them) in long loops. OpenBLAS worker
# threads do not speed that up; on a loaded 2-core machine they contend and made single tests
# 5-30x slower (the finite-horizon Riccati test: 33 s with the default threads, 0.8 s with one).
# Set before NumPy is first imported (by the test modules); an explicit setting is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def solve_cache(tmp_path_factory):
    """A trajectory cache under pytest's basetemp, shared by the session's CLI runs (never the
    user's ~/.cache/rdip): the first run solves, later ones load."""
    return tmp_path_factory.mktemp("rdip-solve-cache")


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
