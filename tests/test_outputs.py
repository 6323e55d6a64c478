"""What rdip may write and replace (rdip.core.outputs, issue 11 cases 1, 4 and the early check of
case 5): `--out` folders and single-file outputs are refused with one line and exit code 2
before any computing, nothing is deleted, and `--force` overrides only what it says it does.

The CLI tests run from a scratch current folder with HOME and the default cache (RDIP_CACHE)
under tmp_path, and with the solver replaced by a stub that raises: a refusal must come before
solving (the real solve of the catalogue takes minutes); reaching the stub shows that a
location was accepted.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
from pathlib import Path

import numpy as np
import pytest

import rdip.experiment.tour.plan
import rdip.feedforward.batch
from rdip.cli.main import main
from rdip.core.errors import OutputError
from rdip.core.fileio import atomic_write_bytes, atomic_write_text
from rdip.core.guards import check_output_file, check_output_folder
from rdip.core.marker import MARKER, folder_problems, read_marker, write_marker
from rdip.core.outputs import output_folder
from rdip.core.params import Params

ROOT = os.geteuid() == 0


class Solving(Exception):
    """Raised by the solver stub: the command got past its output checks."""


@pytest.fixture
def place(tmp_path, monkeypatch):
    """A scratch layout: tmp/work (the current folder), tmp/home (HOME), tmp/var/cache (the
    default solve cache, with one entry), and the solver replaced by a stub that raises
    `Solving`."""
    work, home, cache = tmp_path / "work", tmp_path / "home", tmp_path / "var" / "cache"
    for d in (work, home, cache / "abc123"):
        d.mkdir(parents=True)
    (cache / "abc123" / "transition_01.csv").write_text("cached\n")
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("RDIP_CACHE", str(cache))
    monkeypatch.setenv("MPLCONFIGDIR", str(tmp_path / "mpl"))  # not under HOME: see `tree`

    def solver(*args, **kwargs):
        raise Solving

    monkeypatch.setattr(rdip.feedforward.batch, "solve_transitions", solver)
    monkeypatch.setattr(rdip.experiment.tour.plan, "solve_transitions", solver)
    return tmp_path


def tree(root: Path) -> dict[str, bytes | None]:
    """Every path below `root` with its bytes (None for folders), Matplotlib's cache `mpl`
    aside: to show that nothing changed."""
    return {
        p.relative_to(root).as_posix(): (None if p.is_dir() else p.read_bytes())
        for p in sorted(root.rglob("*"))
        if not p.is_symlink() and not p.is_fifo() and p.relative_to(root).parts[0] != "mpl"
    }


def refused(capsys, argv, *expected: str) -> str:
    """Run `rdip argv`: exit code 2, one line `rdip: error: ...` holding `expected`, no
    traceback; returns the line. Before any work: the `place` fixture's solver raises if it is
    called (no wall-clock bound needed to prove the refusal came first)."""
    code = main(argv)
    err = capsys.readouterr().err
    line = err.strip()
    assert code == 2, (code, err)
    assert line.startswith("rdip: error:") and "\n" not in line, err
    assert "Traceback" not in err
    for text in expected:
        assert text in line, (text, line)
    return line


# ---- `rdip solve | run | montecarlo --out DIR` ---------------------------------------------------

COMMANDS = {
    "solve": ["solve", "--all", "--no-cache", "--workers", "1"],
    "run": ["run", "--no-cache", "--workers", "1"],
    "montecarlo": ["montecarlo", "--trials", "1", "--no-cache", "--workers", "1"],
}


def _older_run(tmp: Path) -> Path:
    """A run folder of an rdip before the markers: summary.json with its version, no marker."""
    old = tmp / "work" / "old_run"
    old.mkdir()
    (old / "summary.json").write_text(json.dumps({"rdip_version": "0.1.0", "success": True}))
    (old / "experiment.csv").write_text("t,mode\n0,0\n")
    return old


def _thesis(tmp: Path) -> Path:
    d = tmp / "work" / "writing"
    d.mkdir()
    (d / "thesis.tex").write_text("\\chapter{Results}\n")
    return d


def _file(tmp: Path) -> Path:
    f = tmp / "work" / "notes.txt"
    f.write_text("my notes\n")
    return f


def _link(tmp: Path) -> Path:
    target = _thesis(tmp)
    link = tmp / "work" / "link"
    link.symlink_to(target, target_is_directory=True)
    return link


def _holds_input(tmp: Path) -> Path:
    d = tmp / "work" / "rigs"
    d.mkdir()
    Params().to_toml(d / "rig.toml")
    return d


# (name, make the --out, words of the message, --force may override)
FOLDER_CASES = [
    ("dot", lambda t: Path("."), "is the current folder", False),
    ("dotdot", lambda t: Path(".."), "is a folder above the current one", False),
    ("home", lambda t: t / "home", "is the home folder", False),
    ("tilde", lambda t: Path("~"), "a literal '~' that the shell did not expand", False),
    ("tilde-run", lambda t: Path("~/run1"), "a literal '~'", False),
    ("above-home", lambda t: t, "above", False),
    ("climbs-out", lambda t: t / "home" / "..", "climbs back out of a folder it names", False),
    ("cache", lambda t: t / "var" / "cache", "is the solve cache", False),
    ("in-cache", lambda t: t / "var" / "cache" / "abc123", "lies inside the solve cache", False),
    ("holds-cache", lambda t: t / "var", "holds the solve cache", False),
    ("file", _file, "is not a folder; rdip never turns a file into a folder", False),
    ("link", _link, "is a symbolic link", False),
    ("under-a-file", lambda t: _file(t) / "sub", "cannot create it", False),
    ("holds-input", _holds_input, "an input of this command", False),
    ("thesis", _thesis, "was not written by rdip", True),
    ("older-rdip", _older_run, "older rdip (summary.json)", True),
]


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("case", FOLDER_CASES, ids=[c[0] for c in FOLDER_CASES])
def test_bad_out_folder_is_refused_before_solving(place, capsys, command, case):
    name, make, words, force_overrides = case
    if command == "montecarlo" and name == "older-rdip":  # a run folder to add the study to
        words, force_overrides = "a run folder without the rdip marker", False
    out = make(place)
    extra = ["--params", str(out / "rig.toml")] if name == "holds-input" else []
    argv = [*COMMANDS[command], "--out", str(out), *extra]
    before = tree(place)
    line = refused(capsys, argv, words)
    assert str(out) in line
    if force_overrides:
        assert "--force" in line  # the message says what would override it
        with pytest.raises(Solving):  # accepted: the command goes on to solve
            main([*argv, "--force"])
    else:
        refused(capsys, [*argv, "--force"], words)
    assert tree(place) == before  # nothing deleted, nothing written


@pytest.mark.skipif(ROOT, reason="root writes into a chmod 555 folder regardless")
@pytest.mark.parametrize("command", list(COMMANDS))
def test_out_in_an_unwritable_folder_is_refused_before_solving(place, capsys, command):
    locked = place / "work" / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        refused(capsys, [*COMMANDS[command], "--out", str(locked / "run")], "not writable")
    finally:
        locked.chmod(0o755)


@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_explicit_cache_is_protected_too(place, capsys, command):
    mine = place / "work" / "mycache"
    (mine / "entry").mkdir(parents=True)
    argv = [*COMMANDS[command], "--cache", str(mine), "--out", str(mine / "entry"), "--force"]
    argv.remove("--no-cache")
    refused(capsys, argv, f"lies inside the solve cache {mine.resolve()}")
    assert (mine / "entry").is_dir()


@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_good_out_passes_to_the_solver(place, command):
    """A new folder, an empty one and an unchanged earlier output of the same kind pass."""
    kind = {"solve": "solve", "run": "run", "montecarlo": "montecarlo"}[command]
    empty = place / "work" / "empty"
    empty.mkdir()
    earlier = place / "work" / "earlier"
    earlier.mkdir()
    (earlier / "a.csv").write_text("1\n")
    write_marker(earlier, kind)
    for out in (place / "work" / "new" / "deeper", empty, earlier):
        with pytest.raises(Solving):
            main([*COMMANDS[command], "--out", str(out)])


def _marked_run(tmp: Path) -> Path:
    """A folder that passes as a run folder for adding a study: summary, parameters, marker."""
    run = tmp / "work" / "run1"
    run.mkdir()
    (run / "summary.json").write_text(json.dumps({"rdip_version": "test"}))
    Params().to_toml(run / "params.toml")
    write_marker(run, "run")
    return run


def test_montecarlo_into_a_run_folder_is_checked_before_the_trials(place, capsys):
    run = _marked_run(place)
    mc = [*COMMANDS["montecarlo"], "--out", str(run)]
    with pytest.raises(Solving):  # the same parameters, unchanged: accepted
        main(mc)
    other = place / "work" / "other.toml"
    Params().replace(M1=0.2).to_toml(other)
    refused(capsys, [*mc, "--params", str(other)], "write it to a folder of its own")
    # a user's file under a study file's name: replaced only with --force
    (run / "montecarlo.txt").write_text("my own table\n")
    refused(capsys, mc, "montecarlo.txt: was not written by rdip", "--force")
    with pytest.raises(Solving):
        main([*mc, "--force"])
    (run / "montecarlo.txt").unlink()
    # a changed run folder is never signed anew
    (run / "summary.json").write_text("{}")
    refused(capsys, mc, "summary.json: changed since rdip wrote it")


def test_montecarlo_never_signs_a_users_file_in_the_run_folder(two_transition, tmp_path):
    """The study added to a run folder is listed in its marker; a file the user put there is
    not, so a later `rdip run --out` of that folder still refuses to delete it."""
    from rdip.experiment.records import layout as rf
    from rdip.experiment.records import montecarlo as rmc
    from rdip.experiment.studies.montecarlo import MonteCarloStudy, TrialResult, write_montecarlo
    from rdip.rig.plant import get_profile

    res, run_dir = two_transition()
    folder = tmp_path / "run"
    shutil.copytree(run_dir, folder)
    (folder / "notes.txt").write_text("mine\n")
    trials = [TrialResult(5.0, i, np.array([True, True]), None, np.zeros(2)) for i in range(2)]
    study = MonteCarloStudy(2, [5.0], [11, 12], np.array([[1.0, 1.0]]), np.array([1.0]), 0)
    write_montecarlo(folder, study, trials, res.params, get_profile("rig"))
    listed = read_marker(folder)["files"]
    assert set(rmc.FILES) <= set(listed) and "notes.txt" not in listed
    assert folder_problems(folder, rf.KIND) == []
    with pytest.raises(OutputError, match=r"notes\.txt: was added after rdip wrote"):
        check_output_folder(folder, rf.KIND)


# ---- rdip.core.outputs: folders ------------------------------------------------------------------


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    work, home = tmp_path / "work", tmp_path / "home"
    work.mkdir()
    home.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(home))
    return work


def test_folder_rules(scratch):
    out = scratch / "out"
    check_output_folder(out, "run")  # absent
    out.mkdir()
    check_output_folder(out, "run")  # empty
    (out / "a.csv").write_text("1\n")
    (out / "sub").mkdir()
    (out / "sub" / "b.csv").write_text("2\n")
    write_marker(out, "run")
    check_output_folder(out, "run")  # an unchanged output of the same kind
    with pytest.raises(OutputError, match="holds rdip's 'run' output, not the 'solve' this writes"):
        check_output_folder(out, "solve")
    check_output_folder(out, "solve", force=True)
    (out / "sub" / "b.csv").write_text("edited\n")
    with pytest.raises(OutputError, match=r"sub/b\.csv: changed since rdip wrote it"):
        check_output_folder(out, "run")
    (out / "sub" / "b.csv").write_text("2\n")
    (out / "sub" / "mine.txt").write_text("x")
    with pytest.raises(OutputError, match=r"mine\.txt: was added after rdip wrote"):
        check_output_folder(out, "run")
    (out / "sub" / "mine.txt").unlink()
    (out / "a.csv").unlink()
    with pytest.raises(OutputError, match=r"a\.csv: missing"):
        check_output_folder(out, "run")
    check_output_folder(out, "run", force=True)


def test_never_even_with_force(scratch, tmp_path):
    cache = tmp_path / "var" / "cache"
    (cache / "entry").mkdir(parents=True)
    f = scratch / "f"
    f.write_text("x")
    (scratch / "ln").symlink_to(cache)
    cases = {
        scratch: "is the current folder",
        scratch.parent: "is a folder above the current one",
        Path(scratch.anchor): "is a file-system root",
        tmp_path / "home": "is the home folder",
        cache: "is the solve cache",
        cache.parent: "holds the solve cache",
        cache / "entry": "lies inside the solve cache",
        cache / "new": "lies inside the solve cache",
        f: "rdip never turns a file into a folder",
        f / "sub": "is a file, not a folder",
        scratch / "ln": "is a symbolic link",
    }
    for out, words in cases.items():
        with pytest.raises(OutputError, match=words):
            check_output_folder(out, "run", force=True, cache_dir=[None, cache])
    # a folder holding an input, lying inside one, or being one
    (scratch / "rigs").mkdir()
    rig = scratch / "rigs" / "rig.toml"
    rig.write_text("x")
    with pytest.raises(OutputError, match=r"holds .*rig\.toml, an input"):
        check_output_folder(scratch / "rigs", "run", True, inputs=[rig])
    with pytest.raises(OutputError, match=r"rig\.toml: is .*rig\.toml, an input"):
        check_output_folder(rig, "run", True, inputs=[rig])
    with pytest.raises(OutputError, match=r"lies inside .*, an input"):
        check_output_folder(cache / "entry" / "x", "export-c", True, inputs=[cache])


def test_the_marker_lists_only_the_names_given(scratch):
    out = scratch / "run"
    out.mkdir()
    (out / "a.csv").write_text("1\n")
    (out / "user.txt").write_text("mine\n")
    doc = write_marker(out, "run", names=["a.csv"])
    assert list(doc["files"]) == ["a.csv"] and read_marker(out)["files"] == doc["files"]
    assert "rdip" in doc["written_by"] and doc["kind"] == "run" and doc["created"]


def test_a_refused_output_folder_leaves_everything(scratch):
    mine = scratch / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("x")
    with pytest.raises(OutputError), output_folder(mine, "run"):
        raise AssertionError("never reached")
    assert [p.name for p in scratch.iterdir()] == ["mine"]
    assert (mine / "thesis.tex").read_text() == "x"


# ---- rdip.core.outputs: single files -------------------------------------------------------------


def test_file_rules(scratch, tmp_path):
    new = scratch / "deep" / "new.mat"
    check_output_file(new)  # absent, its folder is created later
    existing = scratch / "old.mat"
    existing.write_bytes(b"old")
    with pytest.raises(OutputError, match=r"old\.mat: exists \(use --force to overwrite\)"):
        check_output_file(existing)
    check_output_file(existing, force=True)
    # a new file beside the files of an rdip output folder is allowed, its own files never
    run = scratch / "run"
    (run / "sub").mkdir(parents=True)
    (run / "summary.json").write_text("{}")
    (run / "sub" / "t.csv").write_text("1\n")
    write_marker(run, "run")
    check_output_file(run / "animation.gif")
    for own in (run / "summary.json", run / "sub" / "t.csv", run / MARKER):
        with pytest.raises(OutputError, match="is one of the files of the rdip run folder"):
            check_output_file(own, force=True)


def test_files_never_written_even_with_force(scratch, tmp_path):
    target = scratch / "target.mat"
    target.write_bytes(b"precious")
    (scratch / "link.mat").symlink_to(target)
    (scratch / "dangling.mat").symlink_to(scratch / "nowhere.mat")
    os.mkfifo(scratch / "fifo.mat")
    (scratch / "folder.mat").mkdir()
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(scratch / "sock.mat"))
    (scratch / "rec.csv").write_text("t,theta,alpha\n")
    os.link(scratch / "rec.csv", scratch / "hardlink.csv")
    cache = tmp_path / "cache"
    cache.mkdir()
    file_ = scratch / "plain"
    file_.write_text("x")
    cases = {
        scratch / "link.mat": "is a symbolic link; rdip never writes through one",
        scratch / "dangling.mat": "is a symbolic link",
        scratch / "fifo.mat": "is not a regular file",
        scratch / "sock.mat": "is not a regular file",
        scratch / "folder.mat": "is a folder; this output is one file",
        scratch / "rec.csv": "an input of this command",
        scratch / "hardlink.csv": "an input of this command",
        scratch / "inputs" / "x.csv": "lies inside .*inputs, an input",
        cache / "x.mat": "lies inside the solve cache",
        file_ / "x.mat": "cannot create it",
        Path("~/x.mat"): "a literal '~'",
    }
    try:
        for out, words in cases.items():
            with pytest.raises(OutputError, match=words):
                check_output_file(
                    out, True, [scratch / "rec.csv", scratch / "inputs", None], [cache]
                )
    finally:
        sock.close()
    assert target.read_bytes() == b"precious"


def test_a_device_is_never_written(tmp_path):
    dev = tmp_path / "null"
    try:
        os.mknod(dev, 0o666 | 0o020000, os.makedev(1, 3))  # a character device, like /dev/null
    except (PermissionError, OSError):
        pytest.skip("cannot create a device node here")
    with pytest.raises(OutputError, match="is not a regular file"):
        check_output_file(dev, force=True)
    with pytest.raises(OutputError, match="not a regular file"):
        atomic_write_bytes(dev, b"x")
    assert dev.is_char_device()


def test_the_atomic_writer_replaces_only_regular_files(tmp_path):
    """The last line of defence behind the guards: a link, a FIFO or a folder is never
    replaced (and a FIFO never blocks the writer); a regular file is replaced whole."""
    target = tmp_path / "target.txt"
    target.write_text("precious")
    (tmp_path / "link.txt").symlink_to(target)
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "dir").mkdir()
    for name, words in (("link.txt", "symbolic link"), ("fifo", "not a regular"), ("dir", "not")):
        with pytest.raises(OutputError, match=words):
            atomic_write_text(tmp_path / name, "new")
    assert target.read_text() == "precious" and (tmp_path / "link.txt").is_symlink()
    assert (tmp_path / "fifo").is_fifo()
    atomic_write_text(target, "replaced")
    assert target.read_text() == "replaced"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "fifo", "link.txt", "target.txt"]


# ---- single-file commands ------------------------------------------------------------------------


def test_params_template_is_never_its_own_input_or_a_run_file(place, capsys):
    rig = place / "work" / "rig.toml"
    Params().replace(M1=0.2).to_toml(rig)
    before = rig.read_bytes()
    refused(
        capsys,
        ["params", "--params", str(rig), "--write-template", str(rig), "--force"],
        "an input of this command",
    )
    run = _marked_run(place)
    refused(
        capsys,
        ["params", "--write-template", str(run / "params.toml"), "--force"],
        "one of the files of the rdip run folder",
    )
    in_cache = place / "var" / "cache" / "p.toml"
    refused(capsys, ["params", "--write-template", str(in_cache)], "lies inside the solve cache")
    assert rig.read_bytes() == before and folder_problems(run, "run") == []


def test_identify_and_record_never_replace_their_input(place, capsys):
    rec = place / "work" / "rec.csv"
    rec.write_text("t,theta,alpha\n0,0,-3\n")
    cmd = place / "work" / "cmd.csv"
    cmd.write_text("t,u\n0,0\n")
    before = tree(place)
    identify = ["identify", str(rec), "--pendulum", "1", "--mass", "0.1", "--com", "0.1"]
    refused(capsys, [*identify, "--out", str(rec), "--force"], f"{rec}: is ", "an input")
    params = place / "work" / "p.toml"
    refused(capsys, [*identify, "--out", str(params), "--figure", str(params)], "is the --out")
    refused(capsys, [*identify, "--out", str(cmd)], f"{cmd}: exists (use --force")
    refused(
        capsys, ["record", str(cmd), "--pendulum", "1", "--out", str(cmd), "--force"], "an input"
    )
    assert tree(place) == before


def test_excite_needs_force_and_never_writes_through_a_link(place, capsys):
    out = place / "work" / "decay.csv"
    out.write_text("mine\n")
    excite = ["excite", "free-decay", "--duration", "1", "--out", str(out)]
    refused(capsys, excite, "exists (use --force to overwrite)")
    assert out.read_text() == "mine\n"
    assert main([*excite, "--force"]) == 0
    assert out.read_text().splitlines()[-1].startswith("1.0")  # t,u rows up to 1 s
    link = place / "work" / "link.csv"
    link.symlink_to(place / "work" / "precious.txt")
    (place / "work" / "precious.txt").write_text("precious\n")
    capsys.readouterr()
    refused(capsys, [*excite[:-1], str(link), "--force"], "symbolic link")
    assert (place / "work" / "precious.txt").read_text() == "precious\n"


# ---- export (case 4) -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def run_dir(two_transition) -> Path:

    return two_transition()[1]


@pytest.mark.parametrize("fmt", ["mat", "npz"])
def test_single_file_export_refusals(place, capsys, run_dir, fmt):
    run = place / "work" / "run"
    shutil.copytree(run_dir, run)
    export = ["export", "--run", str(run), "--format", fmt, "--out"]
    w = place / "work"
    existing = w / f"old.{fmt}"
    existing.write_bytes(b"old")
    target = w / "precious.txt"
    target.write_text("precious\n")
    (w / f"link.{fmt}").symlink_to(target)
    os.mkfifo(w / f"fifo.{fmt}")
    before = tree(place)
    refused(capsys, [*export, str(existing)], "exists (use --force to overwrite)")
    for out, words in (
        (w / f"link.{fmt}", "symbolic link"),
        (w / f"fifo.{fmt}", "not a regular file"),
        (run / "summary.json", "an input of this command"),  # the case: summary.json
        (run / f"rdip.{fmt}", f"lies inside {run}, an input"),
        (place / "var" / "cache" / f"x.{fmt}", "lies inside the solve cache"),
        (w, "is a folder; this output is one file"),
    ):
        refused(capsys, [*export, str(out), "--force"], str(out), words)
    assert tree(place) == before and folder_problems(run, "run") == []
    # the output is checked before the run folder is read
    refused(capsys, [*export[:2], str(w / "missing"), *export[3:], str(existing)], "exists")
    # --force replaces an existing regular file, and the run folder still exports
    assert main([*export, str(existing), "--force"]) == 0
    assert existing.read_bytes() != b"old" and existing.stat().st_size > 1000


@pytest.mark.parametrize("fmt", ["c", "csv"])
def test_folder_export_never_holds_or_enters_the_run_folder(place, capsys, run_dir, fmt):
    work = place / "work"
    run = work / "out" / "run1"
    shutil.copytree(run_dir, run)
    before = tree(place)
    export = ["export", "--run", str(run), "--format", fmt, "--out"]
    refused(capsys, [*export, str(work / "out"), "--force"], "holds", "an input")
    refused(capsys, [*export, str(run), "--force"], "an input")
    refused(capsys, [*export, str(run / "tables"), "--force"], "lies inside", "an input")
    assert tree(place) == before
