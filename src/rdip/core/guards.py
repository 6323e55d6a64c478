"""The guards of what rdip may write: `check_output_folder` and `check_output_file` refuse,
with one line (OutputError), an `--out` rdip must not replace (the one place these rules live):

  folder  without --force: an absent folder (created), an empty one, or one carrying the
          marker of the same kind with exactly the files rdip wrote, unchanged. With --force:
          any other folder, whose whole content is then deleted.
  file    without --force: an absent file. With --force: an existing regular file.
  never   not even with --force: a symbolic link (nothing is written through one), a FIFO,
          device or socket, a file where a folder is asked for (or the reverse), the current
          folder or one above it, the home folder or one above it, a file-system root, the
          solve cache (anything in it or above it), the command's own inputs (and a folder
          holding them), one of the files of an rdip output folder (listed in its marker: a
          run folder's own files), a place that cannot be created, and a path starting with
          a literal `~` the shell did not expand.

Commands run these guards alone before any computing, so a bad `--out` fails at once with one
line. The markers they read are rdip.core.marker's; rdip.core.outputs stages and swaps in the
folders they allow.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
from collections.abc import Iterable
from pathlib import Path

from rdip.core.errors import OutputError
from rdip.core.fileio import read_input
from rdip.core.marker import MARKER, folder_problems, read_marker


def _paths(paths: Path | str | Iterable[Path | str] | None) -> list[Path]:
    """One path or several (None and empty entries dropped), resolved."""
    if paths is None:
        return []
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    return [Path(p).resolve() for p in paths if p is not None and str(p) != ""]


def _within(path: Path, folder: Path) -> bool:
    """`path` is `folder` or lies inside it (both resolved)."""
    return path == folder or folder in path.parents


def state_folders(cache_dir=None) -> list[tuple[Path, str]]:
    """Every folder rdip keeps state in, whichever is active, resolved, with its name: the
    solve caches (`cache_dir`, $RDIP_CACHE, the default $XDG_CACHE_HOME/rdip/trajectories),
    the compiled-code cache ($RDIP_JIT_CACHE, the default .../rdip/native) and the cache folder
    holding both. No output may be one, lie in one or hold one."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "rdip"
    named = [(p, "the solve cache") for p in _paths(cache_dir)]
    for var, default, name in (
        ("RDIP_CACHE", base / "trajectories", "the solve cache"),
        ("RDIP_JIT_CACHE", base / "native", "the compiled-code cache"),
    ):
        named += [(p, name) for p in _paths([os.environ.get(var), default])]
    return [*named, (base.resolve(), "rdip's cache folder")]


def check_path(out, what: str = "--out") -> Path:
    """`out` as a Path, refused in one line when it is empty, starts with a `~` the shell did
    not expand, or climbs back out of a folder it named (`a/..`, `a/b/../c`: only leading `..`
    are taken, so what the user named is what is written)."""
    if str(out) == "":
        raise OutputError(f"{what}: an empty path; give a file or folder name")
    out = Path(out)
    _literal_tilde(out)
    parts = out.parts
    lead = 0
    while lead < len(parts) and parts[lead] == "..":
        lead += 1
    if ".." in parts[lead:]:
        raise OutputError(
            f"{out}: climbs back out of a folder it names ('..' after "
            f"'{parts[parts.index('..', lead) - 1]}'); give the folder itself"
        )
    if lead == len(parts) and lead:
        raise OutputError(f"{out}: is a folder above the current one; choose a new folder")
    return out


def _literal_tilde(out: Path) -> None:
    """Refuse a path whose first part is a literal `~` (the shell did not expand it, as in
    `--out=~/run`): rdip would create a folder named `~` in the current folder."""
    if out.parts and out.parts[0].startswith("~"):
        raise OutputError(
            f"{out}: starts with a literal '~' that the shell did not expand; give the full "
            "path (e.g. $HOME/...)"
        )


def _protected(out: Path, cache_dir) -> str | None:
    """Why the folder `out` may never be replaced, not even with --force, or None."""
    resolved = out.resolve()
    if resolved == Path(resolved.anchor):
        return "is a file-system root"
    cwd = Path.cwd().resolve()
    if resolved == cwd:
        return "is the current folder"
    if resolved in cwd.parents:
        return f"is a folder above the current one ({cwd})"
    home = Path.home().resolve()
    if resolved == home:
        return "is the home folder"
    if resolved in home.parents:
        return f"is a folder above the home folder ({home})"
    for cache, name in state_folders(cache_dir):
        if resolved == cache:
            return f"is {name} {cache}"
        if cache in resolved.parents:
            return f"lies inside {name} {cache} (only rdip writes there)"
        if resolved in cache.parents:
            return f"holds {name} {cache}"
    return None


