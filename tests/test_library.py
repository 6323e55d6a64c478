"""The library of verified motions and continuation (rdip.feedforward.library, .continuation):
the shipped library holds exactly what the shipped designs fly on the paper's rig; a motion
continues to rigs 5, 10 and 15 % off and verifies there; a motion of other boundary states is
never used; a damaged or tampered motion is refused in one line and never flown or continued;
`--search library` fails in one line when nothing continues; `--search full` ignores the
library."""

from __future__ import annotations

import dataclasses
import gzip
import json
import shutil

import numpy as np
import pytest

from rdip.core.params import Params
from rdip.design.apply import candidate_rule, with_margins
from rdip.design.file import load_design
from rdip.design.names import design_names
from rdip.feedforward.batch import solve_transitions
from rdip.feedforward.cache import cache_key
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.continuation import blended
from rdip.feedforward.library import (
    MANIFEST,
    open_library,
    read_manifest,
    shipped_dir,
    shipped_motions,
    stored_from,
)
from rdip.feedforward.pipeline import SolveError, SolverSettings
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.verify import verify
from rdip.rig.plant import perturbed_params

CAT = load_catalogue()


def _quiet(_m):
    pass


def _keys_flown_on_the_paper_rig() -> set[str]:
    """The content keys of every solve a shipped design makes on the paper's rig."""
    s = SolverSettings()
    keys = set()
    for name in design_names():
        design = load_design(name)
        rule = candidate_rule(design, Params())
        for cat, choose in ((with_margins(CAT, design.feedforward), rule), (CAT, None)):
            extra = {} if choose is None else {"candidate": choose.key()}
            for tr in cat:
                keys.add(cache_key(Params(), tr, {**s.as_dict(), "min_time": False, **extra}))
    return keys


def test_the_shipped_library_holds_every_motion_the_shipped_designs_fly():
    doc = read_manifest(shipped_dir())
    assert doc["provenance"]["command"] == "rdip library build"
    listed = {m["record"]["key"] for m in doc["motions"]}
    assert _keys_flown_on_the_paper_rig() <= listed, "rebuild it: rdip library build --out ..."


def test_every_shipped_motion_is_a_verified_solution_of_what_its_record_says():
    for m in shipped_motions(None, _quiet):
        stored = stored_from(m, None)  # checksums, the sidecar's self-consistency, the record
        p = Params.from_mapping(m.record["params"])
        problem = TransitionProblem(stored.transition, p)
        assert verify(stored.knots, problem, SolverSettings().tol, stored.sampled).passed


def test_the_paper_rig_takes_its_motions_from_the_library_as_solved(tmp_path):
    s = SolverSettings()
    [item] = solve_transitions([CAT.get(5)], Params(), s, tmp_path / "cache", 1, progress=_quiet)
    assert item.source == "library" and item.from_cache
    # the same motion, bit for bit, as the shipped one, and now in the user's cache too
    key = cache_key(Params(), CAT.get(5), {**s.as_dict(), "min_time": False})
    [m] = [m for m in shipped_motions(None, _quiet) if m.key == key]
    assert json.loads(m.load()) == item.stored.meta
    [again] = solve_transitions([CAT.get(5)], Params(), s, tmp_path / "cache", 1, progress=_quiet)
    assert again.source == "cache"
    assert np.array_equal(again.stored.sampled.x, item.stored.sampled.x)


@pytest.mark.parametrize("off, seed", [(0.05, 11), (0.10, 12), (0.15, 13)])
def test_a_motion_continues_to_a_rig_off_by_up_to_15_percent(tmp_path, off, seed):
    params = perturbed_params(Params(), off, np.random.default_rng(seed))
    s = dataclasses.replace(SolverSettings(), search="library")
    lines = []
    [item] = solve_transitions([CAT.get(8)], params, s, None, 1, progress=lines.append)
    meta = item.stored.meta
    assert meta["path"]["search"] == "continued" and meta["path"]["from_shipped"]
    assert meta["params"]["hash"] == params.content_hash()
    problem = TransitionProblem(CAT.get(8), params)
    assert verify(item.stored.knots, problem, s.tol, item.stored.sampled).passed
    # a local optimum of the new rig: the energy moved with the rig
    assert meta["energy"] != pytest.approx(meta["path"]["from_energy"], rel=1e-3)


