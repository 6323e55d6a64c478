"""The tracking gains cache (rdip.feedback.gains_cache): the gains it returns are the ones the
Riccati recursion computes, bit for bit; a changed input never takes another's entry; a damaged
entry is refused and computed again."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import rdip.design.apply as apply
from rdip.core.params import Params
from rdip.design import load_design
from rdip.design.apply import holds_for, tracking_for
from rdip.feedback.gains_cache import FOLDER
from rdip.feedforward.batch import solve_transitions
from rdip.feedforward.catalogue import Catalogue, load_catalogue
from rdip.feedforward.pipeline import SolverSettings

CAT = load_catalogue()
TOUR = Catalogue("one", (CAT.get(5),), "test")


@pytest.fixture(scope="module")
def inputs():
    [item] = solve_transitions([CAT.get(5)], Params(), SolverSettings(), None, 1, progress=print)
    design = load_design("paper")
    return {5: item.stored.knots}, design, holds_for(design, Params())


def _gains(inputs, cache, design=None):
    trajs, d, holds = inputs
    return tracking_for(TOUR, trajs, Params(), design or d, holds, False, 1, cache=cache)[5]


def _same(a, b) -> bool:
    return all(
        np.array_equal(getattr(a, f.name), getattr(b, f.name))
        for f in dataclasses.fields(a)
        if getattr(a, f.name) is not None
    )


def _no_riccati(monkeypatch):
    def fail(_job):
        raise AssertionError("the gains were computed again")

    monkeypatch.setattr(apply, "_tracking", fail)


def test_a_second_design_takes_the_same_gains_from_the_cache(inputs, tmp_path, monkeypatch):
    fresh = _gains(inputs, None)
    first = _gains(inputs, tmp_path)
    assert _same(first, fresh)
    assert len(list((tmp_path / FOLDER).glob("*.npz"))) == 1
    _no_riccati(monkeypatch)
    assert _same(_gains(inputs, tmp_path), fresh)


def test_other_weights_never_take_the_entry(inputs, tmp_path):
    _gains(inputs, tmp_path)
    stiff = load_design("paper").with_values({"tracking.r": 0.05})
    other = _gains(inputs, tmp_path, stiff)
    assert len(list((tmp_path / FOLDER).glob("*.npz"))) == 2
    assert not np.array_equal(other.K_d, _gains(inputs, None).K_d)


def test_a_damaged_entry_is_refused_and_computed_again(inputs, tmp_path):
    fresh = _gains(inputs, tmp_path)
    [entry] = (tmp_path / FOLDER).glob("*.npz")
    good = entry.read_bytes()
    data = bytearray(good)
    data[len(data) // 2] ^= 0xFF
    entry.write_bytes(bytes(data))
    again = _gains(inputs, tmp_path)
    assert _same(again, fresh)
    assert entry.read_bytes() == good  # the damaged file replaced by a valid one
    assert len(list((tmp_path / FOLDER).glob("*.npz"))) == 1
