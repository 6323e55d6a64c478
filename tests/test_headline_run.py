"""The README's headline run, `rdip run --out DIR` (profile 'rig', default seed), end to end
through `rdip.cli.main.main`: the outcome of the 65 s tour checked from the files it writes.

Marked slow: a cold solve of the 12 transitions takes about a minute on 2 cores.
"""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from rdip.cli.main import main
from rdip.core.equilibria import wrap_angle
from rdip.experiment.flight.loop import MODES, SUCCESS_TOL
from rdip.feedforward.catalogue import load_catalogue

pytestmark = pytest.mark.slow

CAT = load_catalogue()
DT = 1e-3
CYCLE = 5.0  # s: each transition starts a 5 s cycle; the tour opens with a 5 s hold of EP0
TOUR_S = CYCLE * (len(CAT) + 1)  # 65 s
THETA_MARGIN = 0.5  # rad: TransitionController's default safety margin on |theta|
STATES = ("theta", "alpha", "beta", "theta_dot", "alpha_dot", "beta_dot", "int_theta")


@pytest.fixture(scope="module")
def headline(tmp_path_factory, solve_cache):
    out_dir = tmp_path_factory.mktemp("headline") / "run"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["run", "--out", str(out_dir), "--cache", str(solve_cache)])
    return rc, out.getvalue(), err.getvalue(), out_dir


@pytest.fixture(scope="module")
def experiment(headline):
    path = headline[3] / "experiment.csv"
    with path.open() as f:
        names = f.readline().rstrip("\n").split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {n: data[:, i] for i, n in enumerate(names)}


def test_headline_run_succeeds_on_every_transition(headline):
    rc, out, err, out_dir = headline
    assert rc == 0, err[-3000:]
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["success"] is True and summary["fault"] is None
    assert summary["profile"]["name"] == "rig" and summary["seed"] == 1
    assert summary["plant"] == "builtin"
    assert summary["plant_params_hash"] != summary["params_hash"]  # the rig is mismatched
    trs = summary["transitions"]
    assert [t["number"] for t in trs] == [tr.number for tr in CAT]
    for t in trs:
        assert t["success"] is True and t["faulted"] is False, t
        assert t["last_second_max_error_rad"] < SUCCESS_TOL, t
    assert f"{len(CAT)}/{len(CAT)} transitions succeeded" in out
    assert (out_dir / "report.html").stat().st_size > 10_000
    assert "<html" in (out_dir / "report.html").read_text()[:1000].lower()


def test_the_log_covers_the_tour_and_every_cycle_ends_at_its_target(experiment):
    """Recomputed from experiment.csv, not taken from the summary: over the last second of each
    transition's 5 s cycle both pendulums are within SUCCESS_TOL of the target EP (mod 2 pi)."""
    t = experiment["t"]
    assert t.size == round(TOUR_S / DT)
    np.testing.assert_allclose(t, np.arange(t.size) * DT, rtol=0, atol=1e-9)
    assert not np.any(experiment["mode"] == MODES.index("fault"))
    for i, tr in enumerate(CAT):
        start = round((CYCLE * (i + 1)) / DT)
        n = round(tr.T / DT)
        active = experiment["transition"][start : start + n]
        np.testing.assert_array_equal(active, tr.number)
        last = slice(start + round((CYCLE - 1.0) / DT), start + round(CYCLE / DT))
        for j, name in ((1, "alpha"), (2, "beta")):
            err = wrap_angle(experiment[f"{name}_true"][last] - tr.xT[j])
            assert np.abs(err).max() < SUCCESS_TOL, (tr.number, name, np.abs(err).max())


def test_the_arm_stays_within_its_limit_plus_the_safety_margin(experiment):
    """Per phase: the hold before transition i and transition i obey transition i's theta
    limit; the true |theta| never exceeds it by more than the controller's margin."""
    t, theta = experiment["t"], experiment["theta_true"]
    limit = np.full(t.size, CAT.transitions[-1].limits.theta_max)  # the closing hold
    for i, tr in enumerate(CAT):
        end = round((CYCLE * (i + 1) + tr.T) / DT)
        begin = 0 if i == 0 else round((CYCLE * i + CAT.transitions[i - 1].T) / DT)
        limit[begin:end] = tr.limits.theta_max
    assert np.all(np.abs(theta) <= limit + THETA_MARGIN)
    # The arm really travels: the tour uses a good part of its range.
    assert np.abs(theta).max() > 0.5 * CAT.transitions[0].limits.theta_max


@pytest.mark.parametrize("tr", CAT.transitions, ids=lambda tr: f"T{tr.number:02d}")
def test_trajectory_files_start_and_end_at_the_catalogue_states(headline, tr):
    out_dir = headline[3]
    path = out_dir / f"transition_{tr.number:02d}.csv"
    with path.open() as f:
        header = f.readline().rstrip("\n").split(",")
    assert header == ["t", *STATES, "u"]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(tr.T, abs=1e-12)
    np.testing.assert_allclose(data[0, 1:8], tr.x0, rtol=0, atol=1e-8)
    np.testing.assert_allclose(data[-1, 1:8], tr.xT, rtol=0, atol=1e-8)
