"""Integrity of what rdip reads back (issue 11, items 2 and 3): the solve cache and run folders.

A cache entry is used only when its checksums match and the independent re-check passes on the
stored data; anything else is one warning line and a new solve, never a traceback and never a
flown trajectory. Entries are stored as each transition is verified, by writers that never
collide. `export`, the report, `animate` and `identify --params RUN/params.toml` refuse a run
folder whose files changed or disagree, naming the file. Hypothesis fuzzes both loaders: they
accept or raise an RdipError naming the file, nothing else.

Small and fast on purpose: transitions 11 and 12 of the paper's catalogue solved once each with
one start, one transcription and a loose mesh tolerance (~1 s each), and the shared two-transition
run folder of tests/test_export_runfolder.py.
"""

from __future__ import annotations

import errno
import json
import multiprocessing as mp
import os
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rdip.feedforward.batch as batch
from rdip.cli.main import main
from rdip.core.errors import RdipError
from rdip.core.marker import MARKER, folder_problems, read_marker, write_marker
from rdip.core.params import Params
from rdip.experiment.records import gains as rg
from rdip.experiment.records import layout as rf
from rdip.experiment.records.run import check_run_file
from rdip.experiment.report.page import build_report
from rdip.export.tables import RunFolderError, load_run_folder
from rdip.feedforward.batch import solve_transitions
from rdip.feedforward.cache import KIND, SolveCache, cache_key, default_cache_dir, open_cache
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.files import (
    TrajectoryFileError,
    csv_name,
    read_trajectory,
    sidecar_name,
    write_trajectory,
)
from rdip.feedforward.pipeline import SolveError, SolverSettings
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.verify import Tolerances
from rdip.viz.animation import load_run

