"""The ablation of a design (`rdip ablation`): each of its mechanisms switched off alone (its
fields set to their off values, as `--set` does), and what that costs on the evaluation seed:
whole tours at each perturbation level (`rdip montecarlo`) and every axis of the robustness
benchmark (`rdip robustness`).

Noise: the design itself flown on `seeds` (the evaluation seed first); a figure's noise is the
largest difference between any two of those seeds. The deterministic axes of the benchmark do
not depend on the seed (their noise is 0: any change is the mechanism's); the tours, noise and
pushes axes do. A mechanism earns its place when removing it costs more than the noise on at
least one figure; one whose removal costs less than the noise on every figure does not.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from rdip.design.file import Design
from rdip.design.schema import FIELD
from rdip.experiment.studies.compare import Figures, figures_of, study_settings


@dataclass(frozen=True)
class Mechanism:
    """One mechanism of a design: `keys` the fields that make it (switched off together);
    `off` values where the field's schema off value is not what "without it" means (the
    weights: the paper's)."""

    name: str
    what: str
    keys: tuple[str, ...]
    off: dict = field(default_factory=dict)

    def values(self) -> dict:
        """{key: its value without the mechanism}."""
        out = {}
        for k in self.keys:
            f = FIELD[k]
            out[k] = self.off.get(k, f.spec.off if f.spec.off is not None else f.default)
        return out

    def present(self, design: Design) -> bool:
        """The design has this mechanism (some field differs from its value without it)."""
        return any(design.get(k) != v for k, v in self.values().items())

    def without(self, design: Design) -> Design:
        """`design` with this mechanism switched off (renamed to say so)."""
        d = design.with_values(self.values())
        return d.renamed(f"{design.name}-without-{self.name}", f"{design.name} without {self.what}")


MECHANISMS = (
    Mechanism("stiff-hold", "the holds' weights (the paper's instead)", ("hold.q", "hold.r")),
    Mechanism(
        "stiff-tracking",
        "the tracking's weights (the paper's instead)",
        ("tracking.q", "tracking.r"),
    ),
    Mechanism(
        "friction-compensation",
        "the holds' Coulomb friction estimate and compensation",
        ("hold.coulomb_compensation",),
    ),
    Mechanism(
        "adaptive-tracking",
        "adaptive tracking (the parameter-error estimate and its compensation)",
        ("estimator.parameter_directions",),
    ),
    Mechanism(
        "estimate-bound", "the bound on the parameter estimate", ("estimator.parameter_bound",)
    ),
    Mechanism(
        "adaptive-rate-noise",
        "the adaptive filter's rate noise (the schema's default instead)",
        ("estimator.parameter_rate_noise",),
    ),
    Mechanism(
        "tube-rule",
        "the tube rule (the cheapest verified motion instead)",
        ("feedforward.candidate",),
    ),
    Mechanism(
        "transition-margins",
        "the margins of single transitions",
        ("feedforward.transitions",),
    ),
    Mechanism(
        "command-headroom",
        "the command limit beyond the catalogue's (and the drive's cap it needs)",
        ("controller.command_limit", "controller.drive_limit"),
    ),
    Mechanism("drive-limit", "the cap at the drive's limit", ("controller.drive_limit",)),
    Mechanism("lag-lead", "the feedforward's lead of the drive's lag", ("controller.drive_lag",)),
    Mechanism(
        "latency-estimate",
        "the estimate of an unknown command latency",
        ("controller.latency_max",),
    ),
)
MECHANISM_NAMES = tuple(m.name for m in MECHANISMS)


