"""Monte Carlo executors (rdip.experiment.studies.executors, docs/reference/scaling.md): the same seeds give
bit-identical trials on serial, the local process pool and a local Dask cluster; a malformed
--scheduler is refused at parse time; a trial that raises is named in one line.

A small study keeps this cheap: the two-transition tour 11, 12 (15 s instead of 65 s, ~0.5 s a
trial), solved once with the quick settings of test_export_runfolder into the session's
solve cache.
"""

from __future__ import annotations

import operator
import sys

import numpy as np
import pytest

from rdip.cli.main import main
from rdip.core.errors import RdipError
from rdip.core.params import Params
from rdip.experiment.studies import montecarlo as mc
from rdip.experiment.studies.executors import Scheduler, parse_scheduler, run_jobs
from support import TWO

LEVEL, TRIALS = 5.0, 4


@pytest.fixture(scope="module")
def study(solve_cache, tmp_path_factory):
    """(catalogue file, solved items, TrialInputs) of the tour 11, 12 on the rig profile."""
    from rdip.feedback.schedule import build_schedule
    from rdip.feedforward.batch import solve_transitions
    from rdip.feedforward.catalogue import load_catalogue
    from rdip.feedforward.pipeline import SolverSettings
    from rdip.feedforward.verify import Tolerances
    from rdip.rig.plant import get_profile

    path = tmp_path_factory.mktemp("scaling") / "two.toml"
    path.write_text(TWO)
    cat, params = load_catalogue(path), Params()
    # one start, one transcription, a loose mesh: as support.two_transition_result
    loose = Tolerances(dynamics_tol=2e-3, window_tol=2e-3)
    settings = SolverSettings(explore=("hermite-simpson",), starts=0, tol=loose, search="full")
    items = solve_transitions(list(cat), params, settings, solve_cache, 1, progress=lambda m: None)
    trajs = {it.stored.number: it.stored.knots for it in items}
    schedule = build_schedule(cat, trajs, params, quantised=True)
    inputs = mc.TrialInputs(schedule, params, get_profile("rig"), cat.transitions[0].x0, 0)
    return path, items, inputs


def _run(inputs, scheduler: str, workers: int = 2, trials: int = TRIALS, progress=None):
    s = inputs
    return mc.run_montecarlo(
        s.schedule,
        s.params,
        s.profile,
        s.x0,
        [LEVEL],
        trials,
        s.seed,
        workers,
        progress=progress or (lambda m: None),
        scheduler=scheduler,
    )


def _figures(r: mc.TrialResult) -> tuple:
    return (r.level, r.trial, r.fault, r.success.tobytes(), r.max_error.tobytes())


def test_the_same_seeds_give_identical_trials_on_every_executor(study):
    _, _, inputs = study
    lines: list[str] = []
    serial = _run(inputs, "serial")
    assert [r.trial for r in serial] == list(range(TRIALS))
    # the figures vary from trial to trial: a trial does not just repeat one draw
    assert len({r.max_error.tobytes() for r in serial}) == TRIALS
    for name in ("local", "local-dask"):
        got = _run(inputs, name, progress=lines.append)
        assert [_figures(r) for r in got] == [_figures(r) for r in serial], name
    # progress: done / total and the rate, the last line complete
    assert any(line.strip().startswith(f"{TRIALS}/{TRIALS} tours (100 %)") for line in lines)
    assert all("tours/s" in line for line in lines if "/" in line.split()[0])
    assert any("sent once to each" in line for line in lines)  # Dask: inputs scattered once


def test_a_running_scheduler_by_address_and_by_file_gives_the_same_trials(study, tmp_path):
    """What `dask scheduler` + `dask worker` give, here a LocalCluster started by the test."""
    import logging

    import distributed

    _, _, inputs = study
    serial = [_figures(r) for r in _run(inputs, "serial")]
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=logging.ERROR
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        path = tmp_path / "scheduler.json"
        client.write_scheduler_file(str(path))
        for target in (cluster.scheduler_address, str(path)):
            assert [_figures(r) for r in _run(inputs, target)] == serial, target


@pytest.mark.parametrize("scheduler", ["serial", "local", "local-dask"])
def test_a_trial_that_raises_is_named_in_one_line(study, monkeypatch, scheduler):
    _, _, inputs = study
    real = mc._trial

    def failing(s, job):  # a closure: forked into the pool, pickled by value for Dask
        if job[1] == 2:
            raise RuntimeError("boom\nsecond line")
        return real(s, job)

    monkeypatch.setattr(mc, "_trial", failing)
    with pytest.raises(RdipError) as e:
        _run(inputs, scheduler)
    msg = str(e.value)
    assert msg == "trial 2 at +-5 % (seed 0) failed: RuntimeError: boom second line"


@pytest.mark.parametrize("scheduler", ["serial", "local", "local-dask"])
def test_results_come_in_job_order_whatever_the_completion_order(scheduler):
    jobs = [3.0, 1.0, 2.0, 0.5, 8.0, 4.0, 1.5]
    got = run_jobs(operator.truediv, 12.0, jobs, parse_scheduler(scheduler), 2, str, batch=2)
    assert got == [12.0 / j for j in jobs]
    with pytest.raises(RdipError, match=r"^job 0.0 failed: ZeroDivisionError: float division"):
        run_jobs(
            operator.truediv, 1.0, [1.0, 0.0, 2.0], parse_scheduler(scheduler), 2, "job {}".format
        )


