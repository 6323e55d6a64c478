"""The library of verified motions: where a solve starts before any search.

A *motion* is one verified solution of one transition: its sidecar (`rdip.feedforward.files`,
the collocation knots included) and an index record saying what it solved (boundary states,
duration, limits, objective, candidate rule, the rig's parameters, its cost and mesh). Two
libraries are searched, in this order:

- **the user's own**: every entry of the solve cache (`rdip.feedforward.cache`) is a motion; its
  index record is in the entry's marker, checked by the marker's checksums. So every verified
  solve a user makes joins their library, and the nearest motion grows closer as they work.
- **the shipped one** (`src/rdip/data/library/`): the motions of every shipped design on the
  paper's rig, written by `rdip library build` (its provenance, command and version, in
  `library.json`). Each motion file is gzip-compressed JSON, listed in the manifest with its
  SHA-256.

A motion is used two ways:
1. **as the answer**, when it solved exactly the problem asked (the same content key as the
   solve cache's: parameters, transition, settings, candidate rule, rdip version). Its 1 kHz
   samples are rebuilt from its knots and checked like a cache entry (checksums, the sidecar's
   self-consistency, the independent re-check of `rdip.feedforward.verify`);
2. **as the start of a continuation** (`rdip.feedforward.continuation`), when it joins the same
   boundary states in the same mode (fixed or minimum time) with the same objective: the
   rig, T or limits may differ.

Nothing is taken on trust: a motion whose bytes do not match their checksum, whose sidecar is
inconsistent, or whose index record disagrees with its sidecar is refused with one warning line
naming it, and never used (neither flown nor continued).
"""

from __future__ import annotations

import datetime as _dt
import gzip
import hashlib
import io
import json
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rdip._version import __version__
from rdip.core.errors import RdipError
from rdip.core.params import Params
from rdip.feedforward.files import (
    StoredTrajectory,
    csv_bytes,
    csv_name,
    parse_trajectory,
    sidecar_name,
)

LIBRARY_FORMAT = "rdip-motion-library"
LIBRARY_VERSION = 1
MANIFEST = "library.json"
KIND = "motion-library"  # the kind in a library folder's marker (rdip.core.outputs)
# Boundary states match to this [rad, rad/s]: the catalogue's equilibria are exact multiples of
# pi, so two transitions between the same equilibria agree to rounding.
EDGE_TOL = 1e-9


class LibraryError(RdipError):
    """A library (or one of its motions) that must not be used."""


def shipped_dir() -> Path:
    """The folder of the library shipped with the package."""
    return Path(__file__).resolve().parent.parent / "data" / "library"


def index_record(meta: dict, candidate: dict | None) -> dict:
    """What a motion solved, from its sidecar: the record a library indexes it by."""
    rec = meta["transition"]
    return {
        "key": meta["cache_key"],
        "number": rec["number"],
        "x0": rec["x0"],
        "xT": rec["xT"],
        "T": rec["T"],
        "catalogue_T": meta.get("catalogue_T", rec["T"]),
        "limits": rec["limits"],
        "mode": meta["mode"],
        "objective": meta["objective"],
        "candidate": candidate,
        "params": meta["params"]["values"],
        "params_hash": meta["params"]["hash"],
        "cost": meta["cost"],
        "energy": meta["energy"],
        "n_segments": meta["n_segments"],
        "search": meta.get("path", {}).get("search", "full"),
    }