FS_IOC_GETFLAGS = 0x80086601  # Linux: the inode flags (chattr's)
FS_IMMUTABLE_FL, FS_APPEND_FL = 0x10, 0x20


def _locked_flags(path: Path) -> str | None:
    """'immutable' or 'append-only' when chattr set it on `path` (Linux), else None."""
    try:
        import array
        import fcntl

        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except (ImportError, OSError):
        return None
    try:
        buf = array.array("l", [0])
        fcntl.ioctl(fd, FS_IOC_GETFLAGS, buf, True)
        flags = buf[0]
    except OSError:  # not supported by this file system
        return None
    finally:
        os.close(fd)
    if flags & FS_IMMUTABLE_FL:
        return "immutable"
    return "append-only" if flags & FS_APPEND_FL else None


def _unswappable(out: Path) -> str | None:
    """Why the existing folder `out` could not be swapped for a new one by renames, or None:
    a mount point, or it or its parent locked (chattr +i / +a)."""
    if os.path.ismount(out):
        return "is a mount point: rdip replaces a folder by renaming, which a mount point refuses"
    for p, who in ((out, "it"), (out.parent, f"its parent {out.parent}")):
        flag = _locked_flags(p)
        if flag:
            return f"{who} is {flag} (chattr): rdip could not replace it by renaming"
    return None


def _input_clash(out: Path, inputs, folder: bool) -> str | None:
    """Why `out` would destroy one of this command's inputs, or None: it is one, lies inside
    an input folder, or (a folder output) holds one."""
    resolved = out.resolve()
    for p in _paths(inputs):
        same = resolved == p
        with contextlib.suppress(OSError):
            same = same or (out.exists() and p.exists() and os.path.samefile(out, p))
        if same:
            return f"is {p}, an input of this command"
        if p in resolved.parents:
            return f"lies inside {p}, an input of this command"
        if folder and resolved in p.parents:
            return f"holds {p}, an input of this command"
    return None


def _unwritable(out: Path) -> str | None:
    """Why `out` (absent) cannot be created: the first existing folder above it is not a
    writable folder."""
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        return f"cannot create it: {parent} is a file, not a folder"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"cannot create it: {parent} is not writable"
    return None


def _older_rdip_output(folder: Path) -> str | None:
    """The name of a file that shows `folder` (which has no marker) was written by an rdip
    older than the markers: a JSON file at its top with `rdip_version` or an rdip `format`."""
    for i, path in enumerate(sorted(folder.glob("*.json"))):
        if i >= 50:
            break
        try:
            doc = json.loads(read_input(path, OutputError, "JSON file", 1 << 20).decode())
        except (OutputError, ValueError):
            continue
        fmt = doc.get("format") if isinstance(doc, dict) else None
        if isinstance(doc, dict) and ("rdip_version" in doc or str(fmt).startswith("rdip")):
            return path.name
    return None


def check_output_folder(
    out: Path,
    kind: str,
    force: bool = False,
    cache_dir: Path | Iterable[Path] | None = None,
    inputs: Iterable[Path] = (),
) -> None:
    """Refuse, with one line (OutputError), an `--out` folder rdip must not replace.

    Replaced without `force`: nothing (the folder is created), an empty folder, or a folder
    with the marker of `kind` holding exactly the files rdip wrote, unchanged. With `force`:
    any other folder (its whole content is deleted). Never, not even with `force`: a link,
    a file (rdip never turns a file into a folder), the current folder or one above it, the
    home folder or one above it, a root, the solve cache(s) `cache_dir` or anything in or
    above them, one of `inputs` or a folder holding or inside one, a place that cannot be
    created or written, and a path starting with an unexpanded `~`."""
    out = check_path(out)
    if out.is_symlink():
        raise OutputError(f"{out}: is a symbolic link; give the real folder")
    why = _protected(out, cache_dir)
    if why:
        raise OutputError(f"{out}: {why}; rdip never replaces it, choose a new folder")
    why = _input_clash(out, inputs, folder=True)
    if why:
        raise OutputError(f"{out}: {why}; choose another folder")
    if not out.exists():
        why = _unwritable(out)
        if why:
            raise OutputError(f"{out}: {why}")
        return
    if not out.is_dir():
        raise OutputError(
            f"{out}: exists and is not a folder; rdip never turns a file into a folder"
        )
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: its parent folder {out.parent} is not writable")
    why = _unswappable(out)
    if why:
        raise OutputError(f"{out}: {why}; choose a new folder")
    if force or not any(out.iterdir()):
        return
    marker = read_marker(out)
    if marker is None:
        older = _older_rdip_output(out)
        if older is not None:
            raise OutputError(
                f"{out}: looks like the output of an older rdip ({older}) without the {MARKER} "
                "marker, so rdip cannot tell whether you changed it: choose a new folder, or "
                "pass --force to replace it"
            )
        raise OutputError(
            f"{out}: exists and was not written by rdip (no {MARKER}); it would be replaced as "
            "a whole: choose a new folder, or pass --force to replace it"
        )
    if marker.get("kind") != kind:
        raise OutputError(
            f"{out}: holds rdip's {marker.get('kind')!r} output, not the {kind!r} this writes; choose a new "
            "folder, or pass --force to replace it"
        )
    # Replace only what rdip wrote, unchanged: anything added since (a file, a folder, a link,
    # a FIFO) or edited is the user's.
    added = _not_written_by_rdip(out, marker["files"])
    if added:
        raise OutputError(
            f"{out / added[0]}: was added after rdip wrote {out}; replacing the folder would "
            "delete it: move it away, choose a new folder, or pass --force"
        )
    changed = folder_problems(out, kind)
    if changed:
        raise OutputError(
            f"{changed[0]}; replacing the folder would lose that: choose a new folder, or "
            "pass --force"
        )