def _dies_once(marker):
    """fn(shared, job) = shared / job, but job 2 kills its worker process the first time."""

    def fn(shared, job):
        import os

        if job == 2.0 and not marker.exists():
            marker.touch()
            os._exit(1)  # as a worker killed by the OOM killer or a lost node
        return shared / job

    return fn


def test_a_lost_worker_is_retried_by_dask_and_refused_by_the_pool(tmp_path):
    jobs = [1.0, 2.0, 4.0, 8.0]
    dask_fn = _dies_once(tmp_path / "dask")
    got = run_jobs(dask_fn, 8.0, jobs, parse_scheduler("local-dask"), 2, str, batch=1)
    assert got == [8.0, 4.0, 2.0, 1.0] and (tmp_path / "dask").exists()
    with pytest.raises(RdipError, match=r"^a worker process of the local pool died"):
        run_jobs(
            _dies_once(tmp_path / "pool"), 8.0, jobs, parse_scheduler("local"), 2, str, batch=1
        )


BAD = [
    "tcp://host",  # no port
    "tcp://:8786",  # no host
    "tcp://host:0",
    "tcp://host:99999",
    "udp://host:8786",
    "tcp:/host:8786",
    "host:8786",  # no scheme: taken as a scheduler file, which does not exist
    "locl",
    "",
]


@pytest.mark.parametrize("text", BAD)
def test_a_malformed_scheduler_is_refused_before_solving(capsys, monkeypatch, text):
    import rdip.feedforward.batch

    def solver(*a, **k):
        raise AssertionError("solving started")

    monkeypatch.setattr(rdip.feedforward.batch, "solve_transitions", solver)
    with pytest.raises(SystemExit) as e:
        main(["montecarlo", "--trials", "1", "--no-cache", "--scheduler", text])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2
    assert err.startswith("rdip: error: argument --scheduler: expected local, serial")
    assert "\n" not in err and repr(text) in err


def test_good_schedulers_parse(tmp_path):
    assert parse_scheduler("local") == Scheduler("local")
    assert parse_scheduler("tcp://10.0.0.5:8786") == Scheduler("address", "tcp://10.0.0.5:8786")
    assert parse_scheduler("tls://[::1]:8786").kind == "address"
    f = tmp_path / "scheduler.json"
    f.write_text('{"address": "tcp://127.0.0.1:8786"}')
    assert parse_scheduler(str(f)) == Scheduler("file", str(f))


def test_without_dask_a_dask_scheduler_says_what_to_install(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    assert parse_scheduler("serial").kind == "serial"  # the others do not need it
    with pytest.raises(SystemExit):
        main(["montecarlo", "--scheduler", "local-dask"])
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "pip install 'rdip[dask]'" in err


def test_an_unreachable_scheduler_is_one_line(capsys, study, monkeypatch):
    """A well-formed address nobody listens at: one line after the connect timeout."""
    import socket

    import rdip.experiment.studies.executors as ex

    with socket.socket() as s:  # a free port, closed again: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(ex, "CONNECT_TIMEOUT_S", 2)
    inputs = study[2]
    with pytest.raises(RdipError, match=r"^cannot reach the Dask scheduler tcp://127"):
        _run(inputs, f"tcp://127.0.0.1:{port}")


@pytest.mark.slow  # ~30 s: a local Dask cluster started by the CLI
def test_the_cli_runs_a_study_on_a_scheduler(study, monkeypatch, capsys):
    """`rdip montecarlo --scheduler serial` end to end; a failing trial exits 2 in one line."""
    import rdip.feedforward.batch

    path, items, _ = study
    monkeypatch.setattr(rdip.feedforward.batch, "solve_transitions", lambda *a, **k: items)
    argv = ["montecarlo", "--catalogue", str(path), "--trials", "2", "--no-cache"]
    assert main([*argv, "--scheduler", "serial"]) == 0
    cap = capsys.readouterr()
    assert "serial, in this process" in cap.err and "2/2 tours (100 %)" in cap.err
    assert "success rate [%] per transition, 2 tours per level" in cap.out

    real = mc._trial
    monkeypatch.setattr(
        mc,
        "_trial",
        lambda s, job: real(s, job) if job[1] != 1 else np.linalg.inv(np.zeros((2, 2))),
    )
    assert main([*argv, "--scheduler", "serial"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == "rdip: error: trial 1 at +-5 % (seed 0) failed: LinAlgError: Singular matrix"


def test_workers_of_other_versions_are_refused():
    """Another NumPy or rdip on a worker may change a seeded trial's figures: refused."""
    import rdip.experiment.studies.executors as ex

    class Client:
        def __init__(self, versions):
            self.versions = versions

        def run(self, fn):
            return {"tcp://10.0.0.7:40000": self.versions}

    mine = ex._versions()
    assert ex._check_versions(Client(mine)) == {"tcp://10.0.0.7:40000": mine}
    other = {**mine, "numpy": "1.26.0"}
    with pytest.raises(
        RdipError, match=r"worker tcp://10\.0\.0\.7:40000 runs numpy 1\.26\.0 \(here"
    ):
        ex._check_versions(Client(other))


def test_a_broken_scheduler_file_is_refused(tmp_path, capsys):
    bad = tmp_path / "scheduler.json"
    for text in ("not json", '{"id": 1}', '{"address": "nowhere"}'):
        bad.write_text(text)
        with pytest.raises(SystemExit):
            main(["montecarlo", "--scheduler", str(bad)])
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and f"{bad}: not a" in err and "Dask scheduler file" in err