@dataclass(frozen=True)
class Motion:
    """One indexed motion: its index `record` and the file holding its sidecar (`path`, with
    the SHA-256 `sha256` of its bytes as stored; gzip-compressed when `shipped`). Picklable:
    it travels to the solve workers."""

    record: dict
    path: str
    sha256: str
    shipped: bool

    @property
    def where(self) -> str:
        return self.path

    def load(self) -> bytes:
        """The sidecar's bytes, checked against the checksum; LibraryError otherwise."""
        path = Path(self.path)
        try:
            data = path.read_bytes()
        except OSError as e:
            raise LibraryError(f"{path}: cannot be read ({e.strerror or e})") from None
        if _sha(data) != self.sha256:
            raise LibraryError(f"{path}: changed since it was stored (checksum mismatch)")
        if not self.shipped:
            return data
        try:
            return gzip.decompress(data)
        except (OSError, EOFError) as e:
            raise LibraryError(f"{path}: not gzip data ({e})") from None

    @property
    def key(self) -> str:
        return self.record["key"]

    def label(self) -> str:
        src = "shipped" if self.shipped else "your"
        return (
            f"{src} library motion {self.key[:10]} (transition {self.record['number']}, "
            f"parameters {self.record['params_hash']}, J = {self.record['energy']:.2f})"
        )

    def same_edge(self, problem) -> bool:
        """Whether it joins the boundary states of `problem` in its mode and objective."""
        r = self.record
        mode = "minimum-time" if problem.free_time else "fixed-time"
        return (
            r["mode"] == mode
            and np.allclose(r["x0"], problem.x0, rtol=0, atol=EDGE_TOL)
            and np.allclose(r["xT"], problem.xT, rtol=0, atol=EDGE_TOL)
            and abs(r["objective"]["time_weight"] - problem.time_weight) <= 1e-12
            and abs(r["objective"]["energy_weight"] - problem.energy_weight)
            <= 1e-12 * max(1.0, problem.energy_weight)
        )

    def distance(self, problem) -> float:
        """How far the problem it solved is from `problem`: the largest relative change of a
        parameter, of T (fixed time) or of a limit."""
        r = self.record
        mine = Params.from_mapping(r["params"], source=self.where).vector()
        theirs = problem.params.vector()
        scale = np.maximum(np.abs(mine), 1e-12)
        d = float(np.max(np.abs(theirs - mine) / scale))
        if not problem.free_time:
            d = max(d, abs(problem.T - r["T"]) / r["T"])
        lim = problem.limits
        for name in ("theta_max", "theta_dot_max", "u_max"):
            d = max(d, abs(getattr(lim, name) - r["limits"][name]) / r["limits"][name])
        return d


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _read(motion: Motion):
    """(sidecar bytes, sidecar, knot Trajectory, its Params) of a motion whose bytes match their checksum,
    whose sidecar has every field with its type (`check_sidecar`) and whose index record is its
    sidecar's; LibraryError otherwise."""
    from rdip.feedforward.file_checks import check_sidecar
    from rdip.feedforward.files import TrajectoryFileError
    from rdip.feedforward.trajectory import Trajectory

    side = motion.load()
    try:
        meta = json.loads(side.decode("utf-8"))
        check_sidecar(meta, Path(motion.where))
        kn = meta["knots"]
        p = Params.from_mapping(meta["params"]["values"], source=motion.where)
        with np.errstate(all="ignore"):
            knots = Trajectory.from_knots(kn["kind"], kn["t"], kn["x"], kn["u"], p, kn["u_mid"])
    except TrajectoryFileError as e:
        raise LibraryError(" ".join(str(e).split())) from None
    except (ValueError, KeyError, TypeError, RecursionError) as e:
        raise LibraryError(f"{motion.where}: not a motion sidecar ({e})") from None
    if index_record(meta, motion.record["candidate"]) != motion.record:
        raise LibraryError(f"{motion.where}: its index record does not match its sidecar")
    return side, meta, knots, p


def stored_from(motion: Motion, params: Params | None) -> StoredTrajectory:
    """The motion as a trajectory file's contents (1 kHz samples rebuilt from its knots), parsed
    with every self-consistency check of `rdip.feedforward.files`; LibraryError if one fails."""
    from rdip.feedforward.files import TrajectoryFileError

    side, meta, knots, p = _read(motion)
    try:
        with np.errstate(all="ignore"):
            sampled = knots.sample(float(meta["sample_rate_hz"]), p)
        name = Path(motion.where) / csv_name(int(meta["transition"]["number"]))
        return parse_trajectory(csv_bytes(sampled), side, name, params)
    except TrajectoryFileError as e:
        raise LibraryError(f"{motion.where}: {' '.join(str(e).split())}") from None
    except ValueError as e:
        raise LibraryError(f"{motion.where}: not a motion sidecar ({e})") from None


@dataclass
class Library:
    """The motions of the user's library (the solve cache) and of the shipped one, searched in
    that order. Warnings (a refused motion) go to `progress`, one line each."""

    motions: list[Motion]
    progress: Callable[[str], None]
    refused: set = field(default_factory=set)

    def exact(self, key: str, problem, settings, check) -> StoredTrajectory | None:
        """A shipped motion that solved exactly the problem of content key `key`, checked by
        `check(stored)` (the cache's re-check), else None. (The user's library answers exact
        problems through the cache itself.)"""
        for m in self.motions:
            if m.shipped and m.key == key and m.key not in self.refused:
                try:
                    stored = stored_from(m, problem.params)
                    check(stored)
                except (LibraryError, RdipError) as e:
                    self._refuse(m, e)
                    continue
                return stored
        return None

    def seeds(self, problem, candidate: dict | None, limit: int = 8) -> list[tuple[Motion, float]]:
        """The motions a continuation to `problem` may start from, nearest first: the same
        boundary states, mode and objective, kept by the same candidate rule (a motion kept by
        another rule is the same kind of answer, so it is offered too, after those of the
        rule). Each as (motion, distance)."""
        found = []
        for m in self.motions:
            if m.key in self.refused or not m.same_edge(problem):
                continue
            try:
                d = m.distance(problem)
            except RdipError as e:
                self._refuse(m, e)
                continue
            other_rule = m.record["candidate"] != candidate
            found.append((other_rule, d, not m.shipped, m))
        found.sort(key=lambda f: f[:3])
        return [(m, d) for _, d, _, m in found[:limit]]

    def _refuse(self, motion: Motion, e: Exception) -> None:
        self.refused.add(motion.key)
        why = " ".join(str(e).split())
        self.progress(f"warning: library motion {motion.where} not used: {why}")


@dataclass(frozen=True)
class Seed:
    """A motion read as the start of a continuation: its sidecar and knot Trajectory."""

    meta: dict
    knots: object  # rdip.feedforward.trajectory.Trajectory


