"""The solve summary: one row per solved transition, from the trajectory sidecars."""

from __future__ import annotations

from rdip.core.textable import format_table
from rdip.feedforward.batch import BatchItem


def _path(meta: dict) -> str:
    """How the solution was found: the full search, or continued from a library motion."""
    path = meta.get("path") or {"search": "full"}
    if path.get("search") != "continued":
        return "search"
    return f"{'shipped' if path.get('from_shipped') else 'yours'} {path['from'][:8]}"


def solve_table(items: list[BatchItem]) -> str:
    """Plain-text table: duration, cost, iterations, time (or where it came from: the cache,
    the library), how it was found (search, or continued from which library motion), mesh,
    verification, limit use."""
    rows = []
    for it in items:
        m = it.stored.meta
        v = m["verification"]
        use = v["limit_use_percent"]
        iters = sum(a["iterations"] for a in m["attempts"])
        rows.append(
            (
                m["transition"]["number"],
                f"{m['transition']['start']} -> {m['transition']['end']}",
                f"{m['transition']['T']:.3f}",
                f"{m['transition']['T'] / m.get('catalogue_T', m['transition']['T']):.2f}",
                f"{m['energy']:.2f}",
                iters,
                ("cached" if it.source == "cache" else it.source)
                if it.from_cache
                else f"{m['pipeline_wall_time_s']:.2f}",
                _path(m),
                m["n_segments"],
                f"{v['dynamics_error_angles_rad']:.1e}",
                f"{v['window_error_rad']:.1e}",
                f"{use['theta']:.1f}",
                f"{use['theta_dot']:.1f}",
                f"{use['u']:.1f}",
                "verified" if v["passed"] else "FAILED",
            )
        )
    return format_table(
        (
            "#",
            "transition",
            "T [s]",
            "T/T_cat",
            "J [rad^2/s^3]",
            "iter",
            "time [s]",
            "path",
            "N",
            "dyn err [rad]",
            "10ms err [rad]",
            "theta %",
            "thdot %",
            "u %",
            "status",
        ),
        rows,
        left=(0, 1, 7, 14),
    )
