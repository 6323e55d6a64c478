"""An animation of a run folder: which frames, drawn by whom, written to .gif or .mp4.

Frames sample the true angles (theta_true, alpha_true, beta_true of the run's experiment log,
read through rdip.experiment.records) at `fps` frames per second of simulated time (times `speed`). A transition's window runs from `before`
seconds ahead of its start to `after` seconds past its end, so the first frame shows the
equilibrium it leaves and the last the one it reaches.

`load_run` checks the run folder's checksum manifest and the log's consistency with the
summary first (rdip.experiment.records) and refuses a changed file with its name.

Writers: .gif with Pillow (always available through Matplotlib); .mp4 by piping raw RGB frames
to `ffmpeg` (libx264, yuv420p), which must be on PATH.
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.fileio import atomic_write_bytes
from rdip.core.params import Params

FORMATS = (".gif", ".mp4")


@dataclass(frozen=True)
class RunAngles:
    """t (K,) [s]; transition (K,) active transition number (0 in holds); angles (K, 3) true
    (theta, alpha, beta) [rad]; params the simulated rig's parameters (Params() when the folder
    has none); showcase: the transition the run's single-transition figures show (from its
    summary; else the first transition flown; None when none is)."""

    t: np.ndarray
    transition: np.ndarray
    angles: np.ndarray
    params: Params
    showcase: int | None = None


def load_run(run_dir: str | Path, warn: Callable[[str], None] | None = None) -> RunAngles:
    """The true angles of a run folder's experiment log. Its files are checked first
    (rdip.experiment.records): the folder's checksum manifest for experiment.csv,
    plant_params.toml and summary.json (a folder without a manifest: one warning line on
    `warn`, default stderr), and the log flies only the summary's transitions. A folder with
    no summary.json (an experiment log alone) shows the first transition flown."""
    from rdip.experiment.records import layout as rf
    from rdip.experiment.records import log as rlog
    from rdip.experiment.records.run import open_run, run_manifest, verify_run_files

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise rf.RunFolderError(
            f"{run_dir}: "
            + ("is a file, not a run folder" if run_dir.exists() else "no such run folder")
        )
    names = ("t", "transition", "theta_true", "alpha_true", "beta_true")
    if (run_dir / rf.SUMMARY).is_file():
        run = open_run(run_dir, warn)
        c = run.experiment_columns(names)
        params = run.plant_params or Params()
        showcase = run.showcase_transition
    else:
        manifest = run_manifest(run_dir, warn)
        verify_run_files(run_dir, manifest, (rf.EXPERIMENT, rf.PLANT_PARAMS, rf.SUMMARY))
        c = rlog.read_experiment_columns(run_dir, names)
        params = rf.read_plant_params(run_dir) or Params()
        flown = c["transition"][c["transition"] != 0]
        showcase = int(flown[0]) if flown.size else None
    transition = c["transition"].astype(int)
    angles = np.column_stack([c["theta_true"], c["alpha_true"], c["beta_true"]])
    return RunAngles(c["t"], transition, angles, params, showcase)


def window(
    run: RunAngles, transition: int | None, before: float = 0.3, after: float = 1.0
) -> tuple[float, float]:
    """(t_start, t_end) [s] of the animation: the whole run for transition None."""
    if transition is None:
        return float(run.t[0]), float(run.t[-1])
    idx = np.flatnonzero(run.transition == transition)
    if idx.size == 0:
        present = sorted(set(run.transition.tolist()) - {0})
        raise RdipError(f"transition {transition} is not in this run (present: {present})")
    t0 = max(float(run.t[idx[0]]) - before, float(run.t[0]))
    t1 = min(float(run.t[idx[-1]]) + after, float(run.t[-1]))
    return t0, t1


def frame_angles(run: RunAngles, t0: float, t1: float, fps: float, speed: float = 1.0):
    """(times (F,), angles (F, 3)): samples every speed / fps seconds from t0 to t1."""
    if fps <= 0 or speed <= 0:
        raise RdipError("fps and speed must be > 0")
    n = int(np.floor((t1 - t0) * fps / speed + 1e-9)) + 1
    times = t0 + np.arange(n) * speed / fps
    k = np.clip(np.searchsorted(run.t, times - 1e-9), 0, run.t.size - 1)
    return times, run.angles[k]


def write_frames(frames: Iterable[np.ndarray], out: Path, fps: float) -> int:
    """Write RGB frames (H, W, 3) uint8 to out (.gif or .mp4); returns the number written."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise RdipError(f"{out}: unsupported format (expected {' or '.join(FORMATS)})")
    if suffix == ".mp4":
        return _write_mp4(frames, out, fps)
    return _write_gif(frames, out, fps)


def _write_gif(frames, out: Path, fps: float) -> int:
    from PIL import Image

    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    if not images:
        raise RdipError("no frames to write")
    buf = io.BytesIO()
    images[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=int(round(1000 / fps)),
        loop=0,
    )
    atomic_write_bytes(out, buf.getvalue())  # never through a link, never half-written
    return len(images)


def _write_mp4(frames, out: Path, fps: float) -> int:
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise RdipError(f"{out}: writing .mp4 needs ffmpeg on PATH; write a .gif instead")
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise RdipError("no frames to write")
    h, w = first.shape[:2]
    # ffmpeg writes into a file of our own (unique, hidden); the result goes through the atomic
    # writer, which never writes through a link or into anything but a regular file.
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".part.mp4")
    os.close(fd)
    tmp = Path(name)
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"]
    cmd += ["-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-", "-an", "-vcodec", "libx264"]
    cmd += ["-pix_fmt", "yuv420p", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", str(tmp)]
    try:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        n = 0
        try:
            for f in [first, *it]:
                proc.stdin.write(np.ascontiguousarray(f, dtype=np.uint8).tobytes())
                n += 1
        finally:
            proc.stdin.close()
            err = proc.stderr.read().decode(errors="replace")
            code = proc.wait()
        if code != 0:
            raise RdipError(f"ffmpeg failed ({code}): {err.strip()}")
        atomic_write_bytes(out, tmp.read_bytes())
    finally:
        tmp.unlink(missing_ok=True)
    return n
