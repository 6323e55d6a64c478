"""Building a motion library (`rdip library build`): what it holds and how it is found.

1. **The shipped designs' motions**: for each design, its transitions as it solves them (inside
   its margins, kept by its candidate rule) and the energy-optimal ones at the catalogue's
   limits, each by the full multi-start search on the library's rig. On that rig these are
   the exact answers (`rdip.feedforward.library`: a first `rdip run` solves nothing).
2. **Alternatives from neighbouring rigs**: the full search on `explore` rigs drawn around it
   (every parameter up to `explore_off` off, seeds `EXPLORE_SEED`, disjoint from every seed the
   benchmarks and tests evaluate on) finds other local optima; each is continued back to the
   library's rig, verified there, and kept when it is another motion (not within
   `SAME_MOTION` of one already held for those boundary states). A rig off in another
   direction then has more than one motion to continue: the search on one rig misses motions
   the search on another finds (docs/notes/2026-12-24-motion-library.md).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rdip.core.params import Params
from rdip.feedforward.batch import solve_transitions
from rdip.feedforward.cache import cache_key
from rdip.feedforward.catalogue import Catalogue
from rdip.feedforward.continuation import SAME_MOTION, continue_from_library, motion_shape
from rdip.feedforward.files import build_sidecar
from rdip.feedforward.library import cache_motions, index_record
from rdip.feedforward.problem import TransitionProblem

EXPLORE_SEED = 7401  # the rigs the alternatives are searched on: default_rng([EXPLORE_SEED, i])


def explore_rigs(params: Params, count: int, off: float) -> list[Params]:
    """The neighbouring rigs the alternatives are found on (every parameter but g up to `off`
    off, uniform, seeded)."""
    from rdip.rig.plant import perturbed_params

    return [
        perturbed_params(params, off, np.random.default_rng([EXPLORE_SEED, i]))
        for i in range(count)
    ]


def _encoded(meta: dict) -> bytes:
    return (json.dumps(meta, indent=1) + "\n").encode()


def build_motions(
    params: Params,
    catalogue: Catalogue,
    designs: list[str],
    settings,
    cache,
    workers: int,
    explore: int,
    explore_off: float,
    progress: Callable[[str], None],
) -> tuple[list[tuple[dict, bytes]], dict]:
    """(index record, sidecar bytes) of every motion of the library, and a summary
    {"designs": n, "alternatives": n, "explored": n} of where they came from."""
    from rdip.design.apply import candidate_rule, with_margins
    from rdip.design.file import load_design

    if cache is None:  # the neighbouring rigs' motions are read back from a cache
        with tempfile.TemporaryDirectory(prefix="rdip-library-cache-") as scratch:
            return build_motions(
                params, catalogue, designs, settings, Path(scratch), workers, explore,
                explore_off, progress,
            )  # fmt: skip
    settings = dataclasses.replace(settings, search="full")
    motions: list[tuple[dict, bytes]] = []
    shapes: dict[tuple, list] = {}  # (x0, xT) -> the shapes held

    def hold(meta: dict, candidate, knots) -> None:
        rec = index_record(meta, candidate)
        edge = (tuple(rec["x0"]), tuple(rec["xT"]))
        shapes.setdefault(edge, []).append(motion_shape(knots))
        motions.append((rec, _encoded(meta)))

    for name in designs:
        design = load_design(name)
        choose = candidate_rule(design, params)
        candidate = None if choose is None else choose.key()
        for cat, rule, what in (
            (list(with_margins(catalogue, design.feedforward)), choose, "as it flies them"),
            (list(catalogue), None, "energy-optimal"),
        ):
            progress(f"design '{name}': {len(cat)} transitions, {what}")
            items = solve_transitions(
                cat, params, settings, cache, workers, progress=progress, choose=rule
            )
            for it in items:
                hold(it.stored.meta, candidate if rule is not None else None, it.stored.knots)
    n_designs = len({r["key"] for r, _ in motions})
    added = 0
    rigs = explore_rigs(params, explore, explore_off)
    for i, rig in enumerate(rigs):
        progress(f"neighbouring rig {i + 1} of {len(rigs)} (parameters {rig.content_hash()})")
        solve_transitions(list(catalogue), rig, settings, cache, workers, progress=progress)
    found = [m for m in cache_motions(cache) if m.record["params_hash"] in _hashes(rigs)]
    for tr in catalogue:
        problem = TransitionProblem(tr, params)
        for m in found:
            if not m.same_edge(problem) or m.record["candidate"] is not None:
                continue
            got, _ = continue_from_library(problem, [(m, 0.0)], settings, lambda _m: None)
            if got is None:
                progress(f"transition {tr.number}: {m.label()} does not continue back; not kept")
                continue
            result, _ = got
            edge = (tuple(tr.x0.tolist()), tuple(tr.xT.tolist()))
            shape = motion_shape(result.trajectory)
            if any(float(np.max(np.abs(shape - s))) < SAME_MOTION for s in shapes.get(edge, [])):
                continue
            base = cache_key(params, tr, {**settings.as_dict(), "min_time": False})
            key = hashlib.sha256(f"{base} alternative {m.key}".encode()).hexdigest()[:20]
            meta = build_sidecar(result, settings.as_dict(), key)
            meta["path"] = {
                "search": "continued",
                "from": m.key,
                "from_shipped": False,
                "from_params_hash": m.record["params_hash"],
                "from_energy": m.record["energy"],
            }
            hold(meta, None, result.trajectory)
            added += 1
            progress(
                f"transition {tr.number}: alternative motion J = {result.energy:.2f} on this rig "
                f"(found at J = {m.record['energy']:.2f} on rig {m.record['params_hash']})"
            )
    return motions, {"designs": n_designs, "alternatives": added, "explored": len(rigs)}


def _hashes(rigs: list[Params]) -> set[str]:
    return {r.content_hash() for r in rigs}
