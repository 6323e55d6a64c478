"""What a run over a link records about the link itself: frames, losses, the host's loop
latency (a SAMPLE decoded -> its COMMAND written) and the interval between SAMPLEs, as figures
and a histogram (`link_timing.json` and its figure in the run folder)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

HIST_EDGES_US = np.array([0, 25, 50, 75, 100, 150, 200, 300, 500, 750, 1000, 2000, 5000, 1e9])


@dataclass
class LinkStats:
    """Counters of one flight. latency_us / interval_us: per answered sample [us]."""

    samples: int = 0  # SAMPLEs accepted
    commands: int = 0  # COMMANDs sent
    lost: int = 0  # sequence numbers never received
    corrupt: int = 0  # frames that failed COBS / CRC / layout
    out_of_order: int = 0  # duplicated or older sequence numbers
    unexpected: int = 0  # valid frames of another type than SAMPLE
    late: int = 0  # SAMPLEs arriving later than the limit after the previous one
    rig_missed: int = 0  # SAMPLEs whose status says the rig missed our previous command
    rig_bad_frames: int = 0  # SAMPLEs whose status says the rig got a bad frame from us
    skipped: int = 0  # samples not answered because a newer one was already queued
    latency_us: list[float] = field(default_factory=list)
    interval_us: list[float] = field(default_factory=list)

    def host_deadline_misses(self, period_us: float) -> int:
        """Samples whose command was written more than one period after the SAMPLE arrived."""
        return int(np.count_nonzero(np.asarray(self.latency_us) > period_us))

    def as_dict(self, period_us: float) -> dict:
        lat = np.asarray(self.latency_us, dtype=float)
        gap = np.asarray(self.interval_us, dtype=float)

        def pct(a: np.ndarray) -> dict:
            if a.size == 0:
                return dict.fromkeys(("median", "p99", "p99_9", "max"))
            q = np.percentile(a, [50, 99, 99.9])
            return {"median": q[0], "p99": q[1], "p99_9": q[2], "max": float(a.max())}

        counts, _ = np.histogram(lat, bins=HIST_EDGES_US)
        return {
            "samples": self.samples,
            "commands": self.commands,
            "frames_lost": self.lost,
            "frames_corrupt": self.corrupt,
            "frames_out_of_order": self.out_of_order,
            "frames_unexpected": self.unexpected,
            "frames_late": self.late,
            "rig_missed_commands": self.rig_missed,
            "rig_bad_frames": self.rig_bad_frames,
            "samples_skipped": self.skipped,
            "host_deadline_misses": self.host_deadline_misses(period_us),
            "period_us": period_us,
            "latency_us": {k: (None if v is None else float(v)) for k, v in pct(lat).items()},
            "interval_us": {k: (None if v is None else float(v)) for k, v in pct(gap).items()},
            "latency_histogram": {
                "edges_us": [float(e) for e in HIST_EDGES_US[:-1]] + ["inf"],
                "counts": counts.tolist(),
            },
        }


def figure_latency(stats: LinkStats, period_us: float, title: str):
    """Histograms of the loop latency and of the SAMPLE interval [us], the period marked."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    for ax, data, what in (
        (axes[0], stats.latency_us, "host loop latency: SAMPLE decoded -> COMMAND written"),
        (axes[1], stats.interval_us, "interval between SAMPLEs (arrival at the host)"),
    ):
        a = np.asarray(data, dtype=float)
        if a.size:
            hi = max(float(np.percentile(a, 99.9)) * 1.5, period_us * 1.2)
            ax.hist(np.minimum(a, hi), bins=120, range=(0, hi), color="#4477aa")
            ax.set_yscale("log")
        ax.axvline(period_us, color="#cc3311", ls="--", lw=1, label=f"period {period_us:g} us")
        ax.set_xlabel("[us]")
        ax.set_ylabel("samples")
        ax.set_title(what, fontsize=9)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    return fig
