"""Figures of the feedforward trajectories (the paper's Figures 8 and 9)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from rdip.feedforward.files import StoredTrajectory

# Axis labels of the six plotted states (int_theta is not plotted), shared by every figure.
STATE_LABELS = (
    r"$\theta$ [rad]",
    r"$\alpha$ [rad]",
    r"$\beta$ [rad]",
    r"$\dot\theta$ [rad/s]",
    r"$\dot\alpha$ [rad/s]",
    r"$\dot\beta$ [rad/s]",
)


def figure_states(stored: StoredTrajectory):
    """All states and u of one transition (Figure 8 of the paper for transition 11), with the
    limits drawn as dashed lines."""
    tr = stored.meta["transition"]
    lim = tr["limits"]
    s = stored.sampled
    fig = Figure(figsize=(10, 9), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True)
    panels = [
        (0, lim["theta_max"]),
        (1, None),
        (2, None),
        (3, lim["theta_dot_max"]),
        (4, lim.get("alpha_dot_max")),
        (5, lim.get("beta_dot_max")),
    ]
    for ax, (i, bound) in zip(axes.ravel()[:6], panels, strict=True):
        ax.plot(s.t, s.x[:, i], lw=1.4)
        ax.plot(stored.knots.t, stored.knots.x[:, i], ".", ms=2, color="0.4", label="knots")
        if bound:
            for b in (-bound, bound):
                ax.axhline(b, ls="--", lw=0.8, color="tab:red")
        ax.set_ylabel(STATE_LABELS[i])
        ax.grid(alpha=0.3)
    ax = axes[3, 0]
    ax.plot(s.t, s.x[:, 6], lw=1.4)
    ax.set_ylabel(r"$\int\theta\,dt$ [rad s]")
    ax.grid(alpha=0.3)
    ax = axes[3, 1]
    ax.plot(s.t, s.u, lw=1.4, color="tab:green")
    for b in (-lim["u_max"], lim["u_max"]):
        ax.axhline(b, ls="--", lw=0.8, color="tab:red")
    ax.set_ylabel(r"$u=\ddot\theta$ [rad/s$^2$]")
    ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(
        f"Transition {tr['number']}: {tr['start']} -> {tr['end']}, "
        f"T = {tr['T']:g} s, J = {stored.energy:.1f} "
        f"({stored.meta['transcription']}, N = {stored.meta['n_segments']})"
    )
    return fig


def figure_inputs(stored: list[StoredTrajectory]):
    """u*(t) of every transition on one page, limits dashed (Figure 9 of the paper)."""
    n = len(stored)
    cols = 3
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(12, 2.4 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, st in zip(axes.ravel(), stored, strict=False):
        tr = st.meta["transition"]
        u_max = tr["limits"]["u_max"]
        ax.plot(st.sampled.t, st.sampled.u, lw=1.2, color="tab:green")
        for b in (-u_max, u_max):
            ax.axhline(b, ls="--", lw=0.8, color="tab:red")
        ax.set_title(
            f"{tr['number']}: {tr['start']} -> {tr['end']}  (J = {st.energy:.0f})", fontsize=9
        )
        ax.set_ylim(-1.15 * u_max, 1.15 * u_max)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel(r"$u^*$ [rad/s$^2$]")
    return fig


def save_figure(fig: Figure, path) -> None:
    """Save as PNG, atomically. (Figures are built without pyplot: headless, no global state.)"""
    import io
    from pathlib import Path

    from rdip.core.fileio import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(Path(path), buf.getvalue())


def write_solve_figures(folder, stored: list[StoredTrajectory], showcase: int) -> int:
    """Figures 8 (transition `showcase`, else the first) and 9 into a solve folder (names:
    rdip.feedforward.batch); returns the number Figure 8 shows."""
    from pathlib import Path

    from rdip.feedforward.batch import FIGURE_INPUTS, FIGURE_STATES

    one = next((s for s in stored if s.number == showcase), stored[0])
    save_figure(figure_states(one), Path(folder) / FIGURE_STATES)
    save_figure(figure_inputs(stored), Path(folder) / FIGURE_INPUTS)
    return one.number