@dataclass(frozen=True)
class AblationStudy:
    """The base design's figures on every noise seed (`base[0]` the evaluation seed's), and
    each mechanism's design flown without it on the evaluation seed (`without`)."""

    design: Design
    seeds: tuple[int, ...]
    base: list[Figures]
    without: dict[str, Figures]
    settings: dict

    def noise(self) -> dict[str, float]:
        """{figure: the largest difference between two seeds' values of the base design}."""
        flats = [f.flat() for f in self.base]
        return {k: max(f[k] for f in flats) - min(f[k] for f in flats) for k in flats[0]}

    def cost(self, name: str) -> dict[str, float]:
        """{figure: base - without mechanism `name`} on the evaluation seed (> 0: it helps)."""
        b, w = self.base[0].flat(), self.without[name].flat()
        return {k: b[k] - w[k] for k in b}

    def earns_its_place(self, name: str) -> bool:
        """Removing it costs more than the seed-to-seed noise on at least one figure."""
        noise = self.noise()
        return any(c > noise[k] + 1e-12 for k, c in self.cost(name).items())

    def as_dict(self) -> dict:
        return {
            "design": self.design.name,
            "design_hash": self.design.content_hash(),
            "seeds": list(self.seeds),
            "settings": self.settings,
            "base": [f.as_dict() for f in self.base],
            "noise": self.noise(),
            "mechanisms": {
                m.name: {
                    "what": m.what,
                    "fields": m.values(),
                    "figures": self.without[m.name].as_dict(),
                    "cost": self.cost(m.name),
                    "earns_its_place": self.earns_its_place(m.name),
                }
                for m in MECHANISMS
                if m.name in self.without
            },
        }

    def table(self) -> str:
        """The Markdown table of docs/reference/design.md#ablation: one row per mechanism switched off,
        its figures, and whether it earns its place."""
        names = list(self.base[0].flat())
        head = "| switched off | " + " | ".join(n.replace("axis ", "") for n in names)
        head += " | earns its place |"
        rows = [head, "|---" * (len(names) + 2) + "|"]

        def cells(values: dict) -> str:
            return " | ".join(f"{values[n]:.3f}" for n in names)

        rows.append(
            f"| nothing (`{self.design.name}`, seed {self.seeds[0]}) | {cells(self.base[0].flat())} | |"
        )
        noise = self.noise()
        rows.append(
            f"| seed-to-seed noise (seeds {', '.join(map(str, self.seeds))}) | {cells(noise)} | |"
        )
        for m in MECHANISMS:
            if m.name not in self.without:
                continue
            cost = self.cost(m.name)
            vals = self.without[m.name].flat()
            marked = " | ".join(
                f"**{vals[n]:.3f}**" if cost[n] > noise[n] + 1e-12 else f"{vals[n]:.3f}"
                for n in names
            )
            rows.append(
                f"| {m.name} | {marked} | {'yes' if self.earns_its_place(m.name) else 'no'} |"
            )
        return "\n".join(rows) + "\n"


def run_ablation(
    design: Design,
    plan_for: Callable[[Design], object],
    mechanisms: Sequence[Mechanism] = MECHANISMS,
    seeds: Sequence[int] = (0, 1, 2),
    levels: Sequence[float] = (5.0, 10.0),
    trials: int = 200,
    bench_trials: int = 3,
    workers: int = 1,
    progress=print,
) -> AblationStudy:
    """Fly `design` on every seed and each mechanism it has switched off on seeds[0];
    `plan_for(design)` plans a design's tour (rdip.experiment.tour.plan.plan_tour, solving
    or taking from the cache what a mechanism's feedforward changes)."""
    progress(f"ablation of design '{design.name}': the design itself on seeds {list(seeds)}")
    plan = plan_for(design)
    base = [figures_of(plan, levels, trials, bench_trials, s, workers, progress) for s in seeds]
    without = {}
    for m in mechanisms:
        if not m.present(design):
            progress(f"  {m.name}: not in design '{design.name}'; skipped")
            continue
        progress(f"  without {m.name} ({', '.join(f'{k} = {v}' for k, v in m.values().items())})")
        d = m.without(design)
        without[m.name] = figures_of(
            plan_for(d), levels, trials, bench_trials, seeds[0], workers, progress
        )
    settings = study_settings(levels, trials, bench_trials)
    return AblationStudy(design, tuple(seeds), base, without, settings)
