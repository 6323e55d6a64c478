"""The fit-quality figure: measured against simulated angles, and the residuals (headless)."""

from __future__ import annotations

from matplotlib.figure import Figure

from rdip.identify.estimate import Estimate

_LABEL = {"alpha": r"$\alpha$", "beta": r"$\beta$"}


def figure_fit(est: Estimate) -> Figure:
    """One row per fitted angle: measured (dots) and simulated (line) [rad], and below each the
    residual simulated - measured [mrad] with its RMS in the title."""
    n = len(est.outputs)
    fig = Figure(figsize=(10, 3.2 * n + 0.6), layout="constrained")
    axes = fig.subplots(2 * n, 1, sharex=True, height_ratios=[3, 1.3] * n)
    stride = max(1, est.t.size // 4000)
    for j, name in enumerate(est.outputs):
        ax, ar = axes[2 * j], axes[2 * j + 1]
        ax.plot(
            est.t[::stride], est.measured[::stride, j], ".", ms=1.5, color="0.45", label="measured"
        )
        ax.plot(est.t, est.simulated[:, j], lw=1.0, color="C0", label="simulated (fit)")
        ax.set_ylabel(f"{_LABEL.get(name, name)} [rad]")
        ax.legend(loc="upper right", fontsize=8)
        res = 1e3 * (est.simulated[:, j] - est.measured[:, j])
        ar.plot(est.t, res, lw=0.6, color="C3")
        ar.set_ylabel("residual [mrad]")
        ar.set_title(f"RMS {1e3 * est.rms[name]:.3f} mrad", fontsize=8, loc="right")
    axes[-1].set_xlabel("t [s]")
    free = [n for n in est.names if not n.endswith("0")]
    text = ", ".join(f"{n} = {est.value(n):.5g} ± {est.std_error(n):.2g}" for n in free)
    fig.suptitle(f"output-error fit ({est.model} pendulum model): {text}", fontsize=9)
    return fig