def test_homotopy_blends_from_the_motion_s_problem_to_the_one_asked():
    params = perturbed_params(Params(), 0.1, np.random.default_rng(3))
    tr = CAT.get(8)
    target = TransitionProblem(tr.with_(T=2.1), params)
    [m] = [m for m in shipped_motions(None, _quiet) if m.record["number"] == 8][:1]
    at0, at1 = blended(target, m.record, 0.0), blended(target, m.record, 1.0)
    assert at0.params.as_dict() == pytest.approx(m.record["params"], rel=1e-15)
    assert at0.T == pytest.approx(m.record["T"]) and at1.T == pytest.approx(2.1)
    assert at1.params.as_dict() == pytest.approx(params.as_dict(), rel=1e-15)
    half = blended(target, m.record, 0.5)
    assert half.params.M1 == pytest.approx((params.M1 + m.record["params"]["M1"]) / 2)


def test_a_motion_of_other_boundary_states_is_never_used(tmp_path):
    """A catalogue whose transition 5 joins EP0 -> EP1 (the paper's transition 1) continues the
    motions of EP0 -> EP1, not those recorded for a transition 5."""
    one = CAT.get(1)
    mine = one.with_(number=5, T=2.05)
    s = dataclasses.replace(SolverSettings(), search="library")
    [item] = solve_transitions([mine], Params(), s, None, 1, progress=_quiet)
    lib = {m.key: m for m in shipped_motions(None, _quiet)}
    used = lib[item.stored.meta["path"]["from"]]
    assert used.record["number"] == 1
    assert np.allclose(used.record["x0"], one.x0) and np.allclose(used.record["xT"], one.xT)
    assert item.stored.meta["transition"]["T"] == 2.05


def _tampered_library(tmp_path, number: int):
    lib = tmp_path / "library"
    shutil.copytree(shipped_dir(), lib)
    doc = json.loads((lib / MANIFEST).read_text())
    for m in doc["motions"]:
        if m["record"]["number"] == number:
            path = lib / m["file"]
            side = json.loads(gzip.decompress(path.read_bytes()))
            side["knots"]["u"][3] += 0.5  # a changed motion, recompressed: the checksum tells
            path.write_bytes(gzip.compress(json.dumps(side).encode()))
    return lib


def test_a_tampered_motion_is_refused_in_one_line_and_never_flown(tmp_path):
    lib = _tampered_library(tmp_path, 5)
    lines = []
    s = dataclasses.replace(SolverSettings(), search="library")
    with pytest.raises(SolveError, match=r"none of the 0 library motion\(s\)"):
        solve_transitions(
            [CAT.get(5)], Params(), s, None, 1, progress=lines.append, library_dir=lib
        )
    # the exact motion of this problem is refused as the answer, one line each
    refused = [ln for ln in lines if "not used" in ln]
    assert refused and all("checksum mismatch" in ln and "\n" not in ln for ln in refused)


