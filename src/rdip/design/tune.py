"""`rdip tune`: choose a design's weights by seeded flights, not by hand.

A greedy coordinate search: from a base design, each knob in `KNOBS` is scaled by each of its
factors in turn; a change is kept when it raises the score by more than `min_gain`. The score
is the mean whole-tour success rate over the tuning levels (`trials` seeded tours per level),
or, with the benchmark, the mean of that and the robustness benchmark's overall score on the
same tuning seed (rdip.experiment.studies.robustness). Rounds repeat until one changes nothing or
`rounds` are done. Every candidate is flown on the same tuning seeds (default 1000: disjoint
from the evaluation seed 0 that `rdip montecarlo`, `rdip robustness` and the docs quote), so
candidates are compared on common random numbers. A candidate the design file refuses (e.g. a
command limit above 10) or beyond a cap (`caps`: the drive limit at the rig's saturation) is
not flown. The knobs that change the feedforward's choice (margins; with the tube rule, the
weights) re-solve or re-choose the trajectories (cached once solved).

Each evaluation costs one gain design (seconds), `trials x levels` tours (about 0.1 s of one
core each, compiled loop) and, with the benchmark, its 5,616 flights of 7 s (~1 min on 2
cores); the history of every evaluation is kept with the tuned design's provenance.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rdip.core.model import STATE_NAMES
from rdip.design.fields import DesignError
from rdip.design.file import Design

Getter = Callable[[Design], float]
Setter = Callable[[Design, float], Design]
SHORT = ("theta", "alpha", "beta", "theta_dot", "alpha_dot", "beta_dot", "int_theta")
assert len(SHORT) == len(STATE_NAMES)


def _field(key: str) -> tuple[Getter, Setter]:
    """A scalar field of the design ("section.name")."""
    return (lambda d: d.get(key)), (lambda d, v: d.with_values({key: v}))


def _entry(key: str, i: int) -> tuple[Getter, Setter]:
    """Entry i of a vector field."""

    def put(d: Design, v: float) -> Design:
        w = list(d.get(key))
        w[i] = v
        return d.with_values({key: w})

    return (lambda d: d.get(key)[i]), put


def _noise(key: str) -> tuple[Getter, Setter]:
    """A 3-vector of rate noises, scaled as one (read and set by its pendulum-1 entry)."""

    def put(d: Design, v: float) -> Design:
        old = d.get(key)
        return d.with_values({key: [w * (v / old[1]) for w in old]})

    return (lambda d: d.get(key)[1]), put


@dataclass(frozen=True)
class Knob:
    name: str
    get: Getter
    put: Setter
    factors: tuple[float, ...]
    applies: Callable[[Design], bool] = lambda d: True  # False: the knob does nothing there


def _weight(section: str, state: str, factors: tuple[float, ...]) -> Knob:
    return Knob(f"{section}.q_{state}", *_entry(f"{section}.q", SHORT.index(state)), factors)


def _scalar(key: str, factors: tuple[float, ...], applies=lambda d: True) -> Knob:
    return Knob(key, *_field(key), factors, applies)


# Named as the design file's keys (docs/reference/design.md); a knob at 0 (off) is not searched.
KNOBS = (
    _weight("tracking", "theta", (10.0, 0.1)),
    _weight("tracking", "int_theta", (10.0, 0.1)),
    _scalar("tracking.r", (0.3, 3.0)),
    _weight("tracking", "alpha", (3.0, 0.3)),
    _weight("tracking", "beta", (3.0, 0.3)),
    _weight("tracking", "theta_dot", (10.0, 0.3)),
    _weight("tracking", "alpha_dot", (3.0, 0.3)),
    _weight("tracking", "beta_dot", (3.0, 0.3)),
    _scalar("tracking.terminal_scale", (3.0, 0.3)),
    _weight("hold", "theta", (3.0, 0.3)),
    _weight("hold", "theta_dot", (3.0, 0.3)),
    _weight("hold", "int_theta", (3.0, 0.3)),
    _scalar("hold.r", (0.3, 3.0)),
    _scalar("hold.coulomb_compensation", (1.5, 0.67)),
    Knob("estimator.rate_noise", *_noise("estimator.rate_noise"), (3.0, 0.3)),
    Knob(
        "estimator.parameter_rate_noise",
        *_noise("estimator.parameter_rate_noise"),
        (2.0, 0.5),
        lambda d: d.estimator.adaptive,
    ),
    _scalar("estimator.parameter_bound", (1.25, 0.75), lambda d: d.estimator.adaptive),
    _scalar("controller.command_limit", (2.0, 0.5)),
    _scalar("controller.drive_limit", (1.25, 0.8)),
)
KNOB_NAMES = tuple(k.name for k in KNOBS)


def knobs_named(names) -> tuple[Knob, ...]:
    """The knobs of `names` (an iterable of KNOB_NAMES), in KNOBS order; DesignError naming an
    unknown one."""
    names = list(names)
    unknown = [n for n in names if n not in KNOB_NAMES]
    if unknown:
        raise DesignError(f"unknown knob {unknown[0]!r}; expected some of {', '.join(KNOB_NAMES)}")
    return tuple(k for k in KNOBS if k.name in names)


@dataclass(frozen=True)
class Evaluation:
    design: Design
    change: str
    score: float
    tour_rates: tuple[float, ...]
    seconds: float
    benchmark: float | None = None  # the robustness benchmark's overall score, when tuned on it

    def as_dict(self) -> dict:
        return {
            "change": self.change,
            "design_hash": self.design.content_hash(),
            "score": self.score,
            "tour_rates": list(self.tour_rates),
            "seconds": round(self.seconds, 2),
        } | ({} if self.benchmark is None else {"benchmark": self.benchmark})


def tuning_score(tour_rates, benchmark: float | None = None) -> float:
    """The search's objective: the mean whole-tour success rate over the tuning levels, or with
    the benchmark's overall score, the mean of the two (each in [0, 1])."""
    tours = float(np.mean(tour_rates))
    return tours if benchmark is None else 0.5 * (tours + float(benchmark))


