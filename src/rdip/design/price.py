"""The energy a design's feedforward pays for robustness: each transition's energy (integral
of u^2 dt) solved as the design says (inside its margins, kept by its candidate rule) against
the energy-optimal solution at the catalogue's limits (the paper's design)."""

from __future__ import annotations

from pathlib import Path

from rdip.core.params import Params
from rdip.design.file import Design
from rdip.feedforward.catalogue import Catalogue


def needs_price(design: Design) -> bool:
    """Whether the design's feedforward differs from the energy-optimal one at all."""
    return design.feedforward.has_margins or design.feedforward.candidate != "energy"


def feedforward_price(
    catalogue: Catalogue,
    items: list,
    params: Params,
    settings,
    cache_dir: Path | None,
    workers: int,
    progress=print,
) -> list[dict]:
    """Per transition: `energy` of the design's solution (`items`, BatchItems in catalogue
    order), `reference_energy` of the energy-optimal one at the catalogue's limits (solved or
    taken from the cache) and `price_percent` = 100 (energy / reference - 1)."""
    from rdip.feedforward.batch import solve_transitions

    ref = solve_transitions(
        list(catalogue), params, settings, cache_dir, workers, progress=progress
    )
    rows = []
    for tr, mine, base in zip(catalogue, items, ref, strict=True):
        e, e0 = mine.stored.energy, base.stored.energy
        rows.append(
            {
                "number": tr.number,
                "energy": e,
                "reference_energy": e0,
                "price_percent": 100.0 * (e / e0 - 1.0),
            }
        )
    return rows


def price_text(rows: list[dict]) -> str:
    """One line: the total price and the dearest transition."""
    total = sum(r["energy"] for r in rows)
    total0 = sum(r["reference_energy"] for r in rows)
    worst = max(rows, key=lambda r: r["price_percent"])
    return (
        f"feedforward energy {total:.0f} against {total0:.0f} energy-optimal at the catalogue's "
        f"limits ({100 * (total / total0 - 1):+.1f} %; dearest: transition {worst['number']} "
        f"{worst['price_percent']:+.1f} %)"
    )