def test_search_library_fails_in_one_line_where_no_motion_continues(capsys):
    from rdip.cli.main import main

    # no minimum-time motion is shipped: nothing joins these boundary states in that mode
    rc = main(["solve", "--transition", "5", "--min-time", "--search", "library", "--no-cache"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err[-1].startswith("rdip: error: transition 5: EP2 -> EP1: no library motion")
    assert "Traceback" not in "\n".join(err)


def test_the_full_search_is_the_same_with_and_without_the_library(tmp_path):
    """--search full neither takes the library's exact answer nor continues it: the result is
    what the search finds with the library gone (even a tampered one is never opened)."""
    s = dataclasses.replace(SolverSettings(), search="full")
    lines = []
    [a] = solve_transitions(
        [CAT.get(7)],
        Params(),
        s,
        None,
        1,
        progress=lines.append,
        library_dir=_tampered_library(tmp_path, 7),
    )
    [b] = solve_transitions(
        [CAT.get(7)], Params(), s, None, 1, progress=_quiet, library_dir=tmp_path / "none"
    )
    assert not any("library" in ln for ln in lines)
    assert a.source == b.source == "solved" and a.stored.meta["path"] == {"search": "full"}
    assert np.array_equal(a.stored.sampled.x, b.stored.sampled.x)
    assert a.stored.energy == b.stored.energy


def test_a_continued_solve_joins_your_library(tmp_path):
    params = perturbed_params(Params(), 0.08, np.random.default_rng(21))
    cache = tmp_path / "cache"
    s = SolverSettings()
    [first] = solve_transitions([CAT.get(8)], params, s, cache, 1, progress=_quiet)
    assert first.stored.meta["path"]["search"] == "continued"
    lib = open_library(cache, _quiet)
    mine = [m for m in lib.motions if not m.shipped]
    assert [m.record["params_hash"] for m in mine] == [params.content_hash()]
    # a rig next to it continues from the user's motion, the nearest
    near = params.replace(M1=params.M1 * 1.01)
    [second] = solve_transitions([CAT.get(8)], near, s, cache, 1, progress=_quiet)
    assert second.stored.meta["path"]["from"] == mine[0].key
    assert not second.stored.meta["path"]["from_shipped"]


ONE = """schema = 1
name = "one"

[[transition]]
number = 8
start = "EP1"
end = "EP0"
T = 1.8
theta_max = 1.5
theta_dot_max = 7.0
u_max = 50.0
"""


def test_rdip_library_build_writes_a_library_a_solve_takes_its_motions_from(tmp_path, capsys):
    from rdip.cli.main import main

    cat = tmp_path / "one.toml"
    cat.write_text(ONE)
    out, cache = tmp_path / "lib", tmp_path / "cache"
    argv = ["library", "build", "--out", str(out), "--design", "paper", "--catalogue", str(cat)]
    argv += ["--explore", "1", "--explore-off", "0.05", "--cache", str(cache), "--workers", "1"]
    assert main(argv) == 0
    doc = read_manifest(out)
    prov = doc["provenance"]
    assert prov["command"] == "rdip library build" and prov["designs"] == ["paper"]
    assert prov["explored_rigs"] == {"count": 1, "off": 0.05, "seed": 7401}
    motions = shipped_motions(out, _quiet)
    assert motions and all(m.record["number"] == 8 for m in motions)
    for m in motions:
        stored = stored_from(m, None)
        problem = TransitionProblem(stored.transition, Params.from_mapping(m.record["params"]))
        assert verify(stored.knots, problem, SolverSettings().tol, stored.sampled).passed
    # the paper design's motion is the exact answer on the paper's rig
    [item] = solve_transitions([CAT.get(8)], Params(), SolverSettings(), None, 1,
                               progress=_quiet, library_dir=out)  # fmt: skip
    assert item.source == "library"
    # a folder that is not a library is not replaced without --force
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(["library", "build", "--out", str(other), "--design", "paper"]) == 2
    assert "holds no motion library" in capsys.readouterr().err
    assert (other / "notes.txt").read_text() == "mine"


def test_the_api_takes_the_search_by_name_and_refuses_another():
    import rdip
    from rdip.core.errors import RdipError

    [item] = rdip.solve([7], search="library", cache=None).items
    assert item.source == "library"
    with pytest.raises(RdipError, match="search: expected one of auto, library, full"):
        rdip.solve([7], search="everywhere", cache=None)