def tune(
    base: Design,
    evaluate: Callable[[Design], tuple],
    rounds: int = 2,
    min_gain: float = 0.01,
    knobs: tuple[Knob, ...] = KNOBS,
    caps: dict[str, float] | None = None,
    progress=print,
) -> tuple[Design, list[Evaluation]]:
    """Greedy coordinate search from `base`. `evaluate(design)` -> (whole-tour success rate per
    tuning level, benchmark score or None); the score is `tuning_score` of them. `caps`: the
    largest value a knob may take, by name (a candidate above it is set to it, and skipped when
    that is no change). Returns the best design and every evaluation made."""
    history: list[Evaluation] = []
    caps = caps or {}

    def run(d: Design, change: str) -> Evaluation:
        t0 = time.perf_counter()
        rates, bench = evaluate(d)
        rates = tuple(float(r) for r in rates)
        bench = None if bench is None else float(bench)
        ev = Evaluation(
            d, change, tuning_score(rates, bench), rates, time.perf_counter() - t0, bench
        )
        history.append(ev)
        figures = f"tours {', '.join(f'{r:.3f}' for r in rates)}"
        if bench is not None:
            figures += f"; benchmark {bench:.3f}"
        progress(
            f"  [{len(history):>2}] {change:<42} score {ev.score:.3f} ({figures}; "
            f"{ev.seconds:.0f} s)"
        )
        return ev

    best = run(base, "base design")
    for rnd in range(rounds):
        changed = False
        for knob in knobs:
            v0 = knob.get(best.design)
            if v0 == 0 or not knob.applies(best.design):
                continue
            for f in knob.factors:
                v = min(v0 * f, caps.get(knob.name, np.inf))
                if v == v0:
                    continue
                try:
                    cand_design = knob.put(best.design, v)
                except DesignError as e:
                    progress(f"       {knob.name} x {f:g}: not a design ({e}); skipped")
                    continue
                cand = run(
                    cand_design,
                    f"{knob.name} x {f:g}" + ("" if v == v0 * f else f" (capped at {v:g})"),
                )
                if cand.score > best.score + min_gain:
                    best, changed = cand, True
                    break
        progress(f"round {rnd + 1}: score {best.score:.3f}")
        if not changed:
            break
    return best.design, history