def _not_written_by_rdip(folder: Path, listed) -> list[str]:
    """The entries of `folder` (any kind, at any depth; links not followed) that are neither
    one of the `listed` files, nor the marker, nor a folder holding a listed file: sorted
    relative paths."""
    keep = set(listed) | {MARKER}
    holders = {p.as_posix() for n in keep for p in Path(n).parents}
    found = []

    def walk(d: Path, rel: str) -> None:
        with os.scandir(d) as it:
            for e in sorted(it, key=lambda e: e.name):
                r = f"{rel}{e.name}"
                if e.is_file(follow_symlinks=False) and r in keep:
                    continue
                if e.is_dir(follow_symlinks=False) and r in holders:
                    walk(Path(e.path), r + "/")
                    continue
                found.append(r)

    walk(folder, "")
    return found


def _owning_folder(out: Path) -> tuple[Path, dict] | None:
    """The rdip output folder (with its marker) that lists `out` as one of its own files (or
    whose marker `out` is), or None."""
    resolved = out.resolve()
    for folder in resolved.parents:
        marker = read_marker(folder)
        if marker is None:
            continue
        rel = resolved.relative_to(folder).as_posix()
        if rel in marker["files"] or rel == MARKER:
            return folder, marker
    return None


def check_output_file(
    out: Path,
    force: bool = False,
    protected: Iterable[Path] = (),
    cache_dir: Path | Iterable[Path] | None = None,
) -> None:
    """Refuse, with one line (OutputError), a single-file output rdip must not write.

    Written without `force`: a new file. With `force`: an existing regular file is replaced
    (atomically; never written into). Never, not even with `force`: a link (rdip never writes
    through one), a folder, anything that is not a regular file (a device, FIFO or socket),
    one of `protected` (the command's inputs) or a file inside a protected folder, one of the
    files of a folder rdip wrote (listed in its marker: a run folder's own files), anything
    inside the solve cache(s) `cache_dir`, a place that cannot be created or written, and a
    path starting with an unexpanded `~`."""
    out = check_path(out)
    if out.is_symlink():
        raise OutputError(f"{out}: is a symbolic link; rdip never writes through one")
    exists = out.exists()
    if exists:
        mode = out.stat().st_mode
        if stat.S_ISDIR(mode):
            raise OutputError(f"{out}: is a folder; this output is one file")
        if not stat.S_ISREG(mode):
            raise OutputError(
                f"{out}: is not a regular file (a device, FIFO or socket); rdip writes only "
                "regular files"
            )
    why = _input_clash(out, protected, folder=False)
    if why:
        raise OutputError(f"{out}: {why}; choose another file")
    resolved = out.resolve()
    for cache, name in state_folders(cache_dir):
        if _within(resolved, cache):
            raise OutputError(f"{out}: lies inside {name} {cache}; write elsewhere")
    owner = _owning_folder(out)
    if owner is not None:
        folder, marker = owner
        raise OutputError(
            f"{out}: is one of the files of the rdip {marker.get('kind')} folder {folder} "
            "(checksummed); rdip never overwrites it, write elsewhere"
        )
    if exists and not force:
        raise OutputError(f"{out}: exists (use --force to overwrite)")
    why = _unwritable(out) if not exists else None
    if why is None and exists and not os.access(out.parent, os.W_OK | os.X_OK):
        why = f"cannot replace it: {out.parent} is not writable"
    if why:
        raise OutputError(f"{out}: {why}")
