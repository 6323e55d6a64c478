"""`rdip animate`: an animation of a run folder, rendered by MuJoCo where an OpenGL backend is
available, else by the Matplotlib line drawing of the rig (every user gets an animation).

Wired into the main parser by `rdip.cli.main.build_parser` through `register(subparsers)`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rdip.cli.common import add_force, command, integer, nonnegative_int, protected_caches, real
from rdip.core.errors import RdipError

# Frames: at most MuJoCo's offscreen framebuffer (<global offwidth/offheight> of
# rdip.rig.mujoco.mjcf), at most 100 per second (a GIF's delays are in 10 ms steps), at most 1000
# simulated seconds per real second (the whole tour in well under a second).
MAX_WIDTH, MAX_HEIGHT = 1280, 960
MAX_FPS = 100.0
MAX_SPEED = 1000.0


def register(subparsers) -> argparse.ArgumentParser:
    p = command(subparsers, "animate", cmd_animate)
    p.add_argument("--run", metavar="DIR", required=True, help="run folder written by `rdip run`")
    p.add_argument(
        "--out",
        metavar="FILE",
        required=True,
        help="output file, .gif or .mp4, outside the run folder (an existing one only with --force)",
    )
    add_force(p, "file")
    p.add_argument(
        "--transition",
        type=nonnegative_int,
        default=None,
        metavar="K",
        help="animate transition K with a little of the holds around it (default: the run's "
        "showcase transition, 11 for the paper's catalogue); 0 animates the whole run",
    )
    p.add_argument(
        "--fps",
        type=real(0.0, MAX_FPS, lo_open=True),
        default=25.0,
        help="frames per second (default 25)",
    )
    p.add_argument(
        "--speed",
        type=real(0.0, MAX_SPEED, lo_open=True),
        default=1.0,
        help="simulated seconds per real second (default 1)",
    )
    p.add_argument(
        "--width",
        type=integer(16, MAX_WIDTH, "a width in pixels"),
        default=320,
        help="frame width in pixels (default 320)",
    )
    p.add_argument(
        "--height",
        type=integer(16, MAX_HEIGHT, "a height in pixels"),
        default=240,
        help="frame height in pixels (default 240)",
    )
    p.add_argument(
        "--renderer",
        choices=("auto", "mujoco", "lines"),
        default="auto",
        help="auto (default): MuJoCo if it can render here, else the line drawing",
    )
    return p


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _choose_renderer(kind: str) -> str:
    """'mujoco' (with MUJOCO_GL set for this process) or 'lines'."""
    if kind == "lines":
        return "lines"
    try:
        import importlib.util

        have_mujoco = importlib.util.find_spec("mujoco") is not None
    except ValueError:
        have_mujoco = False
    if not have_mujoco:
        why = "the Python package 'mujoco' is not installed"
    else:
        from rdip.rig.mujoco.render import find_backend, use_backend

        name, reasons = find_backend()
        if name is not None:
            use_backend(name)
            _say(f"rdip animate: rendering with MuJoCo (MUJOCO_GL={name})")
            return "mujoco"
        why = "no OpenGL backend for MuJoCo works here (" + "; ".join(
            f"{k}: {v}" for k, v in reasons.items()
        )
        why += "); on Debian: apt-get install libosmesa6, pip install PyOpenGL, MUJOCO_GL=osmesa"
    if kind == "mujoco":
        raise RdipError(f"cannot render with MuJoCo: {why}")
    _say(f"rdip animate: {why}; falling back to the Matplotlib line drawing")
    return "lines"


def cmd_animate(args) -> int:
    """animation (.gif or .mp4) of a run folder

    Render the true motion recorded in a run folder (the experiment log of `rdip run`) as an
    animation: MuJoCo's offscreen renderer where an OpenGL backend works (EGL, OSMesa, GLFW;
    set MUJOCO_GL to choose), otherwise the Matplotlib 3-D line drawing. Default: the run's
    showcase transition (the swing-up from all links down to all up when its catalogue has
    one, transition 11 of the paper).
    """
    from rdip.core.guards import check_output_file
    from rdip.viz.animation import FORMATS, frame_angles, load_run, window, write_frames

    out = Path(args.out)
    if out.suffix.lower() not in FORMATS:
        raise RdipError(f"--out {out}: expected a .gif or .mp4 file name")
    check_output_file(out, args.force, (Path(args.run),), protected_caches(args))
    run = load_run(args.run)
    number = run.showcase if args.transition is None else args.transition
    if number == 0:
        number = None
    t0, t1 = window(run, number)
    times, angles = frame_angles(run, t0, t1, args.fps, args.speed)
    kind = _choose_renderer(args.renderer)
    if kind == "mujoco":
        from rdip.rig.mujoco.render import RigRenderer as Renderer
    else:
        from rdip.viz.linedraw import LineRenderer as Renderer
    start = time.perf_counter()
    with Renderer(run.params, args.width, args.height) as r:
        n = write_frames((r.frame(*a) for a in angles), out, args.fps)
    el = time.perf_counter() - start
    what = "the whole run" if number is None else f"transition {number}"
    print(
        f"wrote {out}: {n} frames {args.width}x{args.height} at {args.fps:g} fps, {what} "
        f"(t = {t0:.2f} .. {times[-1]:.2f} s), renderer {kind}, {1e3 * el / max(n, 1):.0f} ms/frame"
    )
    return 0
