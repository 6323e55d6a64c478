"""An animation of a run folder: which frames, drawn by whom, written to .gif or .mp4.

Frames sample the true angles (theta_true, alpha_true, beta_true of experiment.csv) at `fps`
frames per second of simulated time (times `speed`). A transition's window runs from `before`
seconds ahead of its start to `after` seconds past its end, so the first frame shows the
equilibrium it leaves and the last the one it reaches.

Writers: .gif with Pillow (always available through Matplotlib); .mp4 by piping raw RGB frames
to `ffmpeg` (libx264, yuv420p), which must be on PATH.
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.params import Params

FORMATS = (".gif", ".mp4")


@dataclass(frozen=True)
class RunAngles:
    """t (K,) [s]; transition (K,) active transition number (0 in holds); angles (K, 3) true
    (theta, alpha, beta) [rad]; params the simulated rig's parameters (plant_params.toml)."""

    t: np.ndarray
    transition: np.ndarray
    angles: np.ndarray
    params: Params


def load_run(run_dir: str | Path) -> RunAngles:
    run_dir = Path(run_dir)
    csv = run_dir / "experiment.csv"
    if not csv.is_file():
        raise RdipError(f"{run_dir}: no experiment.csv (is it a run folder written by `rdip run`?)")
    header = csv.open().readline().strip().split(",")
    want = ["t", "transition", "theta_true", "alpha_true", "beta_true"]
    missing = [c for c in want if c not in header]
    if missing:
        raise RdipError(f"{csv}: missing column(s) {', '.join(missing)}")
    cols = [header.index(c) for c in want]
    data = np.loadtxt(csv, delimiter=",", skiprows=1, usecols=cols, ndmin=2)
    pfile = run_dir / "plant_params.toml"
    params = Params.from_toml(pfile) if pfile.is_file() else Params()
    return RunAngles(data[:, 0], data[:, 1].astype(int), data[:, 2:5], params)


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
    tmp = out.with_name(out.name + ".part")
    images[0].save(
        tmp,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=int(round(1000 / fps)),
        loop=0,
    )
    tmp.replace(out)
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
    tmp = out.with_name(out.stem + ".part" + out.suffix)
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"]
    cmd += ["-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-", "-an", "-vcodec", "libx264"]
    cmd += ["-pix_fmt", "yuv420p", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", str(tmp)]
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
        tmp.unlink(missing_ok=True)
        raise RdipError(f"ffmpeg failed ({code}): {err.strip()}")
    tmp.replace(out)
    return n
