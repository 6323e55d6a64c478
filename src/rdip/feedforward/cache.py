"""The solve cache: solved transitions stored by the content key of what was solved.

An entry is a folder `CACHE/KEY/` holding a trajectory file and its sidecar in the format of
`rdip.feedforward.files`; KEY hashes the parameters, the transition and the solver settings, so
the same problem never solves twice and a changed one never reuses a stale answer. The default
folder is `$RDIP_CACHE`, else `$XDG_CACHE_HOME/rdip/trajectories` (~/.cache/rdip/trajectories).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

from rdip import __version__
from rdip.core.params import Params
from rdip.feedforward.catalogue import Transition
from rdip.feedforward.files import (
    FORMAT_VERSION,
    StoredTrajectory,
    TrajectoryFileError,
    csv_name,
    read_trajectory,
    sidecar_name,
    transition_record,
)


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


def cache_lookup(
    cache_dir: Path | None, key: str, params: Params, tr: Transition
) -> StoredTrajectory | None:
    """The cached solve for `key`, or None (a damaged entry is ignored)."""
    if cache_dir is None:
        return None
    path = Path(cache_dir) / key / csv_name(tr.number)
    if not path.exists():
        return None
    try:
        return read_trajectory(path, params, tr)
    except (TrajectoryFileError, KeyError, ValueError):
        return None


def cache_store(cache_dir: Path | None, key: str, source_dir: Path, number: int) -> None:
    if cache_dir is None:
        return
    target = Path(cache_dir) / key
    target.mkdir(parents=True, exist_ok=True)
    for name in (sidecar_name(number), csv_name(number)):  # CSV last: it marks completeness
        tmp = target / f".{name}.tmp"
        shutil.copyfile(Path(source_dir) / name, tmp)
        os.replace(tmp, target / name)
