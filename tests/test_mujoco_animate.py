"""`rdip animate` (issue 5, item 4): a swing-up drawn frame by frame, hanging first, up last.

The run folder is synthetic (a smooth EP0 -> EP3 swing on a fixed arm) so the test does not
need a 65 s tour. MuJoCo rendering runs in a child process with MUJOCO_GL chosen there (MuJoCo
fixes its GL backend at first import); it is skipped when no backend works here.
"""

import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image, ImageSequence

from rdip.cli import main
from rdip.core.params import Params
from rdip.viz.animation import frame_angles, load_run, window
from rdip.viz.linedraw import LineRenderer, rig_points

YELLOW = np.array([242, 178, 25])  # pendulum 2, COLOURS["pend2"] * 255


def _write_run(path, seconds=1.2, dt=1e-3):
    n = int(round(seconds / dt))
    t = np.arange(n) * dt
    s = np.clip((t - 0.2) / 0.8, 0, 1)
    s = s * s * (3 - 2 * s)  # smooth 0 -> 1 between 0.2 s and 1.0 s
    alpha = -np.pi * (1 - s)
    beta = np.zeros(n)
    trans = np.where((t >= 0.2) & (t < 1.0), 11, 0)
    names = ("theta", "alpha", "beta", "theta_dot", "alpha_dot", "beta_dot", "int_theta")
    header = ["t", "mode", "transition", "theta_meas", "alpha_meas", "beta_meas"]
    header += [f"{k}_{s_}" for s_ in ("est", "ref", "true") for k in names] + ["u", "u_actual"]
    cols = {h: np.zeros(n) for h in header}
    cols["t"], cols["transition"] = t, trans
    cols["alpha_true"], cols["beta_true"] = alpha, beta
    path.mkdir()
    np.savetxt(
        path / "experiment.csv",
        np.column_stack([cols[h] for h in header]),
        delimiter=",",
        header=",".join(header),
        comments="",
        fmt="%.10g",
    )
    return path


def _frames(gif):
    """Decoded frames and the total play time [ms] (Pillow merges identical consecutive frames
    into one of longer duration, so the count can be below the number written)."""
    im = Image.open(gif)
    frames, total = [], 0
    for f in ImageSequence.Iterator(im):
        frames.append(np.asarray(f.convert("RGB")))
        total += f.info["duration"]
    return frames, total


def _row_of(img, colour, tol=60):
    """Mean image row of the pixels close to `colour` (smaller = higher in the picture)."""
    mask = np.abs(img.astype(int) - colour).sum(axis=2) < tol
    assert mask.sum() > 10, "colour not found in frame"
    return np.nonzero(mask)[0].mean()


