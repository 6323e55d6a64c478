"""The solve cache: solved transitions stored by the content key of what was solved.

An entry is a folder `CACHE/KEY/` holding a trajectory file and its sidecar in the format of
`rdip.feedforward.files` and the folder marker of `rdip.core.outputs` (kind `KIND`) with the
SHA-256 of both; KEY hashes the parameters, the transition and the solver settings, so the same
problem never solves twice and a changed one never reuses a stale answer. The default folder is
`$RDIP_CACHE`, else `$XDG_CACHE_HOME/rdip/trajectories` (~/.cache/rdip/trajectories).

Nothing in an entry is taken on trust. `SolveCache.lookup` uses an entry only when
  1. its marker lists exactly the two files, for this key, and the bytes read match the
     checksums (the files are parsed from those same bytes: no window for a swap);
  2. the sidecar has every field the code reads, with its type, and the files agree with each
     other (`files.parse_trajectory`: transition number, boundary states of the named
     equilibria, rows of T at the sample rate, CSV = the knots' interpolant, limits, energy and
     cost recomputed from the knots by the transcription's quadrature);
  3. it was solved for these parameters, this transition (T free in minimum-time mode), this
     sample rate and objective, and its verification passed;
  4. the independent verification passes again on the stored data with the settings'
     tolerances (`rdip.feedforward.verify.verify`: boundary states, limits on the knots'
     interpolant, dynamics over every knot interval, the 10 ms window check on the stored
     1 kHz file). All of it costs 0.1-0.25 s per entry (the window check most; measured on
     the paper's 12 transitions: 2.2 s in all), against 1.3-13 s for each solve (82 s).
Any failure: one warning line naming the entry and why, and the transition is solved again (the
new solve then replaces the entry). Never flown, never a traceback.

`SolveCache.store` copies an entry into a staging folder of its own (a unique name per writer:
`tempfile.mkdtemp` in the cache folder), writes its marker there and renames it into place; an
entry already there (another process storing the same solve, a broken entry, a worse solve of
the first pass) is renamed aside and removed. A reader sees the old complete entry, none, or the
new complete one. `open_cache` degrades a cache that cannot be used (a path that is a file, a
folder that cannot be created or read) to no cache, and a failed store (a read-only cache) to no
storing, each with one warning line.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import stat
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rdip._version import __version__
from rdip.core.errors import OutputError, RdipError
from rdip.core.fileio import DATA_LIMIT, current_umask
from rdip.core.marker import MARKER, MARKER_FORMAT, write_marker
from rdip.core.params import Params
from rdip.feedforward.catalogue import Transition
from rdip.feedforward.file_checks import COST_RTOL, objective_weights
from rdip.feedforward.files import (
    FORMAT_VERSION,
    StoredTrajectory,
    csv_name,
    parse_trajectory,
    sidecar_name,
    transition_record,
)
from rdip.feedforward.library import index_record

KIND = "cache-entry"  # the kind in an entry's marker
_ATTEMPTS = 20  # reads of an entry that another writer replaced while it was read


class CacheEntryError(RdipError):
    """A cache entry that must not be used (damaged, changed, incomplete, or failing the
    re-check)."""


def cache_key(params: Params, tr: Transition, settings: dict) -> str:
    """Content key of a solve: same parameters, transition and settings -> same trajectory."""
    payload = json.dumps(
        {
            "params": params.content_hash(),
            "transition": transition_record(tr),
            "settings": settings,
            "format": FORMAT_VERSION,
            "rdip": __version__,
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


def default_cache_dir() -> Path:
    env = os.environ.get("RDIP_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "rdip" / "trajectories"


def _named(root: Path) -> str:
    env = os.environ.get("RDIP_CACHE")
    return f"the solve cache {root}" + (" ($RDIP_CACHE)" if env and Path(env) == root else "")


def open_cache(cache_dir: Path | None, progress: Callable[[str], None]) -> SolveCache | None:
    """The cache at `cache_dir`, created if need be; None (no cache) for None, and, with one
    warning line on `progress`, for a path that is not a folder or cannot be created or read."""
    if cache_dir is None:
        return None
    root = Path(cache_dir)
    why = None
    try:
        if root.exists() and not root.is_dir():
            why = "is not a folder (a file?)"
        else:
            root.mkdir(parents=True, exist_ok=True)
            if not os.access(root, os.R_OK | os.X_OK):
                why = "cannot be read"
    except OSError as e:
        why = f"cannot be created ({e.strerror or e})"
    if why:
        progress(f"warning: {_named(root)} {why}; solving without a cache")
        return None
    return SolveCache(root, progress)


@dataclass
class SolveCache:
    """A usable cache folder; warnings go to `progress` (one line each)."""

    root: Path
    progress: Callable[[str], None]
    writable: bool = True
    last_check_s: float = 0.0  # seconds the last successful lookup spent on its checks

    # ---- lookup ------------------------------------------------------------------------------

    def lookup(self, key: str, problem, settings) -> StoredTrajectory | None:
        """The entry for `key` when it passes every check (module docstring), else None. A
        missing entry is a silent miss; any other failure is one warning line. `problem`: the
        TransitionProblem the entry must solve; `settings`: the SolverSettings (tolerances,
        sample rate). The entry's files are read through one handle on its folder (a writer
        swapping in a new entry meanwhile cannot mix two entries); a failure while the entry
        was being replaced is read again."""
        entry = self.root / key
        t0 = time.perf_counter()
        for attempt in range(_ATTEMPTS):
            if not os.path.lexists(entry):
                return None
            inode = None
            try:
                contents, inode = _snapshot(entry, problem.transition.number)
                stored = self._checked(entry, contents, key, problem, settings)
            except FileNotFoundError:
                return None  # removed while we looked: a writer is replacing it
            except Exception as e:  # a broken entry of any kind: solve again, never fly it
                if attempt < _ATTEMPTS - 1 and inode is not None and _replaced(entry, inode):
                    continue
                why = str(e) if isinstance(e, RdipError | OSError) else f"{type(e).__name__}: {e}"
                why = why.replace(f"{entry}{os.sep}", "").replace(f"{entry}: ", "")
                self.progress(
                    f"warning: cache entry {entry} (transition {problem.transition.number}) "
                    f"not used: {' '.join(why.split())}; solving it again"
                )
                return None
            self.last_check_s = time.perf_counter() - t0
            return stored
        return None

    def _checked(
        self, entry: Path, contents: dict, key: str, problem, settings
    ) -> StoredTrajectory:
        number = problem.transition.number
        names = (csv_name(number), sidecar_name(number))
        if contents[MARKER] is None:
            raise CacheEntryError(
                f"{entry}: has no checksum manifest {MARKER} (stored by an older rdip, or "
                "incomplete)"
            )
        try:
            marker = json.loads(contents[MARKER].decode("utf-8"))
        except (ValueError, RecursionError) as e:
            raise CacheEntryError(f"{entry / MARKER}: unreadable ({e})") from None
        if not (
            isinstance(marker, dict)
            and marker.get("format") == MARKER_FORMAT
            and marker.get("kind") == KIND
            and isinstance(marker.get("files"), dict)
        ):
            raise CacheEntryError(f"{entry / MARKER}: not the marker of an rdip cache entry")
        listed = marker["files"]
        if sorted(listed) != sorted(names):
            raise CacheEntryError(
                f"{entry / MARKER}: lists {sorted(listed)}, expected {sorted(names)}"
            )
        if marker.get("key") != key:
            raise CacheEntryError(f"{entry / MARKER}: stored for key {marker.get('key')!r}")
        for name in names:
            data = contents[name]
            if data is None:
                raise CacheEntryError(f"{entry / name}: missing (listed in the manifest)")
            if hashlib.sha256(data).hexdigest() != listed[name]:
                raise CacheEntryError(
                    f"{entry / name}: changed since it was stored (checksum mismatch)"
                )
        csv_path = entry / names[0]
        side = entry / names[1]
        stored = parse_trajectory(contents[names[0]], contents[names[1]], csv_path, problem.params)
        motion = marker.get("motion")
        if motion is not None and (
            not isinstance(motion, dict)
            or motion != index_record(stored.meta, motion.get("candidate"))
        ):
            raise CacheEntryError(f"{entry / MARKER}: its motion record does not match {side.name}")
        return check_stored(stored, key, problem, settings, side)

    # ---- store -------------------------------------------------------------------------------

    def store(self, key: str, source_dir: Path, number: int, record: dict | None = None) -> bool:
        """Store the solve of transition `number` (its CSV and sidecar in `source_dir`) as the
        entry `key`, replacing any entry there. A failure (a read-only cache) is one warning
        line and ends storing for this cache; False then."""
        if not self.writable:
            return False
        try:
            self._store(key, Path(source_dir), number, record)
        except (OSError, OutputError) as e:
            self.writable = False
            why = e.strerror if isinstance(e, OSError) and e.strerror else str(e).split(": ")[-1]
            self.progress(
                f"warning: cannot store transition {number} in {_named(self.root)} (entry "
                f"{self.root / key}: {why}); continuing without storing solves"
            )
            return False
        return True

    def _store(self, key: str, source_dir: Path, number: int, record: dict | None) -> None:
        stage = Path(tempfile.mkdtemp(dir=self.root, prefix=f".{key}.", suffix=".partial"))
        try:
            for name in (sidecar_name(number), csv_name(number)):
                shutil.copyfile(source_dir / name, stage / name)
            extra = {"key": key, "transition": number}
            if record is not None:  # the entry's index in the user's motion library
                extra["motion"] = record
            write_marker(stage, KIND, extra)
            os.chmod(stage, 0o777 & ~current_umask())  # mkdtemp makes it 0700
            self._swap_in(stage, self.root / key)
        finally:
            shutil.rmtree(stage, ignore_errors=True)

    def _swap_in(self, stage: Path, target: Path) -> None:
        """Rename `stage` to `target`; whatever is at `target` is first renamed aside (to a
        name unique to this writer) and removed. Another writer racing for the same target
        either wins (its entry, the same solve, stands) or loses the same way."""
        for _ in range(20):
            try:
                os.rename(stage, target)
                return
            except OSError as e:
                if e.errno not in (errno.EEXIST, errno.ENOTEMPTY, errno.ENOTDIR, errno.EISDIR):
                    raise
            aside = Path(tempfile.mkdtemp(dir=self.root, prefix=f".{target.name}.", suffix=".old"))
            try:
                os.rename(target, aside / "entry")
            except FileNotFoundError:
                pass  # another writer moved it first
            finally:
                shutil.rmtree(aside, ignore_errors=True)


def check_stored(stored: StoredTrajectory, key: str, problem, settings, side) -> StoredTrajectory:
    """The checks of an entry (or of a library motion taken as the answer) against the problem
    asked: the solve of `key`, for this transition, sample rate and objective, verified, and
    passing the independent re-check again. `side` names the sidecar in messages."""
    from rdip.feedforward.verify import verify

    number = problem.transition.number
    meta = stored.meta
    if meta["cache_key"] != key:
        raise CacheEntryError(f"{side}: the solve of key {meta['cache_key']!r}, not {key!r}")
    rec, want = dict(meta["transition"]), transition_record(problem.transition)
    if problem.free_time:  # minimum time: T is the solver's; it must lie in the bounds
        lo, hi = problem.T_bounds
        if not lo <= rec["T"] <= hi:
            raise CacheEntryError(f"{side}: T = {rec['T']} s outside {problem.T_bounds}")
        rec["T"] = want["T"]
    if rec != want:
        raise CacheEntryError(
            f"{side}: solved for another transition spec than transition {number}"
        )
    if meta["sample_rate_hz"] != settings.sample_rate:
        raise CacheEntryError(
            f"{side}: sampled at {meta['sample_rate_hz']} Hz, the settings ask for "
            f"{settings.sample_rate} Hz"
        )
    weights = objective_weights(meta)
    expected = (problem.time_weight, problem.energy_weight)
    if any(
        abs(a - b) > COST_RTOL * max(1.0, abs(b)) for a, b in zip(weights, expected, strict=True)
    ):
        raise CacheEntryError(f"{side}: the cost of another objective {weights}")
    if meta["verification"]["passed"] is not True:
        raise CacheEntryError(f"{side}: its verification did not pass")
    v = verify(stored.knots, problem, settings.tol, stored.sampled)
    if not v.passed:
        raise CacheEntryError(f"{side}: fails the re-check: {v.reasons[0]}")
    return stored


def _snapshot(entry: Path, number: int) -> tuple[dict[str, bytes | None], int]:
    """The marker, CSV and sidecar of an entry ({name: bytes, None when absent}), all read
    through one descriptor of the entry folder, and the folder's inode."""
    flags = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(entry, flags)
    except FileNotFoundError:
        raise
    except OSError as e:  # a file, a link, or no permission
        why = "is a symbolic link" if e.errno == errno.ELOOP else f"cannot be opened ({e.strerror})"
        raise CacheEntryError(f"{entry}: {why}, not a cache entry folder") from None
    try:
        contents = {}
        for name in (MARKER, csv_name(number), sidecar_name(number)):
            flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0)
            try:
                f = os.open(name, flags, dir_fd=fd)
            except FileNotFoundError:
                contents[name] = None
                continue
            except OSError as e:  # a link (O_NOFOLLOW: ELOOP), or no permission
                why = (
                    "is a symbolic link"
                    if e.errno == errno.ELOOP
                    else f"cannot be read ({e.strerror})"
                )
                raise CacheEntryError(f"{entry / name}: {why}") from None
            with os.fdopen(f, "rb") as fh:
                st = os.fstat(fh.fileno())
                if not stat.S_ISREG(st.st_mode):  # a FIFO would block every later run
                    raise CacheEntryError(f"{entry / name}: is not a regular file")
                if st.st_size > DATA_LIMIT:
                    raise CacheEntryError(f"{entry / name}: larger than any cache entry's file")
                contents[name] = fh.read()
        return contents, os.fstat(fd).st_ino
    finally:
        os.close(fd)


def _replaced(entry: Path, inode: int) -> bool:
    """The entry folder is not the one read (a writer swapped a new one in, or removed it)."""
    try:
        return os.stat(entry, follow_symlinks=False).st_ino != inode
    except FileNotFoundError:
        return True
