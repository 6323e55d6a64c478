"""The rig as a Matplotlib 3-D line drawing: the fallback picture where MuJoCo cannot render.

Same geometry and colours as the MJCF (rdip.rig.mujoco.mjcf): arm (blue) from the axis to the
pivot at R1; pendulum 1 (red) from the pivot, length L1; pendulum 2 (yellow) from pivot 2,
radially offset by r2, drawn 2 l2 long. Needs no MuJoCo.
"""

from __future__ import annotations

import numpy as np

from rdip.core.params import Params


def rig_points(params: Params, theta: float, alpha: float, beta: float) -> dict[str, np.ndarray]:
    """World coordinates [m] (z up) of the segments: 'arm', 'pend1', 'pend2', each (2, 3)."""
    p = params
    er = np.array([np.cos(theta), np.sin(theta), 0.0])
    et = np.array([-np.sin(theta), np.cos(theta), 0.0])
    ez = np.array([0.0, 0.0, 1.0])
    pivot1 = p.R1 * er
    pivot2 = pivot1 + p.L1 * (np.sin(alpha) * et + np.cos(alpha) * ez)
    base2 = pivot2 + p.r2 * er
    tip2 = base2 + 2 * p.l2 * (np.sin(alpha + beta) * et + np.cos(alpha + beta) * ez)
    return {
        "arm": np.array([np.zeros(3), pivot1]),
        "pend1": np.array([pivot1, pivot2]),
        "pend2": np.array([base2, tip2]),
    }


COLOURS = {"arm": (0.2, 0.4, 0.8), "pend1": (0.85, 0.3, 0.2), "pend2": (0.95, 0.7, 0.1)}


class LineRenderer:
    """Frames (height, width, 3) uint8 of the line drawing (Agg canvas, headless)."""

    def __init__(self, params: Params, width: int = 320, height: int = 240):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.params = params
        dpi = 100
        self.fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(projection="3d")
        self.fig.subplots_adjust(0, 0, 1, 1)
        reach = params.R1 + params.L1 + 2 * params.l2
        self.ax.set_xlim(-reach, reach)
        self.ax.set_ylim(-reach, reach)
        self.ax.set_zlim(-reach, reach)
        self.ax.set_box_aspect((1, 1, 1))
        self.ax.view_init(elev=12, azim=-145)
        self.ax.set_xticklabels([])
        self.ax.set_yticklabels([])
        self.ax.set_zticklabels([])
        self.ax.plot([0, 0], [0, 0], [-reach, 0], color="0.3", lw=4)
        self.lines = {
            k: self.ax.plot([], [], [], color=c, lw=3, solid_capstyle="round")[0]
            for k, c in COLOURS.items()
        }

    def frame(self, theta: float, alpha: float, beta: float) -> np.ndarray:
        for k, seg in rig_points(self.params, theta, alpha, beta).items():
            self.lines[k].set_data_3d(seg[:, 0], seg[:, 1], seg[:, 2])
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()

    def close(self) -> None:
        self.fig.clear()

    def __enter__(self) -> LineRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
