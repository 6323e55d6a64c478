"""`rdip tune`: choose a design's weights by the Monte Carlo tour, not by hand.

A greedy coordinate search: from a base design, each knob in `KNOBS` is scaled by each of its
factors in turn; a change is kept when it raises the score — the mean whole-tour success rate
over the tuning levels, `trials` seeded tours per level — by more than `min_gain`. Rounds repeat
until one changes nothing or `rounds` are done. Every candidate is flown on the same tuning
seeds (`seed`, default 1000: disjoint from the evaluation seed 0 that `rdip montecarlo` and the
docs quote), so candidates are compared on common random numbers. The knobs that change the
feedforward (margins) re-solve the trajectories (cached once solved).

Each evaluation costs one gain design (seconds) and `trials x levels` tours (0.19 s of one core
each); the history of every evaluation is kept with the tuned design's provenance.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from rdip.design.design import Design

# (name, how to read it, how to set it, factors tried); q indices follow STATE_NAMES.
Getter = Callable[[Design], float]
Setter = Callable[[Design, float], Design]


def _q(section: str, i: int) -> tuple[Getter, Setter]:
    def get(d: Design) -> float:
        return getattr(d, section).q[i]

    def put(d: Design, v: float) -> Design:
        w = getattr(d, section)
        q = list(w.q)
        q[i] = v
        return replace(d, **{section: replace(w, q=tuple(q))})

    return get, put


def _r(section: str) -> tuple[Getter, Setter]:
    def get(d: Design) -> float:
        return getattr(d, section).r

    def put(d: Design, v: float) -> Design:
        return replace(d, **{section: replace(getattr(d, section), r=v)})

    return get, put


def _field(name: str) -> tuple[Getter, Setter]:
    return (lambda d: getattr(d, name)), (lambda d, v: replace(d, **{name: v}))


def _noise() -> tuple[Getter, Setter]:
    def get(d: Design) -> float:
        return d.estimator.rate_noise[1]

    def put(d: Design, v: float) -> Design:
        scale = v / d.estimator.rate_noise[1]
        rn = tuple(w * scale for w in d.estimator.rate_noise)
        return replace(d, estimator=replace(d.estimator, rate_noise=rn))

    return get, put


@dataclass(frozen=True)
class Knob:
    name: str
    get: Getter
    put: Setter
    factors: tuple[float, ...]


KNOBS = (
    Knob("tracking q_theta", *_q("tracking", 0), (10.0, 0.1)),
    Knob("tracking q_int_theta", *_q("tracking", 6), (10.0, 0.1)),
    Knob("tracking r", *_r("tracking"), (0.3, 3.0)),
    Knob("tracking q_alpha", *_q("tracking", 1), (3.0, 0.3)),
    Knob("tracking q_beta", *_q("tracking", 2), (3.0, 0.3)),
    Knob("tracking q_theta_dot", *_q("tracking", 3), (10.0,)),
    Knob("terminal scale", *_field("terminal_scale"), (3.0, 0.3)),
    Knob("hold q_theta", *_q("hold", 0), (3.0, 0.3)),
    Knob("hold r", *_r("hold"), (0.3, 3.0)),
    Knob("estimator rate noise", *_noise(), (3.0, 0.3)),
)


@dataclass(frozen=True)
class Evaluation:
    design: Design
    change: str
    score: float
    tour_rates: tuple[float, ...]
    seconds: float

    def as_dict(self) -> dict:
        return {
            "change": self.change,
            "design_hash": self.design.content_hash(),
            "score": self.score,
            "tour_rates": list(self.tour_rates),
            "seconds": round(self.seconds, 2),
        }


def tune(
    base: Design,
    evaluate: Callable[[Design], tuple[float, ...]],
    rounds: int = 2,
    min_gain: float = 0.01,
    knobs: tuple[Knob, ...] = KNOBS,
    progress=print,
) -> tuple[Design, list[Evaluation]]:
    """Greedy coordinate search from `base`. `evaluate(design)` -> whole-tour success rate per
    tuning level; score = their mean. Returns the best design and every evaluation made."""
    history: list[Evaluation] = []

    def run(d: Design, change: str) -> Evaluation:
        t0 = time.perf_counter()
        rates = tuple(float(r) for r in evaluate(d))
        ev = Evaluation(d, change, float(np.mean(rates)), rates, time.perf_counter() - t0)
        history.append(ev)
        progress(
            f"  [{len(history):>2}] {change:<40} score {ev.score:.3f} "
            f"(tours {', '.join(f'{r:.3f}' for r in rates)}; {ev.seconds:.0f} s)"
        )
        return ev

    best = run(base, "base design")
    for rnd in range(rounds):
        changed = False
        for knob in knobs:
            v0 = knob.get(best.design)
            if v0 == 0:
                continue
            for f in knob.factors:
                cand = run(knob.put(best.design, v0 * f), f"{knob.name} x {f:g}")
                if cand.score > best.score + min_gain:
                    best, changed = cand, True
                    break
        progress(f"round {rnd + 1}: score {best.score:.3f}")
        if not changed:
            break
    return best.design, history
