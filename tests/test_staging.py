"""What `--out` may become and how a folder is swapped in (rdip.core.guards, rdip.core.outputs):
a signal in the write phase leaves nothing behind, a killed writer's stage is swept by the next
write, an unswappable folder is refused before any work, anything the user put in an rdip
folder (a folder, a link, a FIFO) stops its replacement, and paths that climb out of what the
user named, empty paths and rdip's own caches are refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rdip.core.errors import OutputError
from rdip.core.guards import check_output_file, check_output_folder, check_path
from rdip.core.marker import write_marker
from rdip.core.outputs import STAGE_OWNER, output_folder, sweep_stages
from support import as_from_a_terminal

# A writer that stages a folder and then waits in its write phase until it is signalled.
WRITER = """
import sys, time
from pathlib import Path
from rdip.cli.main import _catch_termination
from rdip.core.outputs import output_folder
_catch_termination()
with output_folder(Path(sys.argv[1]), "solve") as stage:
    (stage / "transition_11.csv").write_bytes(b"x" * 100000)
    print("writing", flush=True)
    time.sleep(60)
"""


def _writer(out: Path) -> subprocess.Popen:
    p = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=as_from_a_terminal,
    )
    assert p.stdout.readline().strip() == b"writing", p.stderr.read()
    return p


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["TERM", "HUP"])
def test_a_signal_in_the_write_phase_leaves_nothing(tmp_path, sig):
    out = tmp_path / "S"
    p = _writer(out)
    p.send_signal(sig)
    assert p.wait(30) != 0
    assert not out.exists() and _leftovers(tmp_path) == []


def test_a_killed_writer_s_stage_is_swept_by_the_next_write(tmp_path):
    out = tmp_path / "S"
    p = _writer(out)
    p.send_signal(signal.SIGKILL)
    p.wait(30)
    (stage,) = [tmp_path / n for n in _leftovers(tmp_path)]
    assert stage.name.endswith(".partial") and (stage / STAGE_OWNER).is_file()
    with output_folder(out, "solve") as new:
        (new / "transition_11.csv").write_text("y")
    assert _leftovers(tmp_path) == [] and (out / "transition_11.csv").read_text() == "y"


def test_a_stage_without_a_dead_owner_is_left_alone(tmp_path):
    """Another running writer's stage (its pid alive) and a folder of that name rdip cannot read
    the owner of are not touched."""
    out = tmp_path / "S"
    live = tmp_path / ".S.live.partial"
    live.mkdir()
    (live / STAGE_OWNER).write_text(f'{{"pid": {os.getppid()}, "host": "{os.uname()[1]}"}}')
    unknown = tmp_path / ".S.user.partial"
    unknown.mkdir()
    assert sweep_stages(out) == []
    assert live.is_dir() and unknown.is_dir()


def _chattr(path: Path, flag: str) -> bool:
    try:
        return subprocess.run(["chattr", flag, str(path)], capture_output=True).returncode == 0
    except FileNotFoundError:
        return False


def test_an_immutable_folder_is_refused_before_any_work(tmp_path):
    out = tmp_path / "imm"
    out.mkdir()
    if not _chattr(out, "+i"):
        pytest.skip("chattr +i needs root and a file system that supports it")
    try:
        with pytest.raises(OutputError, match=r"imm: it is immutable \(chattr\)"):
            check_output_folder(out, "solve", force=True)
        parent = tmp_path / "lockedparent"
        (parent / "S").mkdir(parents=True)
        _chattr(parent, "+i")
        try:
            with pytest.raises(OutputError, match=r"its parent .* (is immutable|is not writable)"):
                check_output_folder(parent / "S", "solve", force=True)
        finally:
            _chattr(parent, "-i")
    finally:
        _chattr(out, "-i")
    assert _leftovers(tmp_path) == []


def test_a_mount_point_is_refused_before_any_work(tmp_path, monkeypatch):
    out = tmp_path / "mnt"
    out.mkdir()
    real = os.path.ismount
    monkeypatch.setattr(os.path, "ismount", lambda p: Path(p) == out or real(p))
    with pytest.raises(OutputError, match="is a mount point"):
        check_output_folder(out, "solve", force=True)


@pytest.mark.parametrize("kind", ["folder", "link", "fifo"])
def test_anything_the_user_added_stops_a_replacement(tmp_path, kind):
    out = tmp_path / "S"
    (out / "sub").mkdir(parents=True)
    (out / "transition_11.csv").write_text("x")
    (out / "sub" / "b.csv").write_text("y")
    write_marker(out, "solve")
    check_output_folder(out, "solve")  # unchanged: replaceable
    added = out / "my_drafts"
    {
        "folder": added.mkdir,
        "link": lambda: added.symlink_to("/"),
        "fifo": lambda: os.mkfifo(added),
    }[kind]()
    with pytest.raises(OutputError, match="my_drafts: was added after rdip wrote"):
        check_output_folder(out, "solve")
    check_output_folder(out, "solve", force=True)  # the user said so


@pytest.mark.parametrize(
    "path, words",
    [
        ("", "an empty path"),
        ("x/..", "climbs back out of a folder it names"),
        ("runs/a/../b", "climbs back out"),
        ("..", "a folder above the current one"),
        ("~/run", "literal '~'"),
    ],
)
def test_paths_that_are_not_what_the_user_named_are_refused(path, words, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match=words):
        check_path(path)
    with pytest.raises(OutputError, match=words):
        check_output_folder(Path(path) if path else "", "solve", force=True)
    assert check_path("../sibling") == Path("../sibling")  # leading '..' are the user's own


def test_every_folder_rdip_keeps_state_in_is_refused(tmp_path, monkeypatch):
    """The compiled-code cache and the default solve cache are protected even when $RDIP_CACHE
    points elsewhere."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("RDIP_CACHE", str(tmp_path / "elsewhere"))
    for p, words in (
        ("xdg/rdip/native", "is the compiled-code cache"),
        ("xdg/rdip/trajectories", "is the solve cache"),
        ("xdg/rdip", "holds the solve cache"),
        ("xdg/rdip/other", "lies inside rdip's cache folder"),
        ("xdg", "holds the solve cache"),
        ("elsewhere/x", "lies inside the solve cache"),
    ):
        (tmp_path / p).mkdir(parents=True, exist_ok=True)
        with pytest.raises(OutputError, match=words):
            check_output_folder(tmp_path / p, "solve", force=True)
    with pytest.raises(OutputError, match="inside the compiled-code cache"):
        check_output_file(tmp_path / "xdg/rdip/native/x.so", force=True)


