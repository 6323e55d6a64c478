"""Offscreen frames of the rig from MuJoCo (needs an OpenGL backend: EGL, OSMesa or GLFW).

MuJoCo picks its GL backend from the environment variable MUJOCO_GL when it is first imported,
so `find_backend` probes candidates in child processes and the caller sets MUJOCO_GL before
importing MuJoCo. On a machine without a GPU or display, Debian's `libosmesa6` plus PyPI's
`PyOpenGL` with MUJOCO_GL=osmesa works. `RigRenderer` closes its renderer explicitly (on
`close()` or leaving the `with` block) to avoid an error at interpreter exit.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from rdip.core.params import Params

_PROBE = (
    "import mujoco\n"
    'm = mujoco.MjModel.from_xml_string(\'<mujoco><worldbody><geom size="0.1"/></worldbody>'
    "</mujoco>')\n"
    "r = mujoco.Renderer(m, 32, 32)\n"
    "r.update_scene(mujoco.MjData(m))\n"
    "assert r.render().shape == (32, 32, 3)\n"
    "r.close()\n"
)


def backend_candidates() -> list[str]:
    """MUJOCO_GL if set, else glfw (with a display), egl, osmesa."""
    env = os.environ.get("MUJOCO_GL")
    if env:
        return [env]
    display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return (["glfw"] if display else []) + ["egl", "osmesa"]


def probe_backend(name: str, timeout: float = 60.0) -> tuple[bool, str]:
    """Can MuJoCo render offscreen with MUJOCO_GL=name? (ok, last line of the error)."""
    env = dict(os.environ, MUJOCO_GL=name)
    if name in ("egl", "osmesa"):
        env.setdefault("PYOPENGL_PLATFORM", name)
    try:
        p = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=timeout
        )
    except (OSError, subprocess.TimeoutExpired) as e:
        return False, str(e)
    if p.returncode == 0:
        return True, ""
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
    return False, lines[-1] if lines else f"exit code {p.returncode}"


def find_backend() -> tuple[str | None, dict[str, str]]:
    """The first backend that renders, and the reason each earlier candidate failed."""
    reasons = {}
    for name in backend_candidates():
        ok, why = probe_backend(name)
        if ok:
            return name, reasons
        reasons[name] = why
    return None, reasons


def use_backend(name: str) -> None:
    """Select the backend for this process; must run before MuJoCo is first imported."""
    if "mujoco" in sys.modules and os.environ.get("MUJOCO_GL") != name:
        raise RuntimeError("MuJoCo is already imported: its GL backend can no longer change")
    os.environ["MUJOCO_GL"] = name
    if name in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", name)


class RigRenderer:
    """Frames (height, width, 3) uint8 of the rig at given angles, from a fixed camera that
    looks at the arm tip from 35 degrees off the arm, slightly from above."""

    def __init__(self, params: Params, width: int = 320, height: int = 240):
        import mujoco

        from rdip.rig.mujoco.mjcf import compile_model

        self._mj = mujoco
        self.model = compile_model(params)
        self.data = mujoco.MjData(self.model)
        self._renderer = mujoco.Renderer(self.model, height, width)
        cam = mujoco.MjvCamera()
        reach = params.L1 + 2 * params.l2
        cam.lookat[:] = (0.6 * params.R1, 0.0, 0.0)
        cam.distance = 2.3 * reach + params.R1
        cam.azimuth = 35.0
        cam.elevation = -12.0
        self.camera = cam

    def frame(self, theta: float, alpha: float, beta: float) -> np.ndarray:
        self.data.qpos[:] = (theta, alpha, beta)
        self._mj.mj_kinematics(self.model, self.data)
        self._mj.mj_camlight(self.model, self.data)
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> RigRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