def seed_trajectory(motion: Motion, progress) -> Seed | None:
    """The motion as a start, or None with one warning line on `progress`: the checks of
    `_read`, and its knots join the recorded boundary states. (Not the 1 kHz samples' checks: a
    start is never flown, and what is continued from it is verified as any solve.) A motion
    that fails is never continued."""
    try:
        _, meta, knots, _ = _read(motion)
        ends = (knots.x[0], knots.x[-1])
        if not (
            np.all(np.isfinite(knots.x))
            and np.allclose(ends[0], meta["transition"]["x0"], rtol=0, atol=1e-8)
            and np.allclose(ends[1], meta["transition"]["xT"], rtol=0, atol=1e-8)
        ):
            raise LibraryError(f"{motion.where}: its knots do not join its boundary states")
    except LibraryError as e:
        progress(f"warning: library motion {motion.where} not used: {' '.join(str(e).split())}")
        return None
    return Seed(meta, knots)


# ---- reading --------------------------------------------------------------------------------


def read_manifest(folder: Path) -> dict:
    """The shipped library's manifest, checked for its format; LibraryError otherwise."""
    path = Path(folder) / MANIFEST
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise LibraryError(f"{path}: missing") from None
    except (OSError, ValueError) as e:
        raise LibraryError(f"{path}: unreadable ({e})") from None
    if not (
        isinstance(doc, dict)
        and doc.get("format") == LIBRARY_FORMAT
        and doc.get("format_version") == LIBRARY_VERSION
        and isinstance(doc.get("motions"), list)
    ):
        raise LibraryError(f"{path}: not an {LIBRARY_FORMAT} manifest of version {LIBRARY_VERSION}")
    return doc


def shipped_motions(folder: Path | None, progress) -> list[Motion]:
    """The motions a manifest lists (none, with one warning line, when it cannot be read)."""
    folder = Path(folder or shipped_dir())
    try:
        doc = read_manifest(folder)
    except LibraryError as e:
        if (folder / MANIFEST).exists() or folder != shipped_dir():
            progress(f"warning: motion library not used: {e}")
        return []
    out = []
    for i, entry in enumerate(doc["motions"]):
        if not (
            isinstance(entry, dict)
            and isinstance(entry.get("file"), str)
            and isinstance(entry.get("sha256"), str)
            and isinstance(entry.get("record"), dict)
            and os.sep not in entry["file"]
            and not entry["file"].startswith(".")
        ):
            progress(f"warning: {folder / MANIFEST}: motion {i} malformed; not used")
            continue
        path = folder / entry["file"]
        out.append(Motion(entry["record"], str(path), entry["sha256"], True))
    return out


def cache_motions(root: Path | None) -> list[Motion]:
    """Every cache entry whose marker carries an index record (entries stored before the
    library existed carry none and are skipped)."""
    from rdip.core.marker import read_marker

    if root is None or not Path(root).is_dir():
        return []
    out = []
    try:
        names = sorted(os.listdir(root))
    except OSError:
        return []
    for name in names:
        if name.startswith("."):
            continue
        entry = Path(root) / name
        marker = read_marker(entry)
        if not (
            marker is not None
            and isinstance(marker.get("motion"), dict)
            and isinstance(marker.get("files"), dict)
            and isinstance(marker.get("transition"), int)
        ):
            continue
        side = sidecar_name(marker["transition"])
        sha = marker["files"].get(side)
        if not isinstance(sha, str):
            continue
        out.append(Motion(marker["motion"], str(entry / side), sha, False))
    return out


def open_library(cache_root: Path | None, progress, shipped: Path | None = None) -> Library:
    """The user's library (the cache at `cache_root`, None: none) and the shipped one."""
    return Library(cache_motions(cache_root) + shipped_motions(shipped, progress), progress)


# ---- building -------------------------------------------------------------------------------


def write_library(folder: Path, motions: Iterable[tuple[dict, bytes]], provenance: dict) -> dict:
    """Write a library into the empty folder `folder` (a staging folder: rdip.core.outputs)
    from (index record, sidecar bytes) pairs: one gzip file per motion (deterministic bytes: no
    time stamp in the gzip header) and the manifest. Returns the manifest."""
    from rdip.core.fileio import atomic_write_bytes, atomic_write_text

    folder = Path(folder)
    entries, seen = [], set()
    for record, side in motions:
        if record["key"] in seen:
            continue
        seen.add(record["key"])
        name = f"motion_{record['number']:02d}_{record['key']}.json.gz"
        buf = io.BytesIO()
        with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=9) as gz:
            gz.write(side)
        data = buf.getvalue()
        atomic_write_bytes(folder / name, data)
        entries.append({"file": name, "sha256": _sha(data), "record": record})
    doc = {
        "format": LIBRARY_FORMAT,
        "format_version": LIBRARY_VERSION,
        "provenance": {
            **provenance,
            "rdip_version": __version__,
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        },
        "motions": entries,
    }
    atomic_write_text(folder / MANIFEST, json.dumps(doc, indent=1) + "\n")
    return doc