def test_a_full_disk_names_the_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    """ENOSPC while writing: one line naming the file rdip was writing (not its temporary, not
    'a file'), nothing left beside it."""
    import errno

    from rdip.core.fileio import atomic_write_text

    real = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(
        OutputError, match=r"summary\.json: cannot write it \(No space left on device\)"
    ):
        atomic_write_text(tmp_path / "summary.json", "{}")
    monkeypatch.setattr(os, "fsync", real)
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_stops_the_workers_at_once(tmp_path):
    """Ctrl-C (SIGINT to the whole process group, twice) while two worker processes solve:
    exit 130 within seconds, one message and no traceback, no output, no process left."""
    import time

    out = tmp_path / "S"
    rdip = [sys.executable, "-c", "import sys; from rdip.cli.main import main; sys.exit(main())"]
    p = subprocess.Popen(
        [
            *rdip,
            "solve",
            "--all",
            "--no-cache",
            "--search",
            "full",
            "--workers",
            "2",
            "--out",
            str(out),
        ],  # the search: the workers solve (the library's motions need none)
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own group: the signal is for it and its workers only
        preexec_fn=as_from_a_terminal,
    )
    try:
        assert "solving 12 transition(s)" in p.stderr.readline()
        time.sleep(3)  # the workers are inside IPOPT now
        os.killpg(p.pid, signal.SIGINT)
        time.sleep(0.2)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=30)
        assert p.returncode == 130
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert "Traceback" not in err and "interrupted; no partial output was kept" in err
    assert not out.exists() and _leftovers(tmp_path) == []
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):  # no worker outlives it
        os.killpg(p.pid, 0)
