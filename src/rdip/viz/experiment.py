"""Figures of the closed-loop experiment (the paper's Figures 10 and 11)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from rdip.core.equilibria import wrap_angle
from rdip.viz.feedforward import STATE_LABELS


def figure_experiment(log, schedule, title: str = "") -> Figure:
    """Reference (solid) and closed loop (dotted) for theta, alpha, beta and their rates, over
    the whole tour, transitions shaded and numbered (Figure 11). Angles are shown modulo 2 pi
    around the reference so windings do not hide the tracking."""
    fig = Figure(figsize=(13, 11), layout="constrained")
    axes = fig.subplots(6, 1, sharex=True)
    step = 5  # plot every 5 ms: the figure stays light, nothing of interest is lost
    t = log.t[::step]
    ref = log.x_ref[::step]
    true = log.x_true[::step].copy()
    true[:, 1:3] = ref[:, 1:3] + wrap_angle(true[:, 1:3] - ref[:, 1:3])
    for i, ax in enumerate(axes):
        ax.plot(t, ref[:, i], "-", lw=1.2, color="tab:blue", label="reference (model)")
        ax.plot(t, true[:, i], ":", lw=1.4, color="tab:red", label="closed loop")
        ax.set_ylabel(STATE_LABELS[i])
        ax.grid(alpha=0.3)
        for ph in schedule.phases:
            if ph.kind == "transition":
                a = ph.start * schedule.dt
                ax.axvspan(a, a + ph.n * schedule.dt, color="0.9", zorder=0)
                if i == 0:
                    ax.text(
                        a + 0.05,
                        1.02,
                        str(ph.transition),
                        transform=ax.get_xaxis_transform(),
                        fontsize=8,
                    )
    axes[0].legend(loc="lower right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def figure_gains(design, number: int) -> Figure:
    """K(t) of one transition, discrete (solid) and continuous (dashed), one panel per state
    (Figure 10)."""
    fig = Figure(figsize=(10, 8), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True).ravel()
    names = ("theta", "alpha", "beta", "theta_dot", "alpha_dot", "beta_dot", "int_theta")
    tk = design.t[:-1]
    for i, ax in enumerate(axes[:7]):
        ax.plot(tk, design.K_d[:, i], lw=1.2, label="discrete (1 kHz ZOH)")
        if design.K_c is not None:
            ax.plot(design.t, design.K_c[:, i], "--", lw=1.0, label="continuous (DRE)")
        ax.set_ylabel(f"K{i + 1} ({names[i]})")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    ax = axes[7]
    ax.semilogy(design.t, design.P_d_max_eig, lw=1.2)
    ax.set_ylabel("max eig P")
    ax.grid(alpha=0.3)
    for ax in axes[-2:]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"Transition {number}: time-varying LQ gains, u = u* - K (x - x*)")
    return fig


def figure_montecarlo(levels, rates: np.ndarray) -> Figure:
    """Success rate per transition (columns) and perturbation level (rows) as a heat map."""
    fig = Figure(figsize=(9, 1.2 + 0.5 * len(levels)), layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(100 * rates, vmin=0, vmax=100, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(rates.shape[1]), [str(k + 1) for k in range(rates.shape[1])])
    ax.set_yticks(range(len(levels)), [f"+-{p:g} %" for p in levels])
    ax.set_xlabel("transition")
    ax.set_ylabel("parameter perturbation")
    for i in range(rates.shape[0]):
        for j in range(rates.shape[1]):
            ax.text(j, i, f"{100 * rates[i, j]:.0f}", ha="center", va="center", fontsize=8)
    fig.colorbar(im, ax=ax, label="success rate [%]")
    return fig