def test_rig_points_geometry():
    p = Params()
    seg = rig_points(p, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(seg["pend2"][1], [p.R1 + p.r2, 0, p.L1 + 2 * p.l2])
    seg = rig_points(p, 0.0, 0.5, 0.0)
    assert seg["pend1"][1][1] > 0  # positive alpha tilts toward +y (docs/reference/model.md)


def test_window_and_frame_sampling(tmp_path):
    run = load_run(_write_run(tmp_path / "run"))
    t0, t1 = window(run, 11)
    assert t0 == pytest.approx(0.0, abs=1e-9) and t1 == pytest.approx(run.t[-1])
    times, ang = frame_angles(run, t0, t1, fps=10)
    assert len(times) == 12 and ang[0, 1] == pytest.approx(-np.pi)
    assert abs(ang[-1, 1]) < 1e-9


def test_line_drawing_fallback_swing_up(tmp_path):
    run = _write_run(tmp_path / "run")
    out = tmp_path / "a.gif"
    assert main(["animate", "--run", str(run), "--out", str(out), "--renderer", "lines"]) == 0
    frames, total_ms = _frames(out)
    assert total_ms == 30 * 40 and frames[0].shape == (240, 320, 3)
    # pendulum 2 hangs below the pivot in the first frame and stands above it in the last
    assert _row_of(frames[0], YELLOW) > _row_of(frames[-1], YELLOW) + 40


def test_line_renderer_frames_differ():
    with LineRenderer(Params(), 160, 120) as r:
        a, b = r.frame(0, -np.pi, 0), r.frame(0, 0, 0)
    assert a.shape == (120, 160, 3) and np.abs(a.astype(int) - b).sum() > 0


def test_bad_output_suffix(tmp_path, capsys):
    run = _write_run(tmp_path / "run")
    assert main(["animate", "--run", str(run), "--out", str(tmp_path / "a.avi")]) == 2
    assert "expected a .gif or .mp4" in capsys.readouterr().err


def test_existing_output_needs_force_and_never_goes_into_the_run(tmp_path, capsys):
    """An existing animation is replaced only with --force; the run folder (the input) and a
    link are never written, and both are refused before any frame is drawn."""
    run = _write_run(tmp_path / "run")
    out = tmp_path / "a.gif"
    out.write_bytes(b"my older animation")
    argv = ["animate", "--run", str(run), "--out", str(out), "--renderer", "lines", "--fps", "5"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "exists (use --force to overwrite)" in err and "Traceback" not in err
    assert out.read_bytes() == b"my older animation"
    for bad, words in ((run / "a.gif", "an input"), (tmp_path / "ln.gif", "symbolic link")):
        if bad.name == "ln.gif":
            bad.symlink_to(out)
        assert main([*argv[:4], str(bad), *argv[5:], "--force"]) == 2
        assert words in capsys.readouterr().err
    assert sorted(p.name for p in run.iterdir()) == ["experiment.csv"]
    assert main([*argv, "--force"]) == 0
    assert _frames(out)[0][0].shape == (240, 320, 3)


def test_unknown_transition(tmp_path, capsys):
    run = _write_run(tmp_path / "run")
    code = main(
        ["animate", "--run", str(run), "--out", str(tmp_path / "a.gif"), "--transition", "3"]
    )
    assert code == 2 and "not in this run" in capsys.readouterr().err


def _gl_backend():
    pytest.importorskip("mujoco")
    from rdip.rig.mujoco.render import find_backend

    name, _ = find_backend()
    if name is None:
        pytest.skip("no OpenGL backend for MuJoCo here (EGL/OSMesa/GLFW)")
    return name


def test_mujoco_render_swing_up(tmp_path):
    name = _gl_backend()
    run = _write_run(tmp_path / "run")
    out = tmp_path / "m.gif"
    env = dict(os.environ, MUJOCO_GL=name)
    code = (
        "import sys; from rdip.cli import main; "
        f"sys.exit(main(['animate', '--run', {str(run)!r}, '--out', {str(out)!r}, "
        "'--renderer', 'mujoco', '--fps', '10']))"
    )
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "renderer mujoco" in p.stdout
    assert "Error" not in p.stderr  # the renderer was closed cleanly
    frames, total_ms = _frames(out)
    assert total_ms == 12 * 100
    # MuJoCo's pendulum 2 (yellow, lit): mostly red+green, little blue
    first, last = frames[0].astype(int), frames[-1].astype(int)

    def yellow_rows(img):
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        mask = (g - b > 40) & (r - b > 60)  # yellow-orange; excludes red pendulum 1
        assert mask.sum() > 10
        return np.nonzero(mask)[0].mean()

    assert yellow_rows(first) > yellow_rows(last) + 20


def test_falls_back_to_the_line_drawing_without_a_backend(tmp_path, monkeypatch, capsys):
    pytest.importorskip("mujoco")
    monkeypatch.setenv("MUJOCO_GL", "no-such-backend")
    run = _write_run(tmp_path / "run")
    out = tmp_path / "f.gif"
    assert main(["animate", "--run", str(run), "--out", str(out), "--fps", "5"]) == 0
    cap = capsys.readouterr()
    assert "falling back to the Matplotlib line drawing" in cap.err
    assert "renderer lines" in cap.out and out.is_file()


def test_the_animation_never_writes_through_a_link_or_a_fixed_temporary_name(tmp_path):
    """A user's file at the old fixed temporary name and a link as --out are both left alone."""
    from rdip.core.errors import RdipError
    from rdip.viz.animation import write_frames

    frames = [np.full((8, 8, 3), v, dtype=np.uint8) for v in (0, 128, 255)]
    out = tmp_path / "a.gif"
    mine = tmp_path / "a.gif.part"
    mine.write_text("the user's file")
    assert write_frames(frames, out, 10.0) == 3
    assert out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert mine.read_text() == "the user's file"
    target = tmp_path / "target.txt"
    target.write_text("keep")
    link = tmp_path / "link.gif"
    link.symlink_to(target)
    with pytest.raises(RdipError, match="link"):
        write_frames(frames, link, 10.0)
    assert target.read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "a.gif",
        "a.gif.part",
        "link.gif",
        "target.txt",
    ]
