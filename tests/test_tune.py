"""`rdip tune`: the greedy search over a design's knobs (rdip.design.tune) and its command.

The search is tested on objectives whose optimum is known, so what it keeps, skips and caps
can be checked exactly; the command end to end (slow) on the two-transition tour."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import pytest

from rdip.cli.main import main
from rdip.design.file import Design, load_design
from rdip.design.tune import KNOB_NAMES, KNOBS, SHORT, knobs_named, tune, tuning_score

QUIET = lambda _m: None  # noqa: E731


def _file_value(design: Design, name: str) -> float:
    """The value the design file holds under a knob's name: `section.key`, or `section.q_STATE`
    for a weight (index of STATE in the file's q); a 3-vector of noises by its pendulum-1 entry."""
    section, key = name.split(".")
    table = design.as_dict()["tracking" if key == "terminal_scale" else section]
    if key.startswith("q_"):
        return table["q"][SHORT.index(key[2:])]
    v = table.get(key, 0.0)
    return v[1] if isinstance(v, list) else v


@pytest.mark.parametrize("knob", KNOBS, ids=KNOB_NAMES)
def test_each_knob_sets_the_design_file_key_it_is_named_after(knob):
    d = load_design("adaptive")
    assert knob.get(d) == _file_value(d, knob.name)
    v = knob.get(d) * 0.8 if knob.get(d) else 0.5
    changed = knob.put(d, v)
    assert _file_value(changed, knob.name) == pytest.approx(v, rel=1e-12)
    # nothing else in the file moved: only that key differs
    a, b = d.as_dict(), changed.as_dict()
    diff = [
        (s, k)
        for s in a
        if isinstance(a[s], dict)
        for k in set(a[s]) | set(b[s])
        if a[s].get(k) != b[s].get(k)
    ]
    assert len(diff) == 1, diff


def test_the_search_climbs_to_a_known_optimum_and_keeps_only_real_gains():
    """Score peaks at tracking r = 0.03 (each factor 0.3 from 1 gets closer: 0.3, 0.09, 0.027),
    and the theta weight only ever changes the score by 0.001, below min_gain."""
    base = replace(load_design("paper"), tracking=replace(load_design("paper").tracking, r=1.0))

    def evaluate(d):
        peak = 1.0 - abs(math.log10(d.tracking.r / 0.03)) / 3
        return (peak + 0.001 * (d.tracking.q[0] > 1.0),), None

    knobs = knobs_named(["tracking.q_theta", "tracking.r"])
    best, history = tune(base, evaluate, rounds=5, knobs=knobs, progress=QUIET)
    assert best.tracking.r == pytest.approx(0.027)
    assert best.tracking.q == base.tracking.q  # +0.001 is no gain
    changes = [e.change for e in history]
    assert changes[0] == "base design"
    # each round: q_theta x 10 (no gain), x 0.1, then r x 0.3 (kept); the last round keeps none
    kept = [e for e in history if e.change == "tracking.r x 0.3"]
    assert [e.design.tracking.r for e in kept] == pytest.approx([0.3, 0.09, 0.027, 0.0081])
    assert history[-1].change == "tracking.r x 3"  # 0.0081 lost; its x 3 is 0.027 again


def test_candidates_the_file_refuses_or_beyond_a_cap_are_not_flown():
    base = load_design("adaptive")  # command_limit 10 (the most a file allows), drive_limit 120
    flown = []

    def evaluate(d):
        flown.append(d)
        return (0.5,), None

    notes = []
    knobs = knobs_named(["controller.command_limit", "controller.drive_limit"])
    tune(
        base,
        evaluate,
        rounds=1,
        knobs=knobs,
        caps={"controller.drive_limit": 120.0},
        progress=notes.append,
    )
    values = [(d.controller.command_limit, d.controller.drive_limit) for d in flown]
    # command_limit x 2 = 20 is refused; drive_limit x 1.25 is capped at 120: no change
    assert values == [(10.0, 120.0), (5.0, 120.0), (10.0, 96.0)]
    assert any("controller.command_limit x 2: not a design" in n for n in notes)

    flown.clear()
    tune(
        base,
        evaluate,
        rounds=1,
        knobs=knobs_named(["controller.drive_limit"]),
        caps={"controller.drive_limit": 130.0},
        progress=notes.append,
    )
    assert [d.controller.drive_limit for d in flown] == [120.0, 130.0, 96.0]
    assert any("controller.drive_limit x 1.25 (capped at 130)" in n for n in notes)


def test_knobs_that_do_nothing_in_a_design_are_not_searched():
    """The paper's design does not adapt (its parameter noise and bound act on nothing) and has
    no drive limit (0: no cap)."""
    flown = []

    def evaluate(d):
        flown.append(d)
        return (0.5,), None

    names = [
        "estimator.parameter_rate_noise",
        "estimator.parameter_bound",
        "controller.drive_limit",
    ]
    tune(load_design("paper"), evaluate, knobs=knobs_named(names), progress=QUIET)
    assert len(flown) == 1  # the base alone


def test_the_score_with_the_benchmark_is_the_mean_of_tours_and_benchmark():
    assert tuning_score((1.0, 0.8, 0.6)) == pytest.approx(0.8)
    assert tuning_score((1.0, 0.8, 0.6), 0.9) == pytest.approx(0.85)
    best, history = tune(
        load_design("paper"),
        lambda d: ((1.0,), 0.9 if d.hold.r < 1.0 else 0.5),
        rounds=1,
        knobs=knobs_named(["hold.r"]),
        progress=QUIET,
    )
    assert best.hold.r == pytest.approx(0.3)
    assert [e.score for e in history] == pytest.approx([0.75, 0.95])
    assert history[1].as_dict()["benchmark"] == 0.9


def test_an_unknown_knob_is_refused_by_name(capsys):
    with pytest.raises(SystemExit) as stop:  # refused while the options are parsed
        main(["tune", "--knobs", "hold.q_theta,hold.qq", "--out", "x.toml"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) <= 2 and "unknown knob 'hold.qq'" in err[-1]
    assert "hold.q_theta" in err[-1] and "Traceback" not in err[-1]


@pytest.mark.slow
def test_tuning_on_tours_and_benchmark_writes_its_provenance(
    two_transition_catalogue, tmp_path, capsys
):
    out = tmp_path / "tuned.toml"
    argv = [
        "tune",
        "--catalogue",
        str(two_transition_catalogue),
        "--knobs",
        "controller.drive_limit",
    ]
    argv += ["--trials", "2", "--perturb", "5", "--benchmark", "--benchmark-trials", "1"]
    argv += ["--rounds", "1", "--workers", "2", "--out", str(out), "--no-cache"]
    assert main(argv) == 0
    doc = tomllib.loads(out.read_text())
    tuned = Design.from_toml(out)
    assert tuned.name == "adaptive-tuned"
    prov = doc["provenance"]
    assert prov["tuning_seed"] == 1000 and prov["benchmark_trials"] == 1
    evs = prov["evaluations"]
    # the base at 120 rad/s^2, x 1.25 capped at the rig's 120 (not flown), x 0.8 = 96
    assert [e["change"] for e in evs] == ["base design", "controller.drive_limit x 0.8"]
    for e in evs:
        assert 0.0 <= e["benchmark"] <= 1.0 and len(e["tour_rates"]) == 1
        assert e["score"] == pytest.approx(tuning_score(e["tour_rates"], e["benchmark"]))
    # the score recorded is the kept design's own evaluation, not the best one seen
    (kept,) = [e for e in evs if e["design_hash"] == tuned.content_hash()]
    assert prov["score"] == kept["score"]
    assert "and the robustness benchmark" in capsys.readouterr().err


def test_a_tuned_file_with_its_evaluations_loads_back(tmp_path):
    """The provenance holds a list of tables (every evaluation); the file stays TOML that
    `--design FILE` reads (it was written as JSON objects, which TOML refuses)."""
    d = load_design("adaptive").renamed("t", "tuned")
    evs = [{"change": 'hold.r x 0.3 "quoted"', "score": 0.9, "tour_rates": [1.0, 0.8]}]
    path = tmp_path / "t.toml"
    d.to_toml(path, {"tuning_seed": 1000, "evaluations": evs})
    assert Design.from_toml(path) == d
    assert tomllib.loads(path.read_text())["provenance"]["evaluations"] == evs