CAT = load_catalogue()
LOOSE = SolverSettings(
    explore=("hermite-simpson",),
    starts=0,
    tol=Tolerances(dynamics_tol=2e-3, window_tol=2e-3),
    search="full",
)
# Small by default (the three fuzz tests add ~20 s); RDIP_FUZZ_EXAMPLES=2000 for a deep run.
FUZZ = settings(
    max_examples=int(os.environ.get("RDIP_FUZZ_EXAMPLES", "50")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def key_of(number: int) -> str:
    return cache_key(Params(), CAT.get(number), {**LOOSE.as_dict(), "min_time": False})


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    """A cache holding transitions 11 and 12, each solved alone (no reverse pass, so that a
    re-solve reproduces it exactly)."""
    root = tmp_path_factory.mktemp("integrity") / "cache"
    for n in (11, 12):
        solve_transitions([CAT.get(n)], Params(), LOOSE, root, 1, progress=lambda _m: None)
    return root


@pytest.fixture
def cache(solved, tmp_path) -> Path:
    """A private copy of the solved cache."""
    shutil.copytree(solved, tmp_path / "cache")
    return tmp_path / "cache"


def entry(cache: Path, number: int) -> Path:
    return cache / key_of(number)


def run(cache, numbers=(11,), settings=LOOSE):
    """solve_transitions with the cache; (items, every progress line, the warning lines)."""
    lines: list[str] = []
    trs = [CAT.get(n) for n in numbers]
    items = solve_transitions(trs, Params(), settings, cache, 1, progress=lines.append)
    return items, lines, [m for m in lines if m.startswith("warning:")]


def edit_sidecar(folder: Path, number: int, change) -> None:
    side = folder / sidecar_name(number)
    meta = json.loads(side.read_text())
    change(meta)
    side.write_text(json.dumps(meta))


def resign_entry(folder: Path, number: int) -> None:
    """What a user who edits an entry and recomputes its manifest would do."""
    write_marker(folder, KIND, {"key": folder.name, "transition": number})


def resample_csv(folder: Path, number: int) -> None:
    """Rewrite the CSV as the sidecar's knots sampled (an edit consistent across both files)."""
    meta = json.loads((folder / sidecar_name(number)).read_text())
    kn = meta["knots"]
    p = Params()
    knots = Trajectory.from_knots(kn["kind"], kn["t"], kn["x"], kn["u"], p, kn["u_mid"])
    write_trajectory(folder, number, knots.sample(meta["sample_rate_hz"], p), meta)


def original(solved: Path, number: int):
    return read_trajectory(entry(solved, number) / csv_name(number), Params(), CAT.get(number))


def assert_resolved(items, lines, warnings, solved, reason: str, number: int = 11) -> None:
    """Not flown: one warning naming the entry and `reason`, a new solve (equal to the original
    one), and the entry replaced by it (valid again)."""
    assert len(warnings) == 1, lines
    assert key_of(number) in warnings[0] and f"(transition {number})" in warnings[0], warnings
    assert reason in warnings[0], warnings[0]
    assert "\n" not in warnings[0] and "solving it again" in warnings[0]
    (item,) = items
    assert not item.from_cache
    good = original(solved, number)
    np.testing.assert_allclose(item.stored.knots.x, good.knots.x, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(item.stored.sampled.t, good.sampled.t)


# ---- the cache: a good entry ------------------------------------------------------------------


def test_a_good_entry_is_used_after_its_checks(cache, solved):
    items, lines, warnings = run(cache)
    assert warnings == [] and items[0].from_cache
    assert "from cache" in lines[0] and "checksums and re-check" in lines[0]
    good = original(solved, 11)
    np.testing.assert_array_equal(items[0].stored.knots.x, good.knots.x)
    marker = read_marker(entry(cache, 11))
    assert marker["kind"] == KIND and marker["key"] == key_of(11) and marker["transition"] == 11
    assert sorted(marker["files"]) == [csv_name(11), sidecar_name(11)]
    assert folder_problems(entry(cache, 11), KIND) == []


# ---- the cache: corrupted entries are never flown ---------------------------------------------


def _move_knot(meta: dict) -> None:
    meta["knots"]["x"][40][1] += 1.0  # alpha of an interior knot, by 1 rad


@pytest.mark.parametrize(
    "how, reason",
    [
        ("edited", "transition_11.json: changed since it was stored (checksum mismatch)"),
        ("re-signed", "its rows are not the knots of transition_11.json"),
        ("consistent", "fails the re-check: dynamics error"),
    ],
)
def test_a_knot_moved_by_1_rad_is_never_flown(cache, solved, how, reason):
    """Issue 11 item 2: one knot of a cached solution moved by 1 rad. Edited: the checksum.
    Re-signed (the manifest recomputed): the CSV no longer is the knots' interpolant. The CSV
    rewritten to match and re-signed: the independent re-check (dynamics between the knots)."""
    e = entry(cache, 11)
    edit_sidecar(e, 11, _move_knot)
    if how == "consistent":
        resample_csv(e, 11)
    if how != "edited":
        resign_entry(e, 11)
    items, lines, warnings = run(cache)
    assert_resolved(items, lines, warnings, solved, reason)
    # the new solve replaced the entry: valid again, used by the next run
    assert folder_problems(e, KIND) == []
    items, _, warnings = run(cache)
    assert items[0].from_cache and warnings == []


@pytest.mark.parametrize(
    "change, reason",
    [
        (lambda m: m.update(cost=-5.0), "field 'cost' = -5 is not 0 T + 1 * integral"),
        (
            lambda m: m.update(cost=-5.0, energy=-5.0),
            "field 'energy' must be a finite number >= 0, got -5.0",
        ),
        (lambda m: m.update(cost=1.0, energy=1.0), "field 'energy' = 1 is not the integral"),
    ],
)
def test_a_cost_of_minus_5_is_rejected(cache, solved, change, reason):
    """Issue 11 item 2: the cached cost set to -5 (re-signed, so that it is the cost check and
    not the checksum that refuses it): the cost is recomputed from the knots."""
    e = entry(cache, 11)
    edit_sidecar(e, 11, change)
    resign_entry(e, 11)
    items, lines, warnings = run(cache)
    assert_resolved(items, lines, warnings, solved, reason)
    assert 100 < items[0].stored.cost < 10_000


def _drop(key):
    return lambda m: m.pop(key)


@pytest.mark.parametrize(
    "change, reason",
    [
        (_drop("verification"), "field 'verification' is missing"),
        (lambda m: m.update(knots=None), "field 'knots' must be an object, got null"),
        (lambda m: m["knots"].update(x=None), "field 'knots.x' must be a list of 81 rows"),
        (lambda m: m.update(transition=[11]), "field 'transition' must be an object"),
        (lambda m: m["transition"].update(number="11"), "'transition.number' must be an integer"),
        (lambda m: m["verification"].update(passed=False), "its verification did not pass"),
        (lambda m: m.update(n_segments=True), "field 'n_segments' must be an integer >= 1"),
    ],
)
def test_a_sidecar_of_the_wrong_shape_is_rejected_cleanly(cache, solved, change, reason):
    """Issue 11 item 2: right JSON syntax, wrong shape (no `verification`, knots null, ...):
    one warning, a new solve, and the next run uses the new entry (no KeyError ever)."""
    e = entry(cache, 11)
    edit_sidecar(e, 11, change)
    resign_entry(e, 11)
    items, lines, warnings = run(cache)
    assert_resolved(items, lines, warnings, solved, reason)
    items, _, warnings = run(cache)
    assert items[0].from_cache and warnings == []


def _replace(path: Path, make) -> None:
    path.unlink()
    make(path)


@pytest.mark.parametrize(
    "damage, reason",
    [
        (lambda e: (e / MARKER).unlink(), "has no checksum manifest"),
        (lambda e: (e / MARKER).write_text("{"), "unreadable"),
        (lambda e: (e / csv_name(11)).unlink(), "transition_11.csv: missing"),
        (lambda e: (e / csv_name(11)).write_bytes(b""), "transition_11.csv: changed"),
        (lambda e: shutil.rmtree(e) or e.write_text("x"), "not a cache entry folder"),
        # a FIFO would block every later run in open(); a link is never followed
        (
            lambda e: _replace(e / csv_name(11), os.mkfifo),
            "transition_11.csv: is not a regular file",
        ),
        (
            lambda e: _replace(e / csv_name(11), lambda p: p.symlink_to("/etc/hostname")),
            "transition_11.csv: is a symbolic link",
        ),
    ],
)
def test_a_broken_entry_is_re_solved(cache, solved, damage, reason):
    damage(entry(cache, 11))
    items, lines, warnings = run(cache)
    assert_resolved(items, lines, warnings, solved, reason)
    assert folder_problems(entry(cache, 11), KIND) == []


# ---- the cache: stored as each transition is verified ----------------------------------------


@pytest.mark.parametrize("failure", [SolveError, KeyboardInterrupt])
def test_each_solve_is_stored_as_it_is_verified(tmp_path, monkeypatch, failure):
    """Issue 11 item 2: transition 12 fails (or Ctrl-C during its solve) after 11 was solved:
    11 is in the cache, valid, and the next run takes it from there."""
    real = batch.solve_transition

    def solve(problem, *a, **k):
        if problem.transition.number == 12:
            raise failure("transition 12: no verified solution (injected)")
        return real(problem, *a, **k)

    monkeypatch.setattr(batch, "solve_transition", solve)
    cache = tmp_path / "cache"
    with pytest.raises(failure):
        run(cache, (11, 12))
    assert [p.name for p in cache.iterdir()] == [key_of(11)]
    assert folder_problems(entry(cache, 11), KIND) == []
    monkeypatch.setattr(batch, "solve_transition", real)
    items, _, warnings = run(cache, (11,))
    assert items[0].from_cache and warnings == []


def test_the_reverse_pass_replaces_an_entry_with_its_better_solve(tmp_path):
    """Solved together, 11 and 12 are each stored after the first pass, and again when the
    reverse pass improves one: the entry holds the solve the batch returned."""
    cache = tmp_path / "cache"
    items, lines, _ = run(cache, (11, 12))
    for it in items:
        n = it.stored.number
        e = entry(cache, n)
        assert folder_problems(e, KIND) == []
        w = tmp_path / f"written{n}"
        w.mkdir()
        write_trajectory(w, n, it.stored.sampled, it.stored.meta)
        for name in (csv_name(n), sidecar_name(n)):
            assert (e / name).read_bytes() == (w / name).read_bytes(), name
    improved = [m for m in lines if "reverse pass improved" in m]
    assert len(improved) <= 2  # which ones improve is the solver's; the entries follow it


# ---- the cache: concurrent writers -------------------------------------------------------------


def _store_many(root: str, key: str, source: str, times: int) -> None:
    lines: list[str] = []
    cache = SolveCache(Path(root), lines.append)
    for _ in range(times):
        if not cache.store(key, Path(source), 11):
            raise SystemExit(f"store failed: {lines}")
    if lines:
        raise SystemExit(f"warnings: {lines}")


def test_two_threads_and_a_reader_on_the_same_entry(solved, tmp_path):
    """Two writers store the same entry 100 times each while a reader looks it up: no writer
    fails, the reader gets the entry or nothing (never a mix of two, never a warning), and the
    entry is valid afterwards."""
    root = tmp_path / "cache"
    root.mkdir()
    source = entry(solved, 11)
    errors: list[BaseException] = []
    found: list[bool] = []
    reader_lines: list[str] = []
    done = threading.Event()

    def writer():
        try:
            _store_many(str(root), key_of(11), str(source), 100)
        except BaseException as e:  # collected and asserted below
            errors.append(e)

    def reader():
        cache = SolveCache(root, reader_lines.append)
        problem = TransitionProblem(CAT.get(11), Params())
        while not done.is_set():
            found.append(cache.lookup(key_of(11), problem, LOOSE) is not None)

    threads = [threading.Thread(target=writer) for _ in range(2)]
    r = threading.Thread(target=reader)
    r.start()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    done.set()
    r.join()
    assert errors == [] and reader_lines == []
    assert any(found)
    assert sorted(p.name for p in root.iterdir()) == [key_of(11)]  # no leftovers
    assert folder_problems(root / key_of(11), KIND) == []
    items, _, warnings = run(root)
    assert items[0].from_cache and warnings == []


def test_two_processes_storing_the_same_entry(solved, tmp_path):
    """The issue's race (FileNotFoundError in 46 % of tries on a fixed temporary name): two
    processes storing the same entry 100 times each, every store succeeds."""
    root = tmp_path / "cache"
    root.mkdir()
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    args = (str(root), key_of(11), str(entry(solved, 11)), 100)
    procs = [ctx.Process(target=_store_many, args=args) for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    assert sorted(p.name for p in root.iterdir()) == [key_of(11)]
    assert folder_problems(root / key_of(11), KIND) == []
    items, _, warnings = run(root)
    assert items[0].from_cache and warnings == []


# ---- the cache: one that cannot be used --------------------------------------------------------


def test_a_read_only_cache_is_read_but_not_written(cache, solved, monkeypatch):
    """Storing fails (a read-only cache; as root chmod does not stop writes, so the rename into
    the cache is made to fail): one warning, the run goes on, the cache is left as it was; the
    entries there are still used."""
    shutil.rmtree(entry(cache, 12))
    real = os.rename

    def rename(a, b, *args, **kw):
        if str(b).startswith(str(cache)):
            raise PermissionError(errno.EROFS, "Read-only file system", str(b))
        return real(a, b, *args, **kw)

    monkeypatch.setattr(os, "rename", rename)
    items, lines, warnings = run(cache, (11, 12))
    assert [it.from_cache for it in items] == [True, False]
    assert len(warnings) == 1 and "cannot store transition 12 in the solve cache" in warnings[0], (
        lines
    )
    assert "Read-only file system" in warnings[0] and "continuing without storing" in warnings[0]
    assert sorted(p.name for p in cache.iterdir()) == [key_of(11)]  # nothing half-written


@pytest.mark.skipif(os.geteuid() == 0, reason="as root, file modes do not stop writes")
def test_a_read_only_cache_folder(cache):
    shutil.rmtree(entry(cache, 12))
    cache.chmod(0o555)
    try:
        items, _, warnings = run(cache, (11, 12))
    finally:
        cache.chmod(0o755)
    assert [it.from_cache for it in items] == [True, False]
    assert len(warnings) == 1 and "cannot store" in warnings[0]


def test_a_cache_under_a_regular_file(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    items, lines, warnings = run(blocker / "cache")
    assert len(warnings) == 1 and "cannot be created" in warnings[0], lines
    assert "solving without a cache" in warnings[0] and not items[0].from_cache
    assert blocker.read_text() == "not a folder"


def test_rdip_cache_pointing_at_a_file(tmp_path, monkeypatch):
    """Issue 11 item 5: `RDIP_CACHE` set to a file: one warning, no cache, the solve goes on,
    the file untouched."""
    target = tmp_path / "notes.txt"
    target.write_text("a user's file")
    monkeypatch.setenv("RDIP_CACHE", str(target))
    items, lines, warnings = run(default_cache_dir())
    assert warnings == [
        f"warning: the solve cache {target} ($RDIP_CACHE) is not a folder (a file?); solving "
        "without a cache"
    ]
    assert not items[0].from_cache and target.read_text() == "a user's file"
    assert open_cache(target, lines.append) is None


def test_rdip_cache_pointing_at_a_file_on_the_command_line(tmp_path, monkeypatch, capsys):
    target = tmp_path / "notes.txt"
    target.write_text("a user's file")
    monkeypatch.setenv("RDIP_CACHE", str(target))
    monkeypatch.chdir(tmp_path)
    argv = ["solve", "--transition", "11", "--transcription", "hermite-simpson"]
    rc = main([*argv, "--starts", "0", "--tol", "2e-3", "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "warning: the solve cache" in err and "($RDIP_CACHE) is not a folder" in err
    assert "Traceback" not in err and target.read_text() == "a user's file"


# ---- run folders -------------------------------------------------------------------------------


@pytest.fixture
def folder(two_transition, tmp_path) -> Path:
    """A private copy of the two-transition run folder (transitions 11 and 12)."""
    shutil.copytree(two_transition()[1], tmp_path / "run")
    return tmp_path / "run"


def refused(folder: Path, match: str, reader=None) -> str:
    with pytest.raises(RunFolderError, match=match) as info:
        (reader or (lambda d: load_run_folder(d, lambda _m: None)))(folder)
    msg = str(info.value)
    assert "\n" not in msg and str(folder) in msg, msg
    return msg


def test_an_unchanged_run_folder_reads_without_a_warning(folder):
    lines: list[str] = []
    tables = load_run_folder(folder, lines.append)
    assert tables.order == [11, 12] and lines == []


def test_a_swapped_sidecar_is_refused(folder):
    """Issue 11 item 3 (transition_05.json swapped for transition_04.json; here 12 for 11):
    refused by the checksum, and, re-signed, because the sidecar is another transition's."""
    shutil.copy(folder / "transition_11.json", folder / "transition_12.json")
    refused(folder, r"transition_12\.json: changed since rdip wrote it \(checksum mismatch\)")
    write_marker(folder, rf.KIND)
    msg = refused(folder, r"transition_12\.json: is the sidecar of transition 11")
    assert "EP0 -> EP3" in msg and "not of transition 12" in msg
    # both files of 11 under 12's names: the same
    shutil.copy(folder / "transition_11.csv", folder / "transition_12.csv")
    write_marker(folder, rf.KIND)
    refused(folder, r"transition_12\.json: is the sidecar of transition 11")


def _set_theta(path: Path, row: int, value: float) -> None:
    lines = path.read_text().splitlines()
    fields = lines[row].split(",")
    fields[1] = repr(value)
    lines[row] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


def test_theta_99_in_a_trajectory_csv_is_refused(folder):
    """Issue 11 item 3: one theta set to 99 in transition_12.csv. Refused by the checksum; by
    the consistency with the knots when re-signed or without any marker; and when knots and
    CSV are both changed consistently, by the limit check."""
    _set_theta(folder / "transition_12.csv", 1200, 99.0)
    refused(folder, r"transition_12\.csv: changed since rdip wrote it")
    write_marker(folder, rf.KIND)
    refused(folder, r"transition_12\.csv: its rows are not the knots of transition_12\.json")
    (folder / MARKER).unlink()
    lines: list[str] = []
    with pytest.raises(RunFolderError, match=r"transition_12\.csv: its rows are not the knots"):
        load_run_folder(folder, lines.append)
    assert len(lines) == 1 and "no checksum manifest" in lines[0]
    # knots and samples changed together (and re-signed): theta exceeds its limit
    edit_sidecar(folder, 12, lambda m: m["knots"]["x"][40].__setitem__(0, 99.0))
    resample_csv(folder, 12)
    write_marker(folder, rf.KIND)
    msg = refused(folder, r"transition_12\.csv: theta reaches [0-9.]+ % of its limit")
    assert "transition_12.json (transition.limits)" in msg


@pytest.mark.parametrize(
    "damage, match",
    [
        (
            lambda f: edit_sidecar(f, 12, lambda m: m["transition"].update(end="EP2")),
            r"transition_12\.json: field 'transition.xT' is not the state of EP2",
        ),
        (
            lambda f: edit_sidecar(f, 12, lambda m: m["transition"]["xT"].__setitem__(1, 0.5)),
            r"transition_12\.json: field 'transition.xT' is not the state of EP0",
        ),
        (
            lambda f: shutil.copy(f / "transition_11_gains.json", f / "transition_12_gains.json"),
            r"transition_12_gains\.json: is the gains sidecar of transition 11",
        ),
        (
            lambda f: _edit_summary(f, lambda s: s["transitions"][1].update(duration_s=3.0)),
            r"transition_12\.json: T = 2\.5 s, but summary\.json flew transition 12 for 3 s",
        ),
        (
            lambda f: _edit_summary(f, lambda s: s["transitions"][1].update(number=7)),
            r"transition_07\.csv: no such trajectory file",
        ),
        (
            lambda f: edit_sidecar(f, 12, lambda m: m.update(sample_rate_hz=500.0)),
            r"transition_12\.csv: 2501 rows, but T = 2\.5 s at the sidecar's 500 Hz",
        ),
    ],
)
def test_inconsistent_run_files_are_refused_even_when_re_signed(folder, damage, match):
    damage(folder)
    refused(folder, "changed since rdip wrote it")
    write_marker(folder, rf.KIND)
    refused(folder, match)


def _edit_summary(folder: Path, change) -> None:
    doc = json.loads((folder / rf.SUMMARY).read_text())
    change(doc)
    (folder / rf.SUMMARY).write_text(json.dumps(doc))


def test_a_marker_of_another_kind_or_unreadable_is_refused(folder):
    write_marker(folder, "solve")
    refused(folder, "is an rdip 'solve' folder, not a run folder")
    (folder / MARKER).write_text("{")
    refused(folder, r"\.rdip-output\.json: unreadable")


def test_a_file_added_under_a_run_file_name_is_refused(folder):
    """A file rdip did not write (not in the manifest) is never read as the run's."""
    (folder / rf.gains_continuous_name(12)).write_text(rg.GAINS_HEADER + "\n0,1,2,3,4,5,6,7\n")
    refused(folder, r"transition_12_gains_continuous\.csv: not in the run folder's checksum")


def test_the_report_refuses_a_changed_folder(folder):
    _set_theta(folder / "transition_11.csv", 300, 99.0)
    refused(folder, r"transition_11\.csv: changed since", lambda d: build_report(d))
    write_marker(folder, rf.KIND)
    refused(folder, r"transition_11\.csv: its rows are not the knots", lambda d: build_report(d))


def test_animate_refuses_a_changed_experiment_log(folder, capsys):
    lines = (folder / rf.EXPERIMENT).read_text().splitlines()
    head = lines[0].split(",")
    i = head.index("transition")
    row = lines[6000].split(",")
    row[i] = "7"
    lines[6000] = ",".join(row)
    (folder / rf.EXPERIMENT).write_text("\n".join(lines) + "\n")
    refused(folder, r"experiment\.csv: changed since", lambda d: load_run(d, lambda _m: None))
    write_marker(folder, rf.KIND)
    refused(
        folder,
        r"experiment\.csv: flies transition 7, which summary\.json does not list",
        lambda d: load_run(d, lambda _m: None),
    )
    out = folder.parent / "a.gif"
    assert main(["animate", "--run", str(folder), "--out", str(out), "--renderer", "lines"]) == 2
    err = capsys.readouterr().err
    assert "experiment.csv: flies transition 7" in err and "Traceback" not in err
    assert not out.exists()


def test_identify_refuses_a_changed_params_toml_of_a_run_folder(folder, tmp_path, capsys):
    """`rdip identify --params RUN/params.toml`: the file is checked against the run folder's
    manifest before it is used (here before the recording is even read)."""
    from rdip.identify.reduced import MEASURED_FIELDS

    mass, com = (getattr(Params(), name) for name in MEASURED_FIELDS[1])
    argv = ["identify", str(tmp_path / "no-such-recording.csv"), "--pendulum", "1"]
    argv += ["--mass", str(mass), "--com", str(com), "--out", str(tmp_path / "p.toml")]
    argv += ["--params", str(folder / rf.PARAMS)]
    assert main(argv) == 2  # unchanged: accepted, then the missing recording is the error
    err = capsys.readouterr().err
    assert "no-such-recording.csv" in err and "params.toml" not in err
    Params().replace(M1=0.2).to_toml(folder / rf.PARAMS)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{folder / rf.PARAMS}: changed since rdip wrote it" in err, err
    assert err.count("\n") == 1 and not (tmp_path / "p.toml").exists()
    # an older run folder (no marker): a warning, and the summary's parameter hash
    (folder / MARKER).unlink()
    warnings: list[str] = []
    with pytest.raises(RunFolderError, match=r"params\.toml: has parameters .* records"):
        check_run_file(folder / rf.PARAMS, warnings.append)
    assert len(warnings) == 1 and "cannot be checked" in warnings[0]


def test_an_older_run_folder_is_read_with_one_warning(folder):
    """No marker (an rdip before the manifests): readable, with one warning line, and every
    consistency check (the theta-99 case above)."""
    (folder / MARKER).unlink()
    lines: list[str] = []
    assert load_run_folder(folder, lines.append).order == [11, 12]
    assert len(lines) == 1 and lines[0].startswith(f"warning: {folder}: no checksum manifest")
    lines.clear()
    assert load_run(folder, lines.append).showcase == 11 and len(lines) == 1


# ---- fuzzing -----------------------------------------------------------------------------------


def _paths(doc, prefix=()):
    """Every key path of a JSON document (lists: their first two items)."""
    if isinstance(doc, dict):
        items = doc.items()
    elif isinstance(doc, list):
        items = list(enumerate(doc))[:2]
    else:
        return
    for k, v in items:
        yield (*prefix, k)
        yield from _paths(v, (*prefix, k))


VALUES = st.sampled_from([None, "x", 0, -5, -5.0, 1e308, True, [], {}, [1, 2], {"a": 1}])
MUTATION = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1, exclude_max=True), st.integers(0, 255)),
    st.tuples(st.just("truncate"), st.floats(0, 1, exclude_max=True), st.just(0)),
    st.tuples(st.just("delete"), st.floats(0, 1, exclude_max=True), st.just(0)),
    st.tuples(st.just("retype"), st.floats(0, 1, exclude_max=True), VALUES),
)


def mutate(data: bytes, how) -> bytes:
    """A byte flip or truncation anywhere; for JSON also a field deleted or given another type
    (a random key path), for CSV a random row given another value instead."""
    kind, where, arg = how
    if kind == "flip":
        i = int(where * len(data))
        return data[:i] + bytes([arg if arg != data[i] else (arg + 1) % 256]) + data[i + 1 :]
    if kind == "truncate":
        return data[: int(where * len(data))]
    try:
        doc = json.loads(data)
    except ValueError:  # a CSV: a field of a random row replaced
        lines = data.decode().splitlines()
        i = 1 + int(where * (len(lines) - 1))
        fields = lines[i].split(",")
        fields[i % len(fields)] = json.dumps(arg) if kind == "retype" else ""
        lines[i] = ",".join(fields)
        return ("\n".join(lines) + "\n").encode()
    paths = list(_paths(doc))
    path = paths[int(where * len(paths))]
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    if kind == "delete":
        parent.pop(path[-1])
    else:
        parent[path[-1]] = arg
    return json.dumps(doc).encode()


def _names_the_file(msg: str, name: str) -> bool:
    stem = name.split(".")[0].replace("_gains", "")
    return name in msg or stem in msg or MARKER in msg


@FUZZ
@given(target=st.sampled_from(["csv", "json"]), how=MUTATION, resign=st.booleans())
def test_fuzz_cache_entries(solved, tmp_path, target, how, resign):
    """A damaged cache entry is used only when it is unchanged (or, re-signed, when it passes
    every check); otherwise exactly one warning naming it, and never an exception."""
    root = tmp_path / "fuzzcache"
    e = root / key_of(11)
    if not e.exists():
        shutil.copytree(entry(solved, 11), e)
    name = csv_name(11) if target == "csv" else sidecar_name(11)
    good = (entry(solved, 11) / name).read_bytes()
    bad = mutate(good, how)
    try:
        (e / name).write_bytes(bad)
        if resign:
            resign_entry(e, 11)
        lines: list[str] = []
        cache = SolveCache(root, lines.append)
        got = cache.lookup(key_of(11), TransitionProblem(CAT.get(11), Params()), LOOSE)
    finally:
        shutil.rmtree(e)
    if got is None:
        assert len(lines) == 1 and key_of(11) in lines[0] and "\n" not in lines[0], lines
    else:
        assert lines == []
        assert bad == good or resign
        if not resign:
            assert bad == good  # accepted unsigned: the checksums are necessarily unchanged


@FUZZ
@given(target=st.sampled_from(["csv", "json"]), how=MUTATION)
def test_fuzz_trajectory_files(solved, tmp_path, target, how):
    """The trajectory loader (rdip.feedforward.files) on damaged files: a StoredTrajectory or
    TrajectoryFileError / RdipError naming the file, nothing else."""
    folder = tmp_path / "traj"
    if not folder.exists():
        shutil.copytree(entry(solved, 11), folder)
    name = csv_name(11) if target == "csv" else sidecar_name(11)
    good = (entry(solved, 11) / name).read_bytes()
    (folder / name).write_bytes(mutate(good, how))
    try:
        read_trajectory(folder / csv_name(11), Params(), CAT.get(11))
    except (TrajectoryFileError, RdipError) as e:
        assert _names_the_file(str(e), name), str(e)
        assert "\n" not in str(e)
    finally:
        (folder / name).write_bytes(good)


RUN_TARGETS = ["transition_12.json", "transition_12.csv", "transition_12_gains.csv"]
RUN_TARGETS += ["transition_12_gains.json", "holds.json", "summary.json"]


@FUZZ
@given(target=st.sampled_from(RUN_TARGETS), how=MUTATION, resign=st.booleans())
def test_fuzz_run_folders(two_transition, tmp_path, target, how, resign):
    """`rdip export`'s loader on a run folder with one damaged file: accepted only when the file
    is unchanged (unsigned) or consistent (re-signed); otherwise RunFolderError / RdipError
    naming the file, one line; nothing else."""
    source = two_transition()[1]
    folder = tmp_path / "run"
    if not folder.exists():
        shutil.copytree(source, folder, ignore=shutil.ignore_patterns(rf.EXPERIMENT, "*.png"))
        shutil.copy(source / MARKER, folder)
    good = (source / target).read_bytes()
    bad = mutate(good, how)
    try:
        (folder / target).write_bytes(bad)
        if resign:
            write_marker(folder, rf.KIND)  # every file of the copy, the damaged one included
        load_run_folder(folder, lambda _m: None)
    except RdipError as e:
        msg = str(e)
        assert "\n" not in msg
        if resign:  # a consistency check: it names the file or the one it disagrees with
            assert str(folder) in msg, msg
        else:  # the checksum: it names the damaged file
            assert f"{folder / target}: changed since rdip wrote it" in msg, msg
    else:
        assert resign or bad == good
    finally:
        (folder / target).write_bytes(good)
        shutil.copy(source / MARKER, folder)


@pytest.mark.parametrize(
    "cut, match",
    [
        (
            lambda rows: rows[:3001],
            r"experiment\.csv: 3000 rows, but the 15 s tour of summary\.json has 15000 samples",
        ),
        (
            lambda rows: rows[:5000] + rows[5010:],
            r"experiment\.csv: row 5000 is at t = 5\.009 s, not 4\.999 s",
        ),
    ],
    ids=["truncated to the opening hold", "ten rows missing"],
)
def test_a_re_signed_truncated_or_gapped_log_is_refused_naming_it(folder, cut, match):
    """The log's time column must be the tour's whole 1 kHz grid (a run without a fault ends
    where the tour does): `rdip animate` refuses one cut short or with a gap."""
    path = folder / rf.EXPERIMENT
    path.write_text("\n".join(cut(path.read_text().splitlines())) + "\n")
    write_marker(folder, rf.KIND)
    refused(folder, match, lambda d: load_run(d, lambda _m: None))
